#pragma once
// Internal: one Ipopt application, reused for every solve of a planner instance. Ipopt's string
// options are set in exactly one function (apply_options in the .cpp).
#include <IpIpoptApplication.hpp>
#include <chrono>
#include <optional>
#include <string>

#include "ocp_tnlp.hpp"

namespace rapid::solver::detail {

struct SolveSettings {
  bool warm = false;  // start from the given primal-dual point (warm_start_init_point)
  int max_iterations = 60;
  double tolerance = 1e-6;
  std::optional<std::chrono::steady_clock::time_point> deadline;
};

enum class SolveOutcome { converged, acceptable, iteration_limit, time_limit, infeasible, failed };

struct SolveReport {
  SolveOutcome outcome = SolveOutcome::failed;
  std::string status;  // Ipopt's return status, as its enum name
  int iterations = 0;
  double kkt_residual = 0;
  double constraint_violation = 0;
  double wall_ms = 0;
  bool ok() const {
    return outcome == SolveOutcome::converged || outcome == SolveOutcome::acceptable;
  }
};

class IpoptRunner {
 public:
  IpoptRunner();
  // The TNLP is reference counted (Ipopt may keep it until the next solve): hold it in a SmartPtr.
  SolveReport solve(const Ipopt::SmartPtr<OcpTnlp>& problem, const SolveSettings& settings);

 private:
  Ipopt::SmartPtr<Ipopt::IpoptApplication> app_;
};

const char* ipopt_status_name(int status);

}  // namespace rapid::solver::detail
