#pragma once
// Internal: what a solve is asked and what it reports, whichever solver runs it (SolveRunner,
// solve_runner.hpp; Ipopt: ipopt_runner.hpp; the ipm solver: ipm/ipm_solver.hpp).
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
  bool warm = false;  // start from the given primal-dual point (Ipopt's warm_start_init_point)
  // With `warm`, either solver: the barrier parameter it starts at and its push of x, the slacks
  // and the multipliers off their bounds. Small, so that the solve stays where the previous
  // solution was (the planners' warm start). The judge's check of ipm's points starts Ipopt
  // smaller still (rapid_judge check --ipopt-from-ipm --warm-mu).
  double warm_mu_init = 1e-6;
  double warm_bound_push = 1e-6;
  int max_iterations = 60;
  // Ipopt only: its tol, and a stop at its "acceptable" level (acceptable_tol 1e-4 for 5
  // iterations; the judge's reference solves turn it off, docs/solver_judge.md). The ipm solver
  // stops at its own test (IpmOptions).
  double tolerance = 1e-6;
  bool acceptable_stop = true;
  std::optional<std::chrono::steady_clock::time_point> deadline;
  // Labels for an observer (never change the solve).
  SolvePurpose purpose = SolvePurpose::nominal;
  int round = -1;  // SE-IBR: the round of best responses (0-based); -1 elsewhere
};

enum class SolveOutcome { converged, acceptable, iteration_limit, time_limit, infeasible, failed };

struct SolveReport {
  SolveOutcome outcome = SolveOutcome::failed;
  // The solver's own status: Ipopt's return status as its enum name, or the ipm solver's
  // (IpmStatus's name).
  std::string status;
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

}  // namespace rapid::solver::detail
