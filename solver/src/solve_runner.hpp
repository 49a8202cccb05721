#pragma once
// Internal: the one solve entry of a planner instance (its plan, soft retry, SE-IBR rounds and
// certificate best responses). Runs PlannerOptions::solver: Ipopt (ipopt_runner.hpp; its
// application is created only when Ipopt is the solver, so a planner on the ipm solver never
// calls MUMPS) or the ipm solver (ipm/ipm_solver.hpp, its workspace reused between solves).
// Either way the result lands in the OcpTnlp (final point, solution, KKT residuals) and the
// observer, if any, sees the solve once.
#include <memory>
#include <utility>

#include "ipm/ipm_solver.hpp"
#include "ipopt_runner.hpp"
#include "rapid/solver/options.hpp"
#include "solve_types.hpp"

namespace rapid::solver::detail {

class SolveRunner {
 public:
  explicit SolveRunner(SolverKind kind = SolverKind::ipopt);
  ~SolveRunner();
  SolveRunner(const SolveRunner&) = delete;
  SolveRunner& operator=(const SolveRunner&) = delete;

  SolverKind kind() const { return kind_; }
  // The TNLP holds the problem and its start (set_start); it is reference counted (Ipopt may
  // keep it until the next solve): hold it in a SmartPtr.
  SolveReport solve(const Ipopt::SmartPtr<OcpTnlp>& problem, const SolveSettings& settings);
  // Not owned; null (the default) for none.
  void set_observer(SolveObserver* observer) { observer_ = observer; }
  // Wall time spent in the observer since the last call [ms]: planners leave it out of their
  // solve_ms (a benchmark's re-solves by other solvers are not the planner's time).
  double take_observer_ms() { return std::exchange(observer_ms_, 0.0); }

 private:
  SolveReport solve_ipm(OcpTnlp& problem, const SolveSettings& settings);

  SolverKind kind_;
  std::unique_ptr<IpoptRunner> ipopt_;
  std::unique_ptr<IpmWorkspace> ipm_;
  // ipm's start, result and the problem's bounds: kept, so that their capacity is reused.
  IpmStart ipm_start_;
  IpmResult ipm_result_;
  std::vector<double> xl_, xu_, gl_, gu_;
  SolveObserver* observer_ = nullptr;
  double observer_ms_ = 0;
};

// The ipm solver's statuses as the planners' outcomes (fallbacks key on these).
SolveOutcome outcome_of(IpmStatus status);

}  // namespace rapid::solver::detail
