#include "ipm_linear.hpp"

#include <algorithm>

namespace rapid::solver::detail {

void CondensedSystem::set_zero(const StageLayout& L) {
  if (L.nx == bound_nx_ && L.nu == bound_nu_ && L.m == bound_m_) {
    for (auto& h : H) h.setZero();
    for (auto& a : AB) a.setZero();
    b.setZero();
    e.setZero();
    return;
  }
  bound_nx_ = L.nx;  // copy-assignment: capacity reused
  bound_nu_ = L.nu;
  bound_m_ = L.m;
  while (static_cast<int>(H.size()) > L.T + 1) H.pop_back();  // views: nothing to free
  while (static_cast<int>(H.size()) < L.T + 1) H.emplace_back(nullptr, 0, 0);
  while (static_cast<int>(AB.size()) > L.T) AB.pop_back();
  while (static_cast<int>(AB.size()) < L.T) AB.emplace_back(nullptr, 0, 0);
  for (int pass = 0; pass < 2; ++pass) {
    arena_.begin(pass == 0);
    for (int t = 0; t <= L.T; ++t) {
      const int k = L.nx[t] + L.nu[t];
      rebind(H[t], arena_.take(k * k), k, k);
      if (t < L.T) rebind(AB[t], arena_.take(L.nx[t + 1] * k), L.nx[t + 1], k);
    }
    rebind(b, arena_.take(L.n), L.n);
    rebind(e, arena_.take(L.m), L.m);
  }
  for (auto& h : H) h.setZero();
  for (auto& a : AB) a.setZero();
  b.setZero();
  e.setZero();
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

bool DenseKktSolver::substitute(const StageLayout& L, const CondensedSystem& s,
                                Eigen::Ref<Eigen::VectorXd> d, Eigen::Ref<Eigen::VectorXd> y) {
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

void RiccatiKktSolver::bind(const StageLayout& L) {
  if (L.nx == bound_nx_ && L.nu == bound_nu_) return;
  bound_nx_ = L.nx;  // copy-assignment: capacity reused
  bound_nu_ = L.nu;
  const int T = L.T;
  st_.resize(T + 1);  // views: a smaller T frees nothing, a larger one within capacity allocates
  int max_nx = 0, max_nu = 0;
  for (int t = 0; t <= T; ++t) {
    max_nx = std::max(max_nx, L.nx[t]);
    max_nu = std::max(max_nu, L.nu[t]);
  }
  for (int pass = 0; pass < 2; ++pass) {
    arena_.begin(pass == 0);
    for (int t = 0; t <= T; ++t) {
      Stage& g = st_[t];
      const int nx = L.nx[t], nu = L.nu[t], nx1 = t < T ? L.nx[t + 1] : 0;
      rebind(g.Q, arena_.take(nx * nx), nx, nx);
      rebind(g.S, arena_.take(nu * nx), nu, nx);
      rebind(g.R, arena_.take(nu * nu), nu, nu);
      rebind(g.A, arena_.take(nx1 * nx), nx1, nx);
      rebind(g.B, arena_.take(nx1 * nu), nx1, nu);
      rebind(g.P, arena_.take(nx * nx), nx, nx);
      rebind(g.W, arena_.take(nu * nx), nu, nx);
      rebind(g.PA, arena_.take(nx1 * nx), nx1, nx);
      rebind(g.PB, arena_.take(nx1 * nu), nx1, nu);
      rebind(g.q, arena_.take(nx), nx);
      rebind(g.r, arena_.take(nu), nu);
      rebind(g.c, arena_.take(nx1), nx1);
      rebind(g.p, arena_.take(nx), nx);
      rebind(g.k, arena_.take(nu), nu);
      rebind(g.h, arena_.take(nx1), nx1);
    }
    // Full capacity; substitute() re-views them at each stage's size.
    rebind(dx_, arena_.take(max_nx), max_nx);
    rebind(du_, arena_.take(max_nu), max_nu);
    rebind(next_, arena_.take(max_nx), max_nx);
    rebind(tmp_, arena_.take(max_nx), max_nx);
  }
}

bool RiccatiKktSolver::factor(const StageLayout& L, const CondensedSystem& s, double delta_w) {
  const int T = L.T;
  bind(L);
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
      g.PA.setZero();
      g.PB.setZero();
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
      // In place: R becomes its factor (the same arithmetic as Eigen::LLT on a copy).
      Eigen::LLT<Eigen::Ref<Eigen::MatrixXd>> llt(g.R);
      if (llt.info() != Eigen::Success) return false;
      // P = Q - S^T R^-1 S = Q - W^T W with W = L^-1 S: one triangular solve and a symmetric
      // rank update of the lower triangle (half the flops of forming K = -R^-1 S and S^T K),
      // mirrored into the upper one, so P is exactly symmetric.
      g.W = g.S;
      g.R.triangularView<Eigen::Lower>().solveInPlace(g.W);
      g.P = g.Q;
      g.P.selfadjointView<Eigen::Lower>().rankUpdate(g.W.transpose(), -1.0);
    } else {
      g.P = g.Q;
    }
    for (Eigen::Index j = 1; j < g.P.cols(); ++j)  // the upper triangle from the lower
      g.P.col(j).head(j) = g.P.row(j).head(j).transpose();
    if (!g.P.allFinite()) return false;
  }
  return true;
}

bool RiccatiKktSolver::substitute(const StageLayout& L, const CondensedSystem& s,
                                  Eigen::Ref<Eigen::VectorXd> d, Eigen::Ref<Eigen::VectorXd> y) {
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
      // k holds L^-1 r; the step's du = -L^-T (L^-1 r + W dx), and p = q - S^T R^-1 r.
      g.k = g.r;
      g.R.triangularView<Eigen::Lower>().solveInPlace(g.k);
      g.p = g.q;
      g.p.noalias() -= g.W.transpose() * g.k;
    } else {
      g.p = g.q;
    }
  }
  if (d.size() != L.n || y.size() != L.m) return false;
  // dx_, du_, next_, tmp_ hold their capacity; the stage's sizes are views of their heads.
  int nxt = 0;  // dx_'s size: x_t's (none at t = 0)
  for (int t = 0; t <= T; ++t) {
    const Stage& g = st_[t];
    const auto dx = dx_.head(nxt);
    auto du = du_.head(L.nu[t]);
    du = g.k;
    du.noalias() += g.W * dx;
    g.R.triangularView<Eigen::Lower>().adjoint().solveInPlace(du);
    du = -du;
    d.segment(L.offset[t], L.nx[t]) = dx;
    d.segment(L.offset[t] + L.nx[t], L.nu[t]) = du;
    if (t < T) {
      const int nx1 = L.nx[t + 1];
      auto next = next_.head(nx1);
      next = g.c;
      next.noalias() += g.A * dx;
      next.noalias() += g.B * du;
      const Stage& n = st_[t + 1];
      auto tmp = tmp_.head(nx1);
      tmp.noalias() = n.P * next;
      tmp += n.p;
      y.segment(L.row[t], nx1) = -tmp;
      dx_.head(nx1) = next;
      nxt = nx1;
    }
  }
  return d.allFinite() && y.allFinite();
}

}  // namespace rapid::solver::detail
