#include "rapid/solver/agent.hpp"

#include <cmath>

namespace rapid::solver {

AgentLimits default_limits(ModelKind model) {
  AgentLimits limits;
  if (model == ModelKind::quadrotor) {
    limits.v_max = 1.8;
    limits.radius = 0.15;
  }
  return limits;
}

namespace {
void check(std::vector<Error>& errors, bool ok, const std::string& field, const std::string& what) {
  if (!ok) errors.push_back(make_error(ErrorCode::out_of_range, field + " " + what, field));
}
bool finite(double v) {
  return std::isfinite(v);
}
}  // namespace

std::vector<Error> validate(const AgentSpec& agent, const std::string& prefix) {
  std::vector<Error> errors;
  const AgentLimits& l = agent.limits;
  check(errors, !agent.id.empty(), prefix + "id", "must not be empty");
  check(errors, finite(l.v_max) && l.v_max > 0 && l.v_max <= 100, prefix + "v_max",
        "must be in (0, 100] m/s");
  check(errors, finite(l.v_min) && l.v_min >= 0 && l.v_min < l.v_max, prefix + "v_min",
        "must be in [0, v_max)");
  check(errors, finite(l.a_min) && l.a_min < 0 && l.a_min >= -100, prefix + "a_min",
        "must be in [-100, 0) m/s^2");
  check(errors, finite(l.a_max) && l.a_max > 0 && l.a_max <= 100, prefix + "a_max",
        "must be in (0, 100] m/s^2");
  check(errors, finite(l.omega_max) && l.omega_max > 0 && l.omega_max <= 50, prefix + "omega_max",
        "must be in (0, 50] rad/s");
  check(errors, finite(l.radius) && l.radius >= 0 && l.radius <= 10, prefix + "radius",
        "must be in [0, 10] m");
  return errors;
}

Status validate_state(const Dynamics& model, const double* x, int size, const std::string& field) {
  if (size != model.nx()) {
    return make_error(ErrorCode::invalid_argument,
                      field + " has " + std::to_string(size) + " entries; a " +
                          to_string(model.kind()) + " state has " + std::to_string(model.nx()),
                      field);
  }
  for (int k = 0; k < size; ++k) {
    if (!std::isfinite(x[k])) {
      return make_error(ErrorCode::invalid_argument,
                        field + "[" + std::to_string(k) + "] is not a finite number",
                        field + "[" + std::to_string(k) + "]");
    }
  }
  return Ok{};
}

}  // namespace rapid::solver
