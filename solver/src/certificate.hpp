#pragma once
// Internal: the equilibrium certificate of a joint plan. For each agent i, with every other agent
// fixed at its planned trajectory, solve i's own problem: minimise its cost J^i (the paper's
// eq. (cost), coded here on its own, not derived from the potential) under its own dynamics,
// bounds, track and the coupled collision constraints. The gain J^i(joint) - J^i(best response)
// is what i would win by deviating; its maximum over agents is the Nash gap. The collision set is
// not convex, so the equilibrium is local: the warm best response (started at the joint plan)
// certifies it; the cold one (started from scratch) may find another local optimum, and its gap is
// reported as it is.
#include <vector>

#include "ocp_problem.hpp"
#include "rapid/solver/planner.hpp"
#include "solve_runner.hpp"

namespace rapid::solver::detail {

// J^i = -s(p^i_T) + sum_{j != i} w_j * sum_{t=0}^{T-1} |p^i_t - p^j_t|^2, with s projected near
// s_hint_T; w_j is agent i's attraction weight towards j (the paper: alpha for every j).
// positions[j][t] for every agent of the problem, t = 0..T.
double agent_cost(const Track& track, int i,
                  const std::vector<std::vector<Eigen::Vector2d>>& positions,
                  const std::vector<double>& weights, double s_hint_T);
// The paper's J^i: the same weight alpha towards every other agent.
double agent_cost(const Track& track, int i,
                  const std::vector<std::vector<Eigen::Vector2d>>& positions, double alpha,
                  double s_hint_T);

struct CertifySettings {
  int max_iterations = 300;
  double tolerance = 1e-8;
};

// `joint` is the problem RAPID solved (its agents, collisions) and `solution` its solution.
// weights[k][j] (K x K, k, j index joint.agents) is agent k's attraction weight towards j in its
// own cost J^k, the weight of the pair's term in the potential RAPID minimised (symmetric);
// `alpha` is only reported (Algorithm 1's choice).
Certificate certify(const OcpProblem& joint, const OcpSolution& solution, double alpha,
                    const std::vector<std::vector<double>>& weights, SolveRunner& runner,
                    const CertifySettings& settings);
// The paper's game: weight alpha between every pair.
Certificate certify(const OcpProblem& joint, const OcpSolution& solution, double alpha,
                    SolveRunner& runner, const CertifySettings& settings);

}  // namespace rapid::solver::detail
