#include "spline.hpp"

#include <Eigen/Dense>
#include <Eigen/Sparse>
#include <algorithm>
#include <cmath>

namespace rapid::solver::detail {
namespace {

// j! / (j - m)!: the factor of tau^(j-m) in the m-th derivative of tau^j.
constexpr double falling(int j, int m) {
  double f = 1;
  for (int i = 0; i < m; ++i) f *= j - i;
  return f;
}

// falling(j, m) for j, m < kFallingTable, looked up in eval() (the track projection's innermost
// loop): the same small integers, exact in double, so the same bits.
constexpr int kFallingTable = 8;
struct FallingTable {
  double v[kFallingTable][kFallingTable] = {};
  constexpr FallingTable() {
    for (int j = 0; j < kFallingTable; ++j)
      for (int m = 0; m < kFallingTable; ++m) v[j][m] = falling(j, m);
  }
};
constexpr FallingTable kFalling;

// Banded Gaussian elimination with partial pivoting (LAPACK's gbsv without the library): the
// n x n matrix has kl sub- and ku super-diagonals; row r is stored over columns
// [r - kl, r + kl + ku] (room for the fill that row swaps bring). Solves for every column of rhs
// in place. False if a pivot is zero or not finite.
class BandSolver {
 public:
  BandSolver(int n, int kl, int ku) : n_(n), kl_(kl), ku_(ku), w_(2 * kl + ku + 1) {
    a_.assign(static_cast<std::size_t>(n) * w_, 0.0);
  }
  double& at(int r, int c) { return a_[static_cast<std::size_t>(r) * w_ + (c - r + kl_)]; }

  bool solve(Eigen::MatrixXd& rhs) {
    const int span = kl_ + ku_;
    for (int j = 0; j < n_; ++j) {
      const int last = std::min(n_ - 1, j + kl_);
      int p = j;
      for (int i = j + 1; i <= last; ++i)
        if (std::abs(at(i, j)) > std::abs(at(p, j))) p = i;
      if (!(std::abs(at(p, j)) > 0) || !std::isfinite(at(p, j))) return false;
      if (p != j) {
        const int hi = std::min(n_ - 1, j + span);
        for (int c = j; c <= hi; ++c) std::swap(at(j, c), at(p, c));
        rhs.row(j).swap(rhs.row(p));
      }
      const int hi = std::min(n_ - 1, j + span);
      for (int i = j + 1; i <= last; ++i) {
        const double f = at(i, j) / at(j, j);
        if (f == 0) continue;
        at(i, j) = 0;
        for (int c = j + 1; c <= hi; ++c) at(i, c) -= f * at(j, c);
        rhs.row(i) -= f * rhs.row(j);
      }
    }
    for (int j = n_ - 1; j >= 0; --j) {
      const int hi = std::min(n_ - 1, j + span);
      for (int c = j + 1; c <= hi; ++c) rhs.row(j) -= at(j, c) * rhs.row(c);
      rhs.row(j) /= at(j, j);
    }
    return rhs.allFinite();
  }

