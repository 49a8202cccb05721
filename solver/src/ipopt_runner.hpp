#pragma once
// Internal: one Ipopt application, reused for every solve of a planner instance. Ipopt's string
// options are set in exactly one function (apply_options in the .cpp).
#include <IpIpoptApplication.hpp>
#include <chrono>
#include <optional>
#include <string>

#include "ocp_tnlp.hpp"

namespace rapid::solver::detail {

// What a solve is for. Only a recording observer reads it (tests/judge); the solve ignores it.
enum class SolvePurpose {
  nominal,             // the planner's problem as built
  soft,                // the soft problem: after a failed nominal one, or a violating snapshot
  best_response_warm,  // the certificate's best response, started at the joint plan
  best_response_cold,  // the same from a cold start
};
const char* to_string(SolvePurpose purpose);

struct SolveSettings {
  bool warm = false;  // start from the given primal-dual point (warm_start_init_point)
  int max_iterations = 60;
  double tolerance = 1e-6;
  // Stop at Ipopt's "acceptable" level (acceptable_tol 1e-4 for 5 iterations). The judge's
  // reference solves turn it off (docs/solver_judge.md).
  bool acceptable_stop = true;
  std::optional<std::chrono::steady_clock::time_point> deadline;
  // Labels for an observer (never change the solve).
  SolvePurpose purpose = SolvePurpose::nominal;
  int round = -1;  // SE-IBR: the round of best responses (0-based); -1 elsewhere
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

// Sees every solve of a runner once it has finished: the problem, its starting point (in the
// TNLP) and the outcome. Recording only (the judge's corpus, tests/judge): production runners
// have none, and an observer must not change what it sees.
class SolveObserver {
 public:
  virtual ~SolveObserver() = default;
  virtual void on_solve(const OcpTnlp& tnlp, const SolveSettings& settings,
                        const SolveReport& report) = 0;
};

class IpoptRunner {
 public:
  IpoptRunner();
  // The TNLP is reference counted (Ipopt may keep it until the next solve): hold it in a SmartPtr.
  SolveReport solve(const Ipopt::SmartPtr<OcpTnlp>& problem, const SolveSettings& settings);
  // Not owned; null (the default) for none.
  void set_observer(SolveObserver* observer) { observer_ = observer; }

 private:
  Ipopt::SmartPtr<Ipopt::IpoptApplication> app_;
  SolveObserver* observer_ = nullptr;
};

const char* ipopt_status_name(int status);

}  // namespace rapid::solver::detail
