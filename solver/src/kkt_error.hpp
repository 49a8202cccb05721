#pragma once
// Internal: the judge's optimality measure, one function for every solver of an OcpProblem
// (docs/solver_judge.md). At a primal-dual point (x, z_L, z_U, lambda) of
//     min f(x)  s.t.  g_L <= g(x) <= g_U,  x_L <= x <= x_U
// with Ipopt's sign convention (Lagrangian f + lambda^T g - z_L^T x + z_U^T x, z_L, z_U >= 0;
// lambda_j <= 0 where a lower row bound holds, >= 0 where an upper one does):
//   constraint violation  max over rows and bounds of how far the point is outside them
//                         (|g_j - g_L,j| for equality rows);
//   stationarity          ||grad f + J^T lambda - z_L + z_U||_inf / s_d, with Wachter and
//                         Biegler's (2006, eq. (5)) s_d = max(s_max, (||lambda||_1 + ||z_L||_1 +
//                         ||z_U||_1) / (m + n)) / s_max, s_max = 100;
//   complementarity       max over every one-sided inequality (a finite bound of a row or of a
//                         variable) of |min(slack, multiplier)|: slack = distance to the bound,
//                         multiplier z_L or z_U for variables, max(0, -lambda_j) for a lower row
//                         bound and max(0, lambda_j) for an upper one. A multiplier of an
//                         infinite bound has an infinite slack: its own size counts, as does a
//                         negative z (a wrong sign);
//   E                     the largest of the three.
// Fixed variables (x_L = x_U, e.g. the quadrotor's held rates) are parameters, as Ipopt's
// fixed_variable_treatment = make_parameter has them: only their violation counts.
// Bounds beyond +-1e19 are infinite (Ipopt's nlp_lower/upper_bound_inf).
#include <vector>

#include "ocp_problem.hpp"

namespace rapid::solver::detail {

inline constexpr double kStationarityScaleMax = 100.0;  // s_max of the paper
// E at or below this counts as solved (the acceptance tests of issue 14).
inline constexpr double kJudgeTolerance = 1e-6;
// A collision or half-plane row within this of its bound is active [m^2 for collisions (about
// 0.1 mm of distance at d = 0.5 m), m for half-planes].
inline constexpr double kActiveRowTolerance = 1e-4;

struct NlpPoint {
  std::vector<double> x, z_l, z_u, lambda;  // sizes n, n, n, m
};

// An NLP evaluated at a point: what kkt_error needs of it. Jacobian as triplets (duplicates add).
struct NlpValues {
  std::vector<double> grad_f, g;
  std::vector<int> jac_rows, jac_cols;
  std::vector<double> jac_values;
  std::vector<double> x_l, x_u, g_l, g_u;
};

struct KktError {
  double constraint_violation = 0;
  double stationarity = 0;           // scaled by s_d
  double stationarity_unscaled = 0;  // ||grad L||_inf
  double s_d = 1;
  double complementarity = 0;
  // Not part of E: max |slack * multiplier| over the same pairs (the product Ipopt's own test
  // drives below its tol; min(slack, multiplier) can be sqrt of it near a weakly active bound).
  double complementarity_product = 0;
  double value = 0;  // E = max of constraint_violation, stationarity, complementarity
  // Where each part is largest: a variable index i < n, or n + j for row j (-1: nowhere).
  int violation_at = -1, stationarity_at = -1, complementarity_at = -1;
  // Collision and half-plane rows within kActiveRowTolerance of their bound (OcpProblem only).
  int active_collision_rows = 0;
  double objective = 0;  // f(x) (OcpProblem only)
};

KktError kkt_error(const NlpValues& nlp, const NlpPoint& point);

// The OcpProblem's NLP (OcpTnlp's f, g, Jacobian and bounds, the layout of ocp_problem.hpp) at a
// flat point; the sizes must match the problem's. Pure: builds its own evaluator.
KktError kkt_error(const OcpProblem& problem, const NlpPoint& point);

// The NLP's values at a point (for kkt_error and the corpus's rebuild checks).
NlpValues evaluate_nlp(const OcpProblem& problem, const std::vector<double>& x, double* objective);

}  // namespace rapid::solver::detail