 private:
  int n_, kl_, ku_, w_;
  std::vector<double> a_;
};

// The uniform B-spline of odd degree d = 2r - 1 on one segment: tau^p coefficient =
// kBasis[p][i] / d! times coefficient c_{k - r + 1 + i} (i = 0..d) of segment k.
constexpr double kBasis3[4][4] = {{1, 4, 1, 0}, {-3, 0, 3, 0}, {3, -6, 3, 0}, {-1, 3, -3, 1}};
constexpr double kBasis5[6][6] = {{1, 26, 66, 26, 1, 0},    {-5, -50, 0, 50, 5, 0},
                                  {10, 20, -60, 20, 10, 0}, {-10, 20, 0, -20, 10, 0},
                                  {5, -20, 30, -20, 5, 0},  {-1, 5, -10, 10, -5, 1}};

// Interpolation on uniform knots through B-spline coefficients: a banded system of half-width
// r (the values at the knots: 1 4 1 / 6 for cubics, 1 26 66 26 1 / 120 for quintics, strictly
// diagonally dominant), open ends with the derivatives 2..r zero, periodic ends wrapped by the
// Sherman-Morrison-Woodbury formula around the band. O(m) time and memory, where the general
// sparse LU below needs ~5 kB per segment. False if it cannot (the caller falls back).
bool fit_uniform(int m, const Eigen::MatrixXd& values, int degree, bool periodic,
                 std::vector<double>* coef) {
  const int r = (degree + 1) / 2;  // 2 (cubic) or 3 (quintic)
  const int np = degree + 1;
  const double* basis = degree == 5 ? &kBasis5[0][0] : &kBasis3[0][0];
  auto b = [&](int p, int i) { return basis[p * np + i]; };
  const int dim = static_cast<int>(values.cols());
  // Rows of the value stencil at a knot: tau = 0 of a segment, coefficients c_{j-r+1..j+r-1}.
  std::vector<double> value_w(2 * r - 1);
  for (int i = 0; i < 2 * r - 1; ++i) value_w[i] = b(0, i);
  Eigen::MatrixXd c;  // B-spline coefficients, one row each
  if (periodic) {
    if (m < 4 * r) return false;
    const int half = r - 1;  // band half-width
    BandSolver band(m, half, half);
    struct Wrap {
      int row, col;
      double w;
    };
    std::vector<Wrap> wraps;
    for (int j = 0; j < m; ++j) {
      for (int o = -half; o <= half; ++o) {
        const int col = j + o;
        if (col >= 0 && col < m) {
          band.at(j, col) = value_w[o + half];
        } else {
          wraps.push_back({j, (col + m) % m, value_w[o + half]});
        }
      }
    }
    std::vector<int> rows;
    for (const Wrap& w : wraps)
      if (std::find(rows.begin(), rows.end(), w.row) == rows.end()) rows.push_back(w.row);
    const int nk = static_cast<int>(rows.size());
    Eigen::MatrixXd rhs = Eigen::MatrixXd::Zero(m, dim + nk);
    rhs.leftCols(dim) = values * static_cast<double>(degree == 5 ? 120 : 6);
    for (int k = 0; k < nk; ++k) rhs(rows[k], dim + k) = 1.0;
    if (!band.solve(rhs)) return false;
    // x = Z - Y (I + V^T Y)^-1 V^T Z, V^T's row k: the wrapped entries of rows[k].
    Eigen::MatrixXd vz = Eigen::MatrixXd::Zero(nk, dim + nk);
    for (const Wrap& w : wraps) {
      const int k = static_cast<int>(std::find(rows.begin(), rows.end(), w.row) - rows.begin());
      vz.row(k) += w.w * rhs.row(w.col);
    }
    Eigen::MatrixXd cap = Eigen::MatrixXd::Identity(nk, nk) + vz.rightCols(nk);
    Eigen::FullPivLU<Eigen::MatrixXd> lu(cap);
    if (!lu.isInvertible()) return false;
    c = rhs.leftCols(dim) - rhs.rightCols(nk) * lu.solve(vz.leftCols(dim));
  } else {
    // Coefficients c_{-(r-1)} .. c_{m+r-1}: m + 2r - 1 unknowns; rows: r - 1 end conditions at
    // t_0, the m + 1 values, r - 1 end conditions at t_m.
    const int n = m + 2 * r - 1;
    const int half = r - 1;
    BandSolver band(n, 2 * half, 2 * half);
    Eigen::MatrixXd rhs = Eigen::MatrixXd::Zero(n, dim);
    int row = 0;
    auto end_rows = [&](int j) {  // derivatives 2..r at knot j: stencil b(d, .) on c_{j-r+1..}
      for (int d = 2; d <= r; ++d, ++row)
        for (int i = 0; i < 2 * r - 1; ++i) band.at(row, j + i) = b(d, i);
    };
    end_rows(0);
    for (int j = 0; j <= m; ++j, ++row) {
      for (int i = 0; i < 2 * r - 1; ++i) band.at(row, j + i) = value_w[i];
      rhs.row(row) = values.row(j) * static_cast<double>(degree == 5 ? 120 : 6);
    }
    end_rows(m);
    if (row != n || !band.solve(rhs)) return false;
    c = rhs;
  }
  if (!c.allFinite()) return false;
  const double scale = 1.0 / (degree == 5 ? 120 : 6);
  coef->assign(static_cast<std::size_t>(m) * dim * np, 0.0);
  for (int k = 0; k < m; ++k) {
    for (int i = 0; i < dim; ++i) {
      double* a = &(*coef)[(static_cast<std::size_t>(k) * dim + i) * np];
      for (int q = 0; q < np; ++q) {
        // Segment k's q-th coefficient is c_{k - r + 1 + q}: row k + q of c (open: shifted by the
        // r - 1 coefficients before t_0; periodic: wrapped).
        const int idx = periodic ? ((k - (r - 1) + q) % m + m) % m : k + q;
        const double cq = c(idx, i);
        for (int p = 0; p < np; ++p) a[p] += b(p, q) * cq * scale;
      }
    }
  }
  return true;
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
  const double h0 = (knots.back() - knots.front()) / m;
  bool uniform = true;
  for (int k = 0; k < m; ++k)
    if (std::abs(knots[k + 1] - knots[k] - h0) > 1e-9 * h0) uniform = false;
  // The spline's description once its coefficients are in, by either solve.
  auto fitted = [&] {
    sp.deg_ = degree;
    sp.dim_ = static_cast<int>(values.cols());
    sp.m_ = m;
    sp.periodic_ = periodic;
    sp.knots_ = knots;
    sp.uniform_ = uniform;
    sp.h_uniform_ = h0;
    return sp;
  };
  if (uniform && (degree == 3 || degree == 5) && m >= 16 &&
      fit_uniform(m, values, degree, periodic, &sp.coef_))
    return fitted();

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
  return fitted();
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
  const bool table = deg_ < kFallingTable;
  for (int i = 0; i < dim_; ++i) {
    const double* a = &coef_[(static_cast<size_t>(k) * dim_ + i) * np];
    double hm = 1;  // h^m
    for (int d = 0; d <= nd; ++d) {
      double v = 0;
      if (table) {
        for (int j = deg_; j >= d; --j) v = v * tau + a[j] * kFalling.v[j][d];
      } else {
        for (int j = deg_; j >= d; --j) v = v * tau + a[j] * falling(j, d);
      }
      out[d * dim_ + i] = v / hm;
      hm *= h;
    }
  }
}

}  // namespace rapid::solver::detail
