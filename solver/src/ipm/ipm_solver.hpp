#pragma once
// Internal: RAPID's own primal-dual interior-point solver for the NLPs an OcpProblem describes
// (issue 14, docs/solver_ipm.md). Wachter and Biegler's (2006) algorithm as the model: a barrier
// with a monotone mu, slacks for the inequality rows, fraction to the boundary, a filter line
// search, inertia correction by delta_w I; the Newton system is condensed (inequality rows into
// their stage's Hessian block) and solved stage by stage (ipm_linear.hpp).
//
// Conventions are the judge's (kkt_error.hpp): the flat layout of ocp_problem.hpp (slacks of soft
// rows last), Lagrangian f + lambda^T g - z_L^T x + z_U^T x; lambda_j <= 0 at an active lower row
// bound. Fixed variables (x_L = x_U) are parameters: held at their bound, their z are 0.
//
// Pure: Eigen only, no files, threads or statics; every per-solve buffer lives in the caller's
// IpmWorkspace (one per thread). Real time: with the Riccati factorisation (the default), a solve
// into a caller-owned IpmResult allocates nothing once the workspace and the result have seen the
// largest sizes (agents, rows, horizon, iteration cap), also when smaller problems come between;
// tests/unit/test_ipm_realtime.cpp counts it. The dense reference factorisation allocates.
#include <Eigen/Core>
#include <chrono>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "../kkt_error.hpp"
#include "../ocp_problem.hpp"
#include "ipm_linear.hpp"

namespace rapid::solver::detail {

enum class IpmLinearSolver {
  riccati,  // stage-wise Riccati recursion over the T + 1 stage blocks (the default)
  dense,    // the reference: null-space elimination of the dynamics, one dense LLT
};

struct IpmOptions {
  int max_iterations = 60;            // the production cap of the planners
  double tol = 1e-8;                  // Ipopt's scaled optimality error E_0 (its `tol`)
  double complementarity_tol = 5e-7;  // and max |min(slack, multiplier)| (the judge's measure)
  double constraint_tol = 1e-8;       // unscaled max constraint violation at the stop
  // When the line search fails at a feasible point that meets the other two stop tests and has
  // E_0 <= acceptable_tol, the solve ends `acceptable` (not `restoration_failed`): there rounding,
  // not the problem, stops progress (an objective of ~800 resolves steps of ~1e-13 only; seen on
  // one corpus problem at E_0 ~ 5e-8). 1e-6: the judge's tolerance, Ipopt's acceptable level is
  // 1e-4 in production.
  double acceptable_tol = 1e-6;
  double mu_init = 0.1;        // cold start (Ipopt's default)
  double warm_mu_init = 1e-6;  // warm start (start with duals), as production sets Ipopt
  // Floor of the barrier parameter: below Ipopt's 1e-11 so that min(slack, multiplier) of a
  // weakly active bound (about sqrt(mu)) can reach complementarity_tol (sqrt(2e-13) = 4.5e-7),
  // no lower: the slacks' targets mu / multiplier must stay resolvable next to their bounds
  // (at 1e-14, 10 solves stalled at E ~ 1e-7 with half steps).
  double mu_min = 2e-13;
  double kappa_mu = 0.2;  // mu <- max(mu_min, min(kappa_mu mu, mu^theta_mu))
  double theta_mu = 1.5;
  double kappa_eps = 10.0;        // barrier subproblem solved when E_mu <= kappa_eps mu
  double tau_min = 0.99;          // fraction to the boundary: tau = max(tau_min, 1 - mu)
  double bound_push = 1e-2;       // cold: x pushed this far (relative) inside its bounds
  double warm_bound_push = 1e-6;  // warm start's push (x and multipliers)
  // A warm start whose rows are violated by v >= warm_infeasible_min (the shifted plan no longer
  // fits the snapshot) starts at mu and push max(warm_mu_init / warm_bound_push,
  // min(warm_infeasible_max, warm_infeasible_scale v)); scale 0: off (docs/solver_ipm.md).
  double warm_infeasible_scale = 0.01, warm_infeasible_max = 1e-2, warm_infeasible_min = 1e-2;
  double kappa_sigma = 1e10;  // bound multipliers kept within [mu / (k s), k mu / s]
  // Finite bounds of variables and inequality rows relaxed by this (relative), as Ipopt's
  // bound_relax_factor: the point may then be outside a bound by about that much.
  double bound_relax = 1e-8;
  // Filter line search (Wachter and Biegler 2006, section 2.3; their names and defaults).
  double gamma_theta = 1e-5, gamma_phi = 1e-8, delta = 1.0, s_theta = 1.1, s_phi = 2.3;
  double eta_phi = 1e-8, gamma_alpha = 0.05;
  int max_soc = 4;  // second-order corrections per line search (0: none)
  // Inertia correction (section 3.1).
  double delta_w_init = 1e-4, delta_w_min = 1e-20, delta_w_max = 1e40;
  double kappa_w_minus = 1.0 / 3.0, kappa_w_plus = 8.0, kappa_w_plus_first = 100.0;
  IpmLinearSolver linear_solver = IpmLinearSolver::riccati;
  // Wall deadline; none: iterations only.
  std::optional<std::chrono::steady_clock::time_point> deadline;

