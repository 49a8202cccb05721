#include "rapid/solver/options.hpp"

#include <cmath>
#include <string>

namespace rapid::solver {

const char* to_string(SolverKind kind) {
  switch (kind) {
    case SolverKind::ipopt:
      return "ipopt";
    case SolverKind::ipm:
      return "ipm";
  }
  return "unknown";
}

bool parse_solver_kind(const std::string& text, SolverKind* out) {
  for (SolverKind k : kSolverKinds) {
    if (text == to_string(k)) {
      *out = k;
      return true;
    }
  }
  return false;
}

std::string solver_kind_names() {
  std::string out;
  for (SolverKind k : kSolverKinds) out += (out.empty() ? "" : ", ") + std::string(to_string(k));
  return out;
}

const char* to_string(EquilibriumSelection selection) {
  switch (selection) {
    case EquilibriumSelection::potential:
      return "potential";
    case EquilibriumSelection::ego_best:
      return "ego_best";
  }
  return "unknown";
}

bool parse_equilibrium_selection(const std::string& text, EquilibriumSelection* out) {
  for (EquilibriumSelection e : kEquilibriumSelections) {
    if (text == to_string(e)) {
      *out = e;
      return true;
    }
  }
  return false;
}

std::string equilibrium_selection_names() {
  std::string out;
  for (EquilibriumSelection e : kEquilibriumSelections)
    out += (out.empty() ? "" : ", ") + std::string(to_string(e));
  return out;
}

std::vector<Error> PlannerOptions::validate() const {
  std::vector<Error> errors;
  auto check = [&](bool ok, const char* field, const char* what) {
    if (!ok) {
      errors.push_back(make_error(ErrorCode::out_of_range, std::string(field) + " " + what, field));
    }
  };
  auto finite = [](double v) { return std::isfinite(v); };
  check(horizon >= 2 && horizon <= 50, "horizon", "must be in [2, 50] steps");
  check(finite(dt) && dt >= 0.005 && dt <= 1.0, "dt", "must be in [0.005, 1] s");
  check(finite(d_min) && d_min > 0 && d_min <= 10, "d_min", "must be in (0, 10] m");
  check(finite(safety_margin) && safety_margin >= 0 && safety_margin <= 5, "safety_margin",
        "must be in [0, 5] m");
  check(finite(track_margin) && track_margin >= 0 && track_margin <= 1, "track_margin",
        "must be in [0, 1] m");
  check(finite(alpha_active) && alpha_active >= 0 && alpha_active <= 100, "alpha_active",
        "must be in [0, 100] 1/m");
  check(finite(alpha_inactive) && alpha_inactive >= 0 && alpha_inactive <= 100, "alpha_inactive",
        "must be in [0, 100] 1/m");
  check(finite(active_threshold_m2) && active_threshold_m2 >= 0 && active_threshold_m2 <= 1e6,
        "active_threshold_m2", "must be in [0, 1e6] m^2");
  check(finite(deadline_ms) && deadline_ms >= 0 && deadline_ms <= 60000, "deadline_ms",
        "must be in [0, 60000] ms (0: no deadline)");
  check(solver == SolverKind::ipopt || solver == SolverKind::ipm, "solver",
        ("must be one of " + solver_kind_names()).c_str());
  check(max_iterations >= 1 && max_iterations <= 10000, "max_iterations", "must be in [1, 10000]");
  check(finite(tolerance) && tolerance >= 1e-12 && tolerance <= 1e-1, "tolerance",
        "must be in [1e-12, 0.1]");
  check(seibr_max_rounds >= 1 && seibr_max_rounds <= 20, "seibr_max_rounds", "must be in [1, 20]");
  check(finite(seibr_tolerance) && seibr_tolerance >= 0, "seibr_tolerance", "must be >= 0 m");
  check(finite(seibr_alpha_s) && seibr_alpha_s >= 0 && seibr_alpha_s <= 100, "seibr_alpha_s",
        "must be in [0, 100]");
  check(finite(seibr_neighbourhood) && seibr_neighbourhood >= 0, "seibr_neighbourhood",
        "must be >= 0 m");
  check(finite(collision_prune_margin) && collision_prune_margin >= 0, "collision_prune_margin",
        "must be >= 0 m");
  check(equilibrium == EquilibriumSelection::potential ||
            equilibrium == EquilibriumSelection::ego_best,
        "equilibrium", ("must be one of " + equilibrium_selection_names()).c_str());
  check(equilibrium_starts >= 1 && equilibrium_starts <= kMaxEquilibriumStarts,
        "equilibrium_starts", "must be in [1, 3] (warm, hold_line, cold)");
  return errors;
}

}  // namespace rapid::solver
