#pragma once
// Internal: what every planner shares: request validation, progress memory (laps,
// unwrapping), the warm start, the solve with its fallbacks, and timing.
#include <chrono>
#include <optional>
#include <vector>

#include "fallback.hpp"
#include "ocp_problem.hpp"
#include "rapid/solver/planner.hpp"
#include "solve_runner.hpp"

namespace rapid::solver::detail {

class PlannerBase : public Planner {
 public:
  PlannerBase(PlannerKind kind, const RaceSetup& setup, int ego);
  PlannerKind kind() const override { return kind_; }
  int ego() const override { return ego_; }
  void reset() override;
  Result<PlanResult> plan(const PlanRequest& request) final;

 protected:
  // Builds this planner's problem for a validated request (s_ holds every agent's progress).
  // `predicted` are the positions of the others that the ego's fallback plans are checked
  // against (constant-velocity predictions).
  struct Built {
    OcpProblem problem;
    int ego_k = 0;  // index of the ego in problem.agents
    std::vector<std::vector<Eigen::Vector2d>> predicted;
    double alpha = 0;  // Algorithm 1's choice (RAPID)
    // RAPID: weights[k][j], agent k's attraction weight towards j in its own cost J^k (indices of
    // problem.agents), what the certificate checks against.
    std::vector<std::vector<double>> cost_weights;
    // The snapshot violates a constraint (overlap, off the track): the hard problem cannot be
    // met and the soft one is solved straight away.
    bool relaxed_start = false;
  };
  virtual Built build(const PlanRequest& request) = 0;
  // An empty problem with this race's horizon, step and track.
  OcpProblem empty_problem() const;
  // One step's solve: what plan() turns into a PlanResult. `plans` are race-indexed.
  struct StepSolve {
    Built built;
    std::optional<PlanStatus> usable;  // solved, solved_relaxed, fallback_iterate; none: fallback
    std::vector<std::optional<Trajectory>> plans;
    std::optional<OcpSolution> solution;  // the joint solution (for the certificate)
    SolveReport first_report;             // of the nominal attempt (why it failed)
    SolveReport report;                   // of the attempt whose plan is used
    int iterations = 0;
    bool retried = false;
    int rounds = 1;
    bool converged_rounds = true;
    double objective = 0;  // of the solve whose plan is used (RAPID: the potential P)
    std::optional<EquilibriumChoice> equilibrium;  // RAPID's selection, when it ran
  };
  // Default: build() one problem, then solve_built().
  virtual StepSolve solve_step(const PlanRequest& request, const SolveSettings& settings);
  // Solves step.built's problem warm started from the previous solution (solve_problem()); a
  // usable solution becomes the next warm start.
  void solve_built(StepSolve& step, const SolveSettings& settings);

  // Solves `problem` from `start`; when the snapshot violates a constraint (relaxed_start) or
  // the nominal solve fails, the soft problem (slacks on track rows, and on collision rows unless
  // soften is track_only) is solved, cold.
  enum class Soften { all, track_only };
  struct Solved {
    Ipopt::SmartPtr<OcpTnlp> tnlp;
    SolveReport report, first_report;
    std::optional<PlanStatus> usable;
    int iterations = 0;
    bool retried = false;
  };
  Solved solve_problem(OcpProblem& problem, const OcpSolution& start, const SolveSettings& settings,
                       bool relaxed_start, Soften soften);
  void set_hints(OcpProblem& problem, const OcpSolution& start) const;

  // The collision rows between two agents `d0` apart now: d_min + safety_margin; when they are
  // already inside the margin, that row soft plus a hard one at d_min. Sets *overlap when
  // d0 < d_min (the snapshot violates it).
  void add_collision(std::vector<OcpCollision>& rows, int a, Other b, int t, double d0,
                     bool* overlap) const;
  // Called after a solve that produced a usable joint solution (for the certificate).
  virtual void after_solve(const PlanRequest& request, const Built& built,
                           const OcpSolution& solution, PlanResult& result) {}

  // `relaxed` is set when the agent is already closer to an edge than its radius.
  OcpAgent make_agent(int race_index, const Eigen::VectorXd& x0, bool* relaxed) const;
  // Positions of agent j predicted at constant velocity (finite differences of its observed
  // positions when the previous snapshot is recent, else the state's own speed and heading).
  std::vector<Eigen::Vector2d> predict(int j, const PlanRequest& request) const;
  // Collision pairs whose initial distance rules out meeting within the horizon are skipped.
  bool may_meet(int i, int j, const PlanRequest& request) const;

  PlannerKind kind_;
  RaceSetup setup_;
  int ego_;
  std::vector<std::shared_ptr<const Dynamics>> models_;
  std::vector<std::optional<double>> s_;       // unwrapped progress of each agent, this request
  std::vector<std::optional<double>> last_s_;  // from the previous request
  std::optional<PlanRequest> previous_request_;
  std::optional<OcpSolution> warm_;
  std::optional<Trajectory> last_plan_;  // the ego's last returned plan
  SolveRunner runner_;

 private:
  Status validate_request(const PlanRequest& request) const;
  void update_progress(const PlanRequest& request);
};

}  // namespace rapid::solver::detail
