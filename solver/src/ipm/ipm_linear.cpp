#include "ipm_linear.hpp"

namespace rapid::solver::detail {

bool DenseKktSolver::solve(const StageLayout& L, const CondensedSystem& s, double delta_w,
                           Eigen::VectorXd& d, Eigen::VectorXd& y) {
  xs_.clear();
  us_.clear();
  for (int t = 0; t <= L.T; ++t) {
    for (int i = 0; i < L.nx[t]; ++i) xs_.push_back(L.offset[t] + i);
    for (int i = 0; i < L.nu[t]; ++i) us_.push_back(L.offset[t] + L.nx[t] + i);
  }
  const int nX = static_cast<int>(xs_.size()), nU = static_cast<int>(us_.size());
  Jx_.resize(L.m, nX);
  Ju_.resize(L.m, nU);
  for (int j = 0; j < nX; ++j) Jx_.col(j) = s.J.col(xs_[j]);
  for (int j = 0; j < nU; ++j) Ju_.col(j) = s.J.col(us_[j]);
  lu_.compute(Jx_);
  Z_.setZero(L.n, nU);
  const Eigen::MatrixXd JxJu = lu_.solve(Ju_);
  for (int j = 0; j < nU; ++j) Z_(us_[j], j) = 1.0;
  for (int i = 0; i < nX; ++i) Z_.row(xs_[i]) = -JxJu.row(i);
  p_.setZero(L.n);
  const Eigen::VectorXd px = lu_.solve(s.e);
  for (int i = 0; i < nX; ++i) p_[xs_[i]] = px[i];
  HZ_ = s.H * Z_ + delta_w * Z_;
  R_ = Z_.transpose() * HZ_;
  llt_.compute(R_);
  if (llt_.info() != Eigen::Success) return false;
  r_ = s.b - s.H * p_ - delta_w * p_;
  const Eigen::VectorXd du = llt_.solve(Z_.transpose() * r_);
  if (!du.allFinite()) return false;
  d = p_ + Z_ * du;
  r_ = s.b - s.H * d - delta_w * d;
  Eigen::VectorXd rx(nX);
  for (int i = 0; i < nX; ++i) rx[i] = r_[xs_[i]];
  y = lu_.transpose().solve(rx);
  return d.allFinite() && y.allFinite();
}

bool RiccatiKktSolver::solve(const StageLayout& L, const CondensedSystem& s, double delta_w,
                             Eigen::VectorXd& d, Eigen::VectorXd& y) {
  const int T = L.T;
  st_.resize(T + 1);
  for (int t = 0; t <= T; ++t) {
    Stage& g = st_[t];
    const int o = L.offset[t], nx = L.nx[t], nu = L.nu[t];
    g.Q = s.H.block(o, o, nx, nx);
    g.Q.diagonal().array() += delta_w;
    g.S = s.H.block(o + nx, o, nu, nx);
    g.R = s.H.block(o + nx, o + nx, nu, nu);
    g.R.diagonal().array() += delta_w;
    g.q = -s.b.segment(o, nx);
    g.r = -s.b.segment(o + nx, nu);
    if (t < T) {
      const int rows = L.row[t], m = L.nx[t + 1];
      g.A = -s.J.block(rows, o, m, nx);
      g.B = -s.J.block(rows, o + nx, m, nu);
      g.c = s.e.segment(rows, m);
    }
  }
  for (int t = T; t >= 0; --t) {
    Stage& g = st_[t];
    if (t < T) {
      const Stage& n = st_[t + 1];
      const Eigen::MatrixXd PA = n.P * g.A, PB = n.P * g.B;
      const Eigen::VectorXd h = n.P * g.c + n.p;
      g.Q.noalias() += g.A.transpose() * PA;
      g.S.noalias() += g.B.transpose() * PA;
      g.R.noalias() += g.B.transpose() * PB;
      g.q.noalias() += g.A.transpose() * h;
      g.r.noalias() += g.B.transpose() * h;
    }
    if (g.R.rows() > 0) {
      g.llt.compute(g.R);
      if (g.llt.info() != Eigen::Success) return false;
      g.K = -g.llt.solve(g.S);
      g.k = -g.llt.solve(g.r);
      g.P = g.Q + g.S.transpose() * g.K;
      g.p = g.q + g.S.transpose() * g.k;
    } else {
      g.K.resize(0, g.Q.rows());
      g.k.resize(0);
      g.P = g.Q;
      g.p = g.q;
    }
    g.P = 0.5 * (g.P + g.P.transpose()).eval();
  }
  d.resize(L.n);
  y.resize(L.m);
  Eigen::VectorXd dx(0), du, next;
  for (int t = 0; t <= T; ++t) {
    const Stage& g = st_[t];
    du = g.K * dx + g.k;
    d.segment(L.offset[t], L.nx[t]) = dx;
    d.segment(L.offset[t] + L.nx[t], L.nu[t]) = du;
    if (t < T) {
      next = g.A * dx + g.B * du + g.c;
      const Stage& n = st_[t + 1];
      y.segment(L.row[t], L.nx[t + 1]) = -(n.P * next + n.p);
      dx = next;
    }
  }
  return d.allFinite() && y.allFinite();
}

}  // namespace rapid::solver::detail
