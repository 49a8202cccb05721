#pragma once
// The planners' plain-value API: PlanRequest -> PlanResult. A planner instance belongs to one ego
// agent of one race; it keeps its warm start (the previous solution) and the progress of every
// agent between calls, and is not thread-safe (one instance serves one request at a time).
#include <Eigen/Core>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "rapid/solver/agent.hpp"
#include "rapid/solver/error.hpp"
#include "rapid/solver/options.hpp"
#include "rapid/solver/track.hpp"

namespace rapid::solver {

enum class PlannerKind { rapid, reactive, seibr };
const char* to_string(PlannerKind kind);
bool parse_planner_kind(const std::string& text, PlannerKind* out);

namespace detail {
class SolveObserver;  // src/solve_types.hpp
}

struct RaceSetup {
  std::shared_ptr<const Track> track;
  std::vector<AgentSpec> agents;  // race order; every request lists states in this order
  PlannerOptions options;
  // Recording and measuring only (the judge's corpus, tests/judge; solver_comparison.hpp for
  // benchmarks): sees every solve of the planners made from this setup. Null in production; it
  // never changes a plan.
  std::shared_ptr<detail::SolveObserver> solve_observer;
  std::vector<Error> validate() const;
};

struct PlanRequest {
  double stamp = 0;  // time of the snapshot [s]; reactive MPC differentiates positions over it
  // One state per race agent (model's layout, see dynamics.hpp). nullopt: the agent is not in the
  // race any more (finished or removed) and is left out of the problem.
  std::vector<std::optional<Eigen::VectorXd>> states;
  bool certify = false;               // also compute the equilibrium certificate
  std::optional<double> deadline_ms;  // overrides PlannerOptions::deadline_ms for this call
  std::optional<int> max_iterations;  // overrides PlannerOptions::max_iterations for this call
};

enum class PlanStatus {
  solved,  // Ipopt converged (tol or acceptable level); the plan is its solution
  // The soft problem was solved (every collision and track row with a slack priced far above
  // progress: the plan that violates least), because the snapshot already violated a
  // constraint (an overlap, an agent off the track) or because the nominal problem failed; the
  // plan still violates a nominal constraint, or the snapshot did.
  solved_relaxed,
  fallback_iterate,  // the solve stopped early (deadline, iterations) at a feasible iterate
  fallback_shifted,  // the previous plan shifted one step, re-simulated and still feasible
  fallback_brake,    // braking along the track: the last resort
};
const char* to_string(PlanStatus status);

// Why a fallback was used.
enum class FallbackReason {
  none,
  time_limit,        // the wall-time deadline stopped the solve
  iteration_limit,   // max_iterations reached
  infeasible,        // Ipopt found the problem locally infeasible
  solver_error,      // any other Ipopt failure (restoration failed, numerical trouble, ...)
  infeasible_start,  // the snapshot itself violates a constraint the plan cannot fix (overlap...)
};
const char* to_string(FallbackReason reason);

struct Trajectory {
  std::vector<Eigen::VectorXd> states;    // horizon + 1 rows, states[0] is the snapshot's state
  std::vector<Eigen::VectorXd> controls;  // horizon rows
};

struct Progress {
  double s = 0;  // unwrapped arc length [m]
  int lap = 0;   // completed laps since the start line (closed tracks; 0 on open ones)
  double e = 0;  // lateral offset, + left [m]
};

// The equilibrium certificate: each agent's best response to the others' planned trajectories.
// Joint solves stop at Ipopt tol 1e-6 and best responses at 1e-8, which leaves gains of order
// 1e-6 m at a true local equilibrium; a warm gain above this tolerance [m of progress] means the
// joint plan is not one.
inline constexpr double kNashGapTolerance = 1e-4;
struct BestResponseCheck {
  int agent = 0;          // race index
  double joint_cost = 0;  // J^i at the joint plan (paper's eq. (cost))
  double warm_cost = 0;   // J^i at its best response started from the joint plan
  double cold_cost = 0;   // J^i at its best response from a cold start
  double warm_gain = 0;   // joint_cost - warm_cost: what deviating gains (>0 = improvement)
  double cold_gain = 0;
  std::string warm_status, cold_status;  // Ipopt's status of each best-response solve
  double warm_kkt = 0, cold_kkt = 0;     // unscaled KKT residual at each best response
  bool warm_converged = false, cold_converged = false;
};

struct Certificate {
  double alpha = 0;
  std::vector<BestResponseCheck> agents;
  double nash_gap_warm = 0;  // max over agents of warm_gain (clamped at 0 from below)
  double nash_gap_cold = 0;  // max over agents of cold_gain
};

// RAPID's equilibrium selection (PlannerOptions::equilibrium, docs/equilibrium.md): the starts the
// hard potential problem P is solved from, in this order.
enum class EquilibriumStart {
  none,       // no candidate executed: today's plan (selection off, or no candidate kept)
  warm,       // the shifted warm start (today's solve)
  hold_line,  // the ego keeps its lateral offset; nearby opponents behind or beside it
  cold,       // every agent follows the track at full speed
};
const char* to_string(EquilibriumStart start);

// One start's candidate: a local GNE when kept.
struct EquilibriumCandidate {
  EquilibriumStart start = EquilibriumStart::warm;
  bool converged = false;  // the hard solve converged with no slack (a soft plan never is one)
  bool certified = false;  // every best response converged, warm Nash gap <= kNashGapTolerance
  bool kept = false;       // converged && certified
  double potential = 0;    // P at the candidate (the joint objective)
  double ego_cost = 0;     // J^ego at the candidate, as the certificate computes it
  double nash_gap_warm = 0;
};

struct EquilibriumChoice {
  EquilibriumStart chosen = EquilibriumStart::none;
  int kept = 0;   // candidates kept
  double ms = 0;  // wall time of the selection: extra starts' solves and every certificate
  std::vector<EquilibriumCandidate> candidates;  // one per start solved, in start order
};

struct PlanResult {
  PlanStatus status = PlanStatus::solved;
  FallbackReason reason = FallbackReason::none;
  bool fallback = false;                  // status != solved
  SolverKind solver = SolverKind::ipopt;  // what ran every solve of this step (options.solver)
  // The solver's own status of the solve whose plan came back (Ipopt's return status, or the
  // ipm solver's: converged, iteration_limit, time_limit, infeasible, restoration_failed, error).
  std::string solver_status;
  // The nominal problem failed and the soft one was solved after it (iterations count both).
  bool retried = false;
  int iterations = 0;  // Ipopt iterations of every solve of this step
  // SE-IBR: rounds of best responses run, and whether they stopped because the plans stopped
  // changing (seibr_tolerance) rather than at seibr_max_rounds. Other planners: 1 and true.
  int rounds = 1;
  bool converged_rounds = true;
  double constraint_violation = 0;  // of the solver's final iterate (unscaled, max norm)
  double plan_violation = 0;        // of the returned plan, by our own check (0: safe)
  double solve_ms = 0;              // wall time of the whole plan() call
  double alpha = 0;                 // Algorithm 1's choice (RAPID; 0 for others)
  int ego = 0;
  // One entry per race agent: RAPID plans every present agent (the joint equilibrium), reactive
  // MPC only the ego. Absent agents and agents not planned are nullopt.
  std::vector<std::optional<Trajectory>> plans;
  std::vector<std::optional<Progress>> progress;  // every present agent
  std::optional<Certificate> certificate;
  // RAPID with equilibrium ego_best: what the selection solved and chose (unset otherwise).
  std::optional<EquilibriumChoice> equilibrium;
};

class Planner {
 public:
  virtual ~Planner() = default;
  virtual PlannerKind kind() const = 0;
  virtual int ego() const = 0;
  // An Error only for bad input (wrong sizes, NaN, ego absent); a failed solve is a PlanResult
  // with a fallback status.
  virtual Result<PlanResult> plan(const PlanRequest& request) = 0;
  // Forgets the warm start and the progress memory: the next solve is cold.
  virtual void reset() = 0;
};

Result<std::unique_ptr<Planner>> make_planner(PlannerKind kind, const RaceSetup& setup, int ego);

}  // namespace rapid::solver