  // Empty when valid; otherwise "field: what is wrong" per bad field.
  std::vector<std::string> validate() const;
};

enum class IpmStatus {
  converged,
  acceptable,  // the line search failed at a feasible point within acceptable_tol (IpmOptions)
  iteration_limit,
  time_limit,
  infeasible,          // the line search cannot reduce the infeasibility (no restoration phase yet)
  restoration_failed,  // the line search failed at a (nearly) feasible point
  error,               // evaluation error, non-finite values, or no regularisation worked
};
const char* to_string(IpmStatus s);

struct IpmIteration {
  double objective = 0, inf_pr = 0, inf_du = 0, mu = 0;
  double alpha_pr = 0, alpha_du = 0, delta_w = 0;
  int ls_trials = 0;
  bool soc = false;          // accepted a second-order correction
  bool restoration = false;  // a restoration step (inf_pr: theta, the 1-norm)
};

struct IpmResult {
  IpmStatus status = IpmStatus::error;
  NlpPoint point;  // x, z_L, z_U, lambda as kkt_error takes them (empty after an error at setup)
  double objective = 0;
  int iterations = 0;
  // One entry per iteration (and one more per return from restoration); capacity for
  // 2 max_iterations + 2 is reserved at the start of a solve.
  std::vector<IpmIteration> trace;
};

// The start: primal x (flat, size n), duals when has_duals (else z = 1, lambda from the slack
// multipliers). `warm` picks the warm options (warm_mu_init, warm_bound_push), as the planners'
// Ipopt warm start does (apply_options in ipopt_runner.cpp).
struct IpmStart {
  std::vector<double> x, z_l, z_u, lambda;
  bool has_duals = false;
  bool warm = false;
};

class OcpTnlp;

// Every per-solve buffer: owned by the caller, reused between solves (one per thread). Every
// buffer's capacity only grows (a high-water mark): nothing is freed when a smaller problem
// follows a larger one. Movable, not copyable (views into its own storage).
struct IpmWorkspace {
  IpmWorkspace();
  ~IpmWorkspace();
  IpmWorkspace(const IpmWorkspace&) = delete;
  IpmWorkspace& operator=(const IpmWorkspace&) = delete;
  IpmWorkspace(IpmWorkspace&&) noexcept;
  IpmWorkspace& operator=(IpmWorkspace&&) noexcept;

  StageLayout layout;
  CondensedSystem sys;
  DenseKktSolver dense;
  RiccatiKktSolver riccati;
  // The evaluator (OcpTnlp's exact derivatives): built at the first solve, re-initialised in
  // place for every later problem (OcpTnlp::reset).
  std::unique_ptr<OcpTnlp> nlp;
  // Flat (agent-major) problem data and iterates.
  std::vector<double> xl, xu, gl, gu, x, zl, zu, y, g, grad, jac, hess, xt, gt;
  std::vector<int> jr, jc, hr, hc;
  std::vector<int> free_pos;   // flat variable -> stage-order position (-1: fixed)
  std::vector<int> eq_pos;     // row -> dynamics row in stage order (-1: inequality)
  std::vector<int> ineq_rows;  // inequality rows; slack s_i belongs to ineq_rows[i]
  std::vector<double> s, vl, vu, st;
  // The step: d, dy in stage order (the factorisations' output), the rest flat.
  std::vector<double> d, dy, dx_flat, ds, dyd, dzl, dzu, dvl, dvu, sigma_s;
  std::vector<std::pair<double, double>> filter;
  // The solver's index maps and scratch (ipm_solver.cpp).
  std::vector<int> var_time, row_ptr, row_idx, stage, row_stage;
  std::vector<int> agent_off, agent_nx, agent_nu, agent_dyn, slack_t, row_t, agent_of_pos, ineq_of,
      fill;
  std::vector<double> rd, rs, gphi_x, sl, su;
  struct Kept {  // the step before second-order corrections
    std::vector<double> dx, ds, dy, dzl, dzu, dvl, dvu, b, e, rd;
  } keep;
};

// Solves into `result` (the caller's; its vectors keep their capacity between solves).
void ipm_solve(const OcpProblem& problem, const IpmStart& start, const IpmOptions& options,
               IpmWorkspace& workspace, IpmResult& result);
// The same into a new IpmResult (allocates it).
IpmResult ipm_solve(const OcpProblem& problem, const IpmStart& start, const IpmOptions& options,
                    IpmWorkspace& workspace);

}  // namespace rapid::solver::detail
