#include "spline.hpp"

#include <Eigen/Sparse>
#include <algorithm>
#include <cmath>

namespace rapid::solver::detail {
namespace {

// j! / (j - m)!: the factor of tau^(j-m) in the m-th derivative of tau^j.
double falling(int j, int m) {
  double f = 1;
  for (int i = 0; i < m; ++i) f *= j - i;
  return f;
}

}  // namespace

Spline Spline::fit(const std::vector<double>& knots, const Eigen::MatrixXd& values, int degree,
                   bool periodic) {
  Spline sp;
  const int m = static_cast<int>(knots.size()) - 1;
  if (m < 1 || degree < 1 || degree % 2 == 0) return sp;
  if (values.rows() != (periodic ? m : m + 1) || values.cols() < 1) return sp;
  for (int k = 0; k < m; ++k)
    if (!(knots[k + 1] > knots[k])) return sp;

  const int np = degree + 1;
  const int n = m * np;
  std::vector<Eigen::Triplet<double>> trip;
  trip.reserve(static_cast<size_t>(n) * np);
  int row = 0;
  auto idx = [np](int k, int j) { return k * np + j; };
  std::vector<int> value_row_point;  // interpolation rows, for the right-hand side
  value_row_point.reserve(2 * m);
  std::vector<int> value_rows;
  for (int k = 0; k < m; ++k) {
    trip.emplace_back(row, idx(k, 0), 1.0);
    value_rows.push_back(row++);
    value_row_point.push_back(k);
    for (int j = 0; j < np; ++j) trip.emplace_back(row, idx(k, j), 1.0);
    value_rows.push_back(row++);
    value_row_point.push_back(periodic ? (k + 1) % m : k + 1);
  }
  const int junctions = periodic ? m : m - 1;
  for (int k = 0; k < junctions; ++k) {
    const int k1 = (k + 1) % m;
    const double ratio = (knots[k + 1] - knots[k]) / (knots[k1 + 1] - knots[k1]);
    for (int d = 1; d < degree; ++d) {
      for (int j = d; j < np; ++j) trip.emplace_back(row, idx(k, j), falling(j, d));
      trip.emplace_back(row, idx(k1, d), -falling(d, d) * std::pow(ratio, d));
      ++row;
    }
  }
  if (!periodic) {
    for (int d = 2; d <= (degree + 1) / 2; ++d) {
      trip.emplace_back(row++, idx(0, d), 1.0);
      for (int j = d; j < np; ++j) trip.emplace_back(row, idx(m - 1, j), falling(j, d));
      ++row;
    }
  }
  if (row != n) return sp;

  Eigen::SparseMatrix<double> a(n, n);
  a.setFromTriplets(trip.begin(), trip.end());
  a.makeCompressed();
  Eigen::SparseLU<Eigen::SparseMatrix<double>, Eigen::COLAMDOrdering<int>> lu;
  lu.compute(a);
  if (lu.info() != Eigen::Success) return sp;

  const int dim = static_cast<int>(values.cols());
  sp.coef_.assign(static_cast<size_t>(m) * dim * np, 0.0);
  Eigen::VectorXd rhs(n);
  for (int i = 0; i < dim; ++i) {
    rhs.setZero();
    for (size_t r = 0; r < value_rows.size(); ++r)
      rhs[value_rows[r]] = values(value_row_point[r], i);
    Eigen::VectorXd x = lu.solve(rhs);
    if (lu.info() != Eigen::Success || !x.allFinite()) return Spline{};
    for (int k = 0; k < m; ++k)
      for (int j = 0; j < np; ++j)
        sp.coef_[(static_cast<size_t>(k) * dim + i) * np + j] = x[idx(k, j)];
  }
  sp.deg_ = degree;
  sp.dim_ = dim;
  sp.m_ = m;
  sp.periodic_ = periodic;
  sp.knots_ = knots;
  const double h0 = (knots.back() - knots.front()) / m;
  sp.uniform_ = true;
  for (int k = 0; k < m; ++k)
    if (std::abs(knots[k + 1] - knots[k] - h0) > 1e-9 * h0) sp.uniform_ = false;
  sp.h_uniform_ = h0;
  return sp;
}

int Spline::segment_of(double& t) const {
  const double t0 = knots_.front(), t1 = knots_.back();
  if (periodic_) {
    const double period = t1 - t0;
    t = t - period * std::floor((t - t0) / period);
    if (t >= t1) t = t0;  // floor rounding at the seam
  }
  int k;
  if (uniform_) {
    k = static_cast<int>(std::floor((t - t0) / h_uniform_));
  } else {
    k = static_cast<int>(std::upper_bound(knots_.begin(), knots_.end(), t) - knots_.begin()) - 1;
  }
  return std::clamp(k, 0, m_ - 1);
}

void Spline::eval(double t, int nd, double* out) const {
  const int k = segment_of(t);
  const double h = knots_[k + 1] - knots_[k];
  const double tau = (t - knots_[k]) / h;
  const int np = deg_ + 1;
  nd = std::min(nd, deg_);
  for (int i = 0; i < dim_; ++i) {
    const double* a = &coef_[(static_cast<size_t>(k) * dim_ + i) * np];
    double hm = 1;  // h^m
    for (int d = 0; d <= nd; ++d) {
      double v = 0;
      for (int j = deg_; j >= d; --j) v = v * tau + a[j] * falling(j, d);
      out[d * dim_ + i] = v / hm;
      hm *= h;
    }
  }
}

}  // namespace rapid::solver::detail
