#include "rapid/solver/dynamics.hpp"

#include <cmath>

namespace rapid::solver {

const char* to_string(ModelKind kind) {
  switch (kind) {
    case ModelKind::dubins:
      return "dubins";
    case ModelKind::quadrotor:
      return "quadrotor";
  }
  return "unknown";
}

bool parse_model_kind(const std::string& text, ModelKind* out) {
  if (text == "dubins") {
    *out = ModelKind::dubins;
    return true;
  }
  if (text == "quadrotor") {
    *out = ModelKind::quadrotor;
    return true;
  }
  return false;
}

namespace {

class DubinsCar final : public Dynamics {
 public:
  DubinsCar() {
    // z = [px py v theta a omega]
    jac_ = {{0, 0}, {0, 2}, {0, 3}, {1, 1}, {1, 2}, {1, 3}, {2, 2}, {2, 4}, {3, 3}, {3, 5}};
    hess_ = {{3, 2}, {3, 3}};  // d2/dv dtheta and d2/dtheta2 of the position rows
  }
  ModelKind kind() const override { return ModelKind::dubins; }
  int nx() const override { return 4; }
  int nu() const override { return 2; }
  int position_lag() const override { return 2; }
  double state_speed(const double* x) const override { return x[2]; }

  void step(const double* x, const double* u, double dt, double* xn) const override {
    xn[0] = x[0] + x[2] * std::cos(x[3]) * dt;
    xn[1] = x[1] + x[2] * std::sin(x[3]) * dt;
    xn[2] = x[2] + u[0] * dt;
    xn[3] = x[3] + u[1] * dt;
  }
  const Pattern& jacobian_pattern() const override { return jac_; }
  void jacobian(const double* x, const double* u, double dt, double* J) const override {
    const double c = std::cos(x[3]), s = std::sin(x[3]);
    J[0] = 1;
    J[1] = c * dt;
    J[2] = -x[2] * s * dt;
    J[3] = 1;
    J[4] = s * dt;
    J[5] = x[2] * c * dt;
    J[6] = 1;
    J[7] = dt;
    J[8] = 1;
    J[9] = dt;
  }
  const Pattern& hessian_pattern() const override { return hess_; }
  void hessian(const double* x, const double* u, double dt, const double* l,
               double* H) const override {
    const double c = std::cos(x[3]), s = std::sin(x[3]);
    H[0] = (-l[0] * s + l[1] * c) * dt;                // d2/(dtheta dv)
    H[1] = (-l[0] * x[2] * c - l[1] * x[2] * s) * dt;  // d2/dtheta2
  }

 private:
  Pattern jac_, hess_;
};

class QuadrotorIntegrator final : public Dynamics {
 public:
  QuadrotorIntegrator() {
    for (int k = 0; k < 6; ++k) {
      jac_.push_back({k, k});
      jac_.push_back({k, 6 + k});
    }
  }
  ModelKind kind() const override { return ModelKind::quadrotor; }
  int nx() const override { return 6; }
  int nu() const override { return 6; }
  int position_lag() const override { return 1; }
  double state_speed(const double*) const override { return -1; }

  void step(const double* x, const double* u, double dt, double* xn) const override {
    for (int k = 0; k < 6; ++k) xn[k] = x[k] + u[k] * dt;
  }
  const Pattern& jacobian_pattern() const override { return jac_; }
  void jacobian(const double*, const double*, double dt, double* J) const override {
    for (int k = 0; k < 6; ++k) {
      J[2 * k] = 1;
      J[2 * k + 1] = dt;
    }
  }
  const Pattern& hessian_pattern() const override { return hess_; }
  void hessian(const double*, const double*, double, const double*, double*) const override {}

 private:
  Pattern jac_, hess_;
};

}  // namespace

std::shared_ptr<const Dynamics> make_dynamics(ModelKind kind) {
  static const auto dubins = std::make_shared<const DubinsCar>();
  static const auto quad = std::make_shared<const QuadrotorIntegrator>();
  return kind == ModelKind::dubins ? std::shared_ptr<const Dynamics>(dubins)
                                   : std::shared_ptr<const Dynamics>(quad);
}

}  // namespace rapid::solver
