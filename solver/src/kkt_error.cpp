#include "kkt_error.hpp"

#include <algorithm>
#include <cassert>
#include <cmath>

#include "ocp_tnlp.hpp"

namespace rapid::solver::detail {

namespace {
constexpr double kInfiniteBound = 1e19;

bool finite_lower(double b) {
  return b > -kInfiniteBound;
}
bool finite_upper(double b) {
  return b < kInfiniteBound;
}
// |min(slack, multiplier)| of a one-sided bound; an infinite bound has an infinite slack.
double complementarity(bool finite, double slack, double multiplier) {
  return std::abs(finite ? std::min(slack, multiplier) : multiplier);
}
// |slack * multiplier|; a multiplier of an infinite bound counts as itself (as above).
double product(bool finite, double slack, double multiplier) {
  return std::abs(finite ? slack * multiplier : multiplier);
}
}  // namespace

KktError kkt_error(const NlpValues& nlp, const NlpPoint& pt) {
  const size_t n = pt.x.size(), m = pt.lambda.size();
  assert(pt.z_l.size() == n && pt.z_u.size() == n && nlp.grad_f.size() == n &&
         nlp.x_l.size() == n && nlp.x_u.size() == n && nlp.g.size() == m && nlp.g_l.size() == m &&
         nlp.g_u.size() == m);
  KktError e;
  // Stationarity.
  std::vector<double> r = nlp.grad_f;
  for (size_t k = 0; k < nlp.jac_values.size(); ++k)
    r[nlp.jac_cols[k]] += nlp.jac_values[k] * pt.lambda[nlp.jac_rows[k]];
  double l1 = 0;
  for (size_t i = 0; i < n; ++i) {
    r[i] += -pt.z_l[i] + pt.z_u[i];
    l1 += std::abs(pt.z_l[i]) + std::abs(pt.z_u[i]);
    const bool fixed = nlp.x_l[i] == nlp.x_u[i];
    if (!fixed && std::abs(r[i]) > e.stationarity_unscaled) {
      e.stationarity_unscaled = std::abs(r[i]);
      e.stationarity_at = static_cast<int>(i);
    }
  }
  for (size_t j = 0; j < m; ++j) l1 += std::abs(pt.lambda[j]);
  const double nm = static_cast<double>(n + m);
  e.s_d = std::max(kStationarityScaleMax, nm > 0 ? l1 / nm : 0.0) / kStationarityScaleMax;
  e.stationarity = e.stationarity_unscaled / e.s_d;

  auto violated = [&e](double v, size_t at) {
    if (v > e.constraint_violation) {
      e.constraint_violation = v;
      e.violation_at = static_cast<int>(at);
    }
  };
  auto complement = [&e](double c, double product, size_t at) {
    e.complementarity_product = std::max(e.complementarity_product, product);
    if (c > e.complementarity) {
      e.complementarity = c;
      e.complementarity_at = static_cast<int>(at);
    }
  };
  // Violation and complementarity of the variable bounds.
  for (size_t i = 0; i < n; ++i) {
    const double x = pt.x[i], lo = nlp.x_l[i], hi = nlp.x_u[i];
    if (finite_lower(lo)) violated(lo - x, i);
    if (finite_upper(hi)) violated(x - hi, i);
    if (lo == hi) continue;
    complement(complementarity(finite_lower(lo), x - lo, pt.z_l[i]),
               product(finite_lower(lo), x - lo, pt.z_l[i]), i);
    complement(complementarity(finite_upper(hi), hi - x, pt.z_u[i]),
               product(finite_upper(hi), hi - x, pt.z_u[i]), i);
  }
  // Rows.
  for (size_t j = 0; j < m; ++j) {
    const double g = nlp.g[j], lo = nlp.g_l[j], hi = nlp.g_u[j];
    if (lo == hi) {
      violated(std::abs(g - lo), n + j);
      continue;
    }
    if (finite_lower(lo)) violated(lo - g, n + j);
    if (finite_upper(hi)) violated(g - hi, n + j);
    const double y_lower = std::max(0.0, -pt.lambda[j]), y_upper = std::max(0.0, pt.lambda[j]);
    complement(complementarity(finite_lower(lo), g - lo, y_lower),
               product(finite_lower(lo), g - lo, y_lower), n + j);
    complement(complementarity(finite_upper(hi), hi - g, y_upper),
               product(finite_upper(hi), hi - g, y_upper), n + j);
  }
  e.value = std::max({e.constraint_violation, e.stationarity, e.complementarity});
  return e;
}

NlpValues evaluate_nlp(const OcpProblem& problem, const std::vector<double>& x, double* objective) {
  OcpTnlp nlp(problem);
  const int n = nlp.num_variables(), m = nlp.num_constraints();
  Ipopt::Index nn = 0, mm = 0, nnz_jac = 0, nnz_h = 0;
  Ipopt::TNLP::IndexStyleEnum style;
  nlp.get_nlp_info(nn, mm, nnz_jac, nnz_h, style);
  NlpValues v;
  v.x_l.resize(n);
  v.x_u.resize(n);
  v.g_l.resize(m);
  v.g_u.resize(m);
  nlp.get_bounds_info(n, v.x_l.data(), v.x_u.data(), m, v.g_l.data(), v.g_u.data());
  v.grad_f.resize(n);
  v.g.resize(m);
  v.jac_rows.resize(nnz_jac);
  v.jac_cols.resize(nnz_jac);
  v.jac_values.resize(nnz_jac);
  double f = 0;
  nlp.eval_f(n, x.data(), true, f);
  nlp.eval_grad_f(n, x.data(), false, v.grad_f.data());
  nlp.eval_g(n, x.data(), false, m, v.g.data());
  nlp.eval_jac_g(n, x.data(), false, m, nnz_jac, v.jac_rows.data(), v.jac_cols.data(), nullptr);
  nlp.eval_jac_g(n, x.data(), false, m, nnz_jac, nullptr, nullptr, v.jac_values.data());
  if (objective != nullptr) *objective = f;
  return v;
}

KktError kkt_error(const OcpProblem& problem, const NlpPoint& point) {
  double f = 0;
  const NlpValues v = evaluate_nlp(problem, point.x, &f);
  KktError e = kkt_error(v, point);
  e.objective = f;
  const OcpTnlp layout(problem);
  const int rows = static_cast<int>(problem.collisions.size() + problem.half_planes.size());
  for (int q = 0; q < rows; ++q) {
    const int j = layout.collision_row() + q;  // half-plane rows follow the collision rows
    if (v.g[j] - v.g_l[j] <= kActiveRowTolerance) ++e.active_collision_rows;
  }
  return e;
}

}  // namespace rapid::solver::detail
