#pragma once
// Benchmarks of one solver against another on the same problems (`rapid bench --solver a,b`):
// every solve a planner makes is solved again, right after it and from the same start, by each
// of the other solvers (interleaved, so the figures share the machine's load). The planner's own
// solve, plan and warm start are unchanged: the other solvers' results are only measured.
#include <memory>
#include <string>
#include <vector>

#include "rapid/solver/options.hpp"

namespace rapid::solver {

namespace detail {
class SolveObserver;  // src/solve_types.hpp
}

struct SolveFigures {
  SolverKind solver = SolverKind::ipopt;
  double wall_ms = 0;  // the solve alone (each solver's own setup included), not the planner step
  int iterations = 0;
  std::string status;  // the solver's own status
  bool ok = false;     // converged (Ipopt: also its acceptable level)
  double objective = 0;
};

struct ComparedSolve {
  std::string purpose;  // nominal, soft, best_response_warm, best_response_cold
  int agents = 0;       // planned agents in the problem
  int horizon = 0;
  int variables = 0;
  bool warm = false;
  std::vector<SolveFigures> by_solver;  // [0]: the planner's own solve, then the others in order
};

struct SolverComparison {
  std::vector<ComparedSolve> solves;
};

// For RaceSetup::solve_observer of the planner(s) to compare: `primary` is the planner's
// options.solver, `others` the solvers that re-solve each of its problems; records go to `sink`.
std::shared_ptr<detail::SolveObserver> make_solver_comparison(
    SolverKind primary, std::vector<SolverKind> others, std::shared_ptr<SolverComparison> sink);

}  // namespace rapid::solver
