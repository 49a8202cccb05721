#include "ipm_linear.hpp"

namespace rapid::solver::detail {

void CondensedSystem::set_zero(const StageLayout& L) {
  H.resize(L.T + 1);
  AB.resize(L.T);
  for (int t = 0; t <= L.T; ++t) {
    const int k = L.nx[t] + L.nu[t];
    H[t].setZero(k, k);
    if (t < L.T) AB[t].setZero(L.nx[t + 1], k);
  }
  b.setZero(L.n);
  e.setZero(L.m);
}

Eigen::MatrixXd CondensedSystem::dense_H(const StageLayout& L) const {
  Eigen::MatrixXd M = Eigen::MatrixXd::Zero(L.n, L.n);
  for (int t = 0; t <= L.T; ++t) M.block(L.offset[t], L.offset[t], H[t].rows(), H[t].cols()) = H[t];
  return M;
}

Eigen::MatrixXd CondensedSystem::dense_J(const StageLayout& L) const {
  Eigen::MatrixXd M = Eigen::MatrixXd::Zero(L.m, L.n);
  for (int t = 0; t < L.T; ++t) {
    M.block(L.row[t], L.offset[t], AB[t].rows(), AB[t].cols()) = AB[t];
    for (int i = 0; i < L.nx[t + 1]; ++i) M(L.row[t] + i, L.offset[t + 1] + i) = 1.0;
  }
  return M;
}

bool DenseKktSolver::factor(const StageLayout& L, const CondensedSystem& s, double delta_w) {
  xs_.clear();
  us_.clear();
  for (int t = 0; t <= L.T; ++t) {
    for (int i = 0; i < L.nx[t]; ++i) xs_.push_back(L.offset[t] + i);
    for (int i = 0; i < L.nu[t]; ++i) us_.push_back(L.offset[t] + L.nx[t] + i);
  }
  delta_w_ = delta_w;
  H_ = s.dense_H(L);
  J_ = s.dense_J(L);
  const int nX = static_cast<int>(xs_.size()), nU = static_cast<int>(us_.size());
  Jx_.resize(L.m, nX);
  Ju_.resize(L.m, nU);
  for (int j = 0; j < nX; ++j) Jx_.col(j) = J_.col(xs_[j]);
  for (int j = 0; j < nU; ++j) Ju_.col(j) = J_.col(us_[j]);
  lu_.compute(Jx_);
  Z_.setZero(L.n, nU);
  const Eigen::MatrixXd JxJu = lu_.solve(Ju_);
  for (int j = 0; j < nU; ++j) Z_(us_[j], j) = 1.0;
  for (int i = 0; i < nX; ++i) Z_.row(xs_[i]) = -JxJu.row(i);
  HZ_ = H_ * Z_ + delta_w * Z_;
  R_ = Z_.transpose() * HZ_;
  llt_.compute(R_);
  return llt_.info() == Eigen::Success;
}

bool DenseKktSolver::substitute(const StageLayout& L, const CondensedSystem& s, Eigen::VectorXd& d,
                                Eigen::VectorXd& y) {
  const int nX = static_cast<int>(xs_.size());
  p_.setZero(L.n);
  const Eigen::VectorXd px = lu_.solve(s.e);
  for (int i = 0; i < nX; ++i) p_[xs_[i]] = px[i];
  r_ = s.b - H_ * p_ - delta_w_ * p_;
  const Eigen::VectorXd du = llt_.solve(Z_.transpose() * r_);
  if (!du.allFinite()) return false;
  d = p_ + Z_ * du;
  r_ = s.b - H_ * d - delta_w_ * d;
  Eigen::VectorXd rx(nX);
  for (int i = 0; i < nX; ++i) rx[i] = r_[xs_[i]];
  y = lu_.transpose().solve(rx);
  return d.allFinite() && y.allFinite();
}

bool RiccatiKktSolver::factor(const StageLayout& L, const CondensedSystem& s, double delta_w) {
  const int T = L.T;
  st_.resize(T + 1);
  for (int t = 0; t <= T; ++t) {
    Stage& g = st_[t];
    const int nx = L.nx[t], nu = L.nu[t];
    g.Q = s.H[t].topLeftCorner(nx, nx);
    g.Q.diagonal().array() += delta_w;
    g.S = s.H[t].bottomLeftCorner(nu, nx);
    g.R = s.H[t].bottomRightCorner(nu, nu);
    g.R.diagonal().array() += delta_w;
    if (t < T) {
      g.A = -s.AB[t].leftCols(nx);
      g.B = -s.AB[t].rightCols(nu);
    }
  }
  for (int t = T; t >= 0; --t) {
    Stage& g = st_[t];
    if (t < T && L.agent_nx.empty()) {
      const Stage& n = st_[t + 1];
      g.PA.noalias() = n.P * g.A;
      g.PB.noalias() = n.P * g.B;
      g.Q.noalias() += g.A.transpose() * g.PA;
      g.S.noalias() += g.B.transpose() * g.PA;
      g.R.noalias() += g.B.transpose() * g.PB;
    } else if (t < T) {
      // A_t, B_t block diagonal by agent: agent k's rows (its x_{t+1}) meet only its own x_t and
      // u_t columns.
      const Stage& n = st_[t + 1];
      const int nx1 = L.nx[t + 1];
      g.PA.setZero(nx1, L.nx[t]);
      g.PB.setZero(nx1, L.nu[t]);
      const int K = static_cast<int>(L.agent_nx.size());
      for (int k = 0, ro = 0, xo = 0, uo = 0; k < K; ++k) {
        const int nr = L.agent_nx[k], nc = t > 0 ? L.agent_nx[k] : 0, nu = L.agent_nu[t][k];
        if (nc > 0)
          g.PA.middleCols(xo, nc).noalias() = n.P.middleCols(ro, nr) * g.A.block(ro, xo, nr, nc);
        if (nu > 0)
          g.PB.middleCols(uo, nu).noalias() = n.P.middleCols(ro, nr) * g.B.block(ro, uo, nr, nu);
        ro += nr;
        xo += nc;
        uo += nu;
      }
      for (int k = 0, ro = 0, xo = 0, uo = 0; k < K; ++k) {
        const int nr = L.agent_nx[k], nc = t > 0 ? L.agent_nx[k] : 0, nu = L.agent_nu[t][k];
        if (nc > 0)
          g.Q.middleRows(xo, nc).noalias() +=
              g.A.block(ro, xo, nr, nc).transpose() * g.PA.middleRows(ro, nr);
        if (nu > 0) {
          g.S.middleRows(uo, nu).noalias() +=
              g.B.block(ro, uo, nr, nu).transpose() * g.PA.middleRows(ro, nr);
          g.R.middleRows(uo, nu).noalias() +=
              g.B.block(ro, uo, nr, nu).transpose() * g.PB.middleRows(ro, nr);
        }
        ro += nr;
        xo += nc;
        uo += nu;
      }
    }
    if (g.R.rows() > 0) {
      g.llt.compute(g.R);
      if (g.llt.info() != Eigen::Success) return false;
      g.K = -g.llt.solve(g.S);
      g.P = g.Q;
      g.P.noalias() += g.S.transpose() * g.K;
    } else {
      g.K.resize(0, g.Q.rows());
      g.P = g.Q;
    }
    g.P = 0.5 * (g.P + g.P.transpose()).eval();
    if (!g.P.allFinite()) return false;
  }
  return true;
}

bool RiccatiKktSolver::substitute(const StageLayout& L, const CondensedSystem& s,
                                  Eigen::VectorXd& d, Eigen::VectorXd& y) {
  const int T = L.T;
  for (int t = T; t >= 0; --t) {
    Stage& g = st_[t];
    const int o = L.offset[t], nx = L.nx[t], nu = L.nu[t];
    g.q = -s.b.segment(o, nx);
    g.r = -s.b.segment(o + nx, nu);
    if (t < T) {
      const Stage& n = st_[t + 1];
      g.c = s.e.segment(L.row[t], L.nx[t + 1]);
      g.h = n.p;
      g.h.noalias() += n.P * g.c;
      g.q.noalias() += g.A.transpose() * g.h;
      g.r.noalias() += g.B.transpose() * g.h;
    }
    if (nu > 0) {
      g.k = -g.llt.solve(g.r);
      g.p = g.q;
      g.p.noalias() += g.S.transpose() * g.k;
    } else {
      g.k.resize(0);
      g.p = g.q;
    }
  }
  d.resize(L.n);
  y.resize(L.m);
  dx_.resize(0);
  for (int t = 0; t <= T; ++t) {
    const Stage& g = st_[t];
    du_ = g.k;
    du_.noalias() += g.K * dx_;
    d.segment(L.offset[t], L.nx[t]) = dx_;
    d.segment(L.offset[t] + L.nx[t], L.nu[t]) = du_;
    if (t < T) {
      next_ = g.c;
      next_.noalias() += g.A * dx_;
      next_.noalias() += g.B * du_;
      const Stage& n = st_[t + 1];
      y.segment(L.row[t], L.nx[t + 1]) = -(n.P * next_ + n.p);
      dx_ = next_;
    }
  }
  return d.allFinite() && y.allFinite();
}

}  // namespace rapid::solver::detail
