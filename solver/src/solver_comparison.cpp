#include "rapid/solver/solver_comparison.hpp"

#include "solve_runner.hpp"

namespace rapid::solver {

namespace {

class ComparisonObserver final : public detail::SolveObserver {
 public:
  ComparisonObserver(SolverKind primary, std::vector<SolverKind> others,
                     std::shared_ptr<SolverComparison> sink)
      : primary_(primary), sink_(std::move(sink)) {
    for (SolverKind k : others) runners_.push_back(std::make_unique<detail::SolveRunner>(k));
  }

  void on_solve(const detail::OcpTnlp& tnlp, const detail::SolveSettings& settings,
                const detail::SolveReport& report) override {
    ComparedSolve c;
    c.purpose = detail::to_string(settings.purpose);
    c.agents = static_cast<int>(tnlp.problem().agents.size());
    c.horizon = tnlp.problem().T;
    c.variables = tnlp.num_variables();
    c.warm = settings.warm;
    c.by_solver.push_back(figures(primary_, tnlp, report));
    for (auto& runner : runners_) {
      Ipopt::SmartPtr<detail::OcpTnlp> again = new detail::OcpTnlp(tnlp.problem());
      again->set_start_flat(tnlp.start_x(), tnlp.start_z_l(), tnlp.start_z_u(), tnlp.start_lambda(),
                            tnlp.start_has_duals());
      const detail::SolveReport r = runner->solve(again, settings);
      c.by_solver.push_back(figures(runner->kind(), *again, r));
    }
    sink_->solves.push_back(std::move(c));
  }

 private:
  static SolveFigures figures(SolverKind kind, const detail::OcpTnlp& tnlp,
                              const detail::SolveReport& r) {
    SolveFigures f;
    f.solver = kind;
    f.wall_ms = r.wall_ms;
    f.iterations = r.iterations;
    f.status = r.status;
    f.ok = r.ok();
    f.objective = tnlp.finalized() ? tnlp.objective() : 0.0;
    return f;
  }

  SolverKind primary_;
  std::shared_ptr<SolverComparison> sink_;
  std::vector<std::unique_ptr<detail::SolveRunner>> runners_;
};

}  // namespace

std::shared_ptr<detail::SolveObserver> make_solver_comparison(
    SolverKind primary, std::vector<SolverKind> others, std::shared_ptr<SolverComparison> sink) {
  return std::make_shared<ComparisonObserver>(primary, std::move(others), std::move(sink));
}

}  // namespace rapid::solver
