#include "ipm_solver.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "../ocp_tnlp.hpp"

namespace rapid::solver::detail {

namespace {
constexpr double kInfBound = 1e19;            // Ipopt's nlp_lower/upper_bound_inf
constexpr double kSMax = 100.0;               // s_max of the scaled optimality error
constexpr double kKappaSoc = 0.99;            // corrections go on while theta falls by this factor
constexpr double kRestorationProximal = 1.0;  // weight of |dx|^2 in the restoration step
constexpr int kMaxRestorationSteps = 30;
constexpr double kTinyStep = 10 * std::numeric_limits<double>::epsilon();
// Closest a step may bring a slack to its bound, relative to max(1, |bound|).
constexpr double kResolution = 10 * std::numeric_limits<double>::epsilon();
bool has_lo(double v) {
  return v > -kInfBound;
}
bool has_hi(double v) {
  return v < kInfBound;
}

// x pushed inside [lo, hi] (Ipopt's bound_push = bound_frac = push).
double push_inside(double x, double lo, double hi, double push) {
  const bool l = has_lo(lo), h = has_hi(hi);
  if (l && h) {
    const double pl = std::min(push * std::max(1.0, std::abs(lo)), push * (hi - lo));
    const double pu = std::min(push * std::max(1.0, std::abs(hi)), push * (hi - lo));
    return std::clamp(x, lo + pl, hi - pu);
  }
  if (l) return std::max(x, lo + push * std::max(1.0, std::abs(lo)));
  if (h) return std::min(x, hi - push * std::max(1.0, std::abs(hi)));
  return x;
}
}  // namespace

const char* to_string(IpmStatus s) {
  switch (s) {
    case IpmStatus::converged:
      return "converged";
    case IpmStatus::acceptable:
      return "acceptable";
    case IpmStatus::iteration_limit:
      return "iteration_limit";
    case IpmStatus::time_limit:
      return "time_limit";
    case IpmStatus::infeasible:
      return "infeasible";
    case IpmStatus::restoration_failed:
      return "restoration_failed";
    case IpmStatus::error:
      return "error";
  }
  return "error";
}

std::vector<std::string> IpmOptions::validate() const {
  std::vector<std::string> e;
  if (max_iterations < 0) e.push_back("max_iterations: must be >= 0");
  if (!(tol > 0)) e.push_back("tol: must be > 0");
  if (!(complementarity_tol > 0)) e.push_back("complementarity_tol: must be > 0");
  if (!(constraint_tol > 0)) e.push_back("constraint_tol: must be > 0");
  if (!(acceptable_tol >= tol)) e.push_back("acceptable_tol: must be >= tol");
  if (!(mu_init > 0)) e.push_back("mu_init: must be > 0");
  if (!(warm_mu_init > 0)) e.push_back("warm_mu_init: must be > 0");
  if (!(mu_min > 0) || mu_min > std::min(mu_init, warm_mu_init))
    e.push_back("mu_min: must be > 0 and <= mu_init, warm_mu_init");
  if (!(kappa_mu > 0 && kappa_mu < 1)) e.push_back("kappa_mu: must be in (0, 1)");
  if (!(theta_mu > 1 && theta_mu < 2)) e.push_back("theta_mu: must be in (1, 2)");
  if (!(kappa_eps > 0)) e.push_back("kappa_eps: must be > 0");
  if (!(tau_min > 0 && tau_min < 1)) e.push_back("tau_min: must be in (0, 1)");
  if (!(bound_push > 0 && bound_push < 0.5)) e.push_back("bound_push: must be in (0, 0.5)");
  if (!(warm_bound_push > 0 && warm_bound_push < 0.5))
    e.push_back("warm_bound_push: must be in (0, 0.5)");
  if (!(warm_infeasible_scale >= 0)) e.push_back("warm_infeasible_scale: must be >= 0");
  if (!(warm_infeasible_max > 0 && warm_infeasible_max < 0.5))
    e.push_back("warm_infeasible_max: must be in (0, 0.5)");
  if (!(warm_infeasible_min >= 0)) e.push_back("warm_infeasible_min: must be >= 0");
  if (!(kappa_sigma >= 1)) e.push_back("kappa_sigma: must be >= 1");
  if (!(bound_relax >= 0 && bound_relax < 1e-4)) e.push_back("bound_relax: must be in [0, 1e-4)");
  if (!(gamma_theta > 0 && gamma_theta < 1)) e.push_back("gamma_theta: must be in (0, 1)");
  if (!(gamma_phi > 0 && gamma_phi < 1)) e.push_back("gamma_phi: must be in (0, 1)");
  if (!(eta_phi > 0 && eta_phi < 0.5)) e.push_back("eta_phi: must be in (0, 0.5)");
  if (!(gamma_alpha > 0 && gamma_alpha <= 1)) e.push_back("gamma_alpha: must be in (0, 1]");
  if (!(delta > 0)) e.push_back("delta: must be > 0");
  if (!(s_theta > 1)) e.push_back("s_theta: must be > 1");
  if (!(s_phi >= 1)) e.push_back("s_phi: must be >= 1");
  if (max_soc < 0) e.push_back("max_soc: must be >= 0");
  if (!(delta_w_init > 0 && delta_w_min > 0 && delta_w_min <= delta_w_init &&
        delta_w_init < delta_w_max))
    e.push_back("delta_w_init: need 0 < delta_w_min <= delta_w_init < delta_w_max");
  if (!(kappa_w_minus > 0 && kappa_w_minus < 1)) e.push_back("kappa_w_minus: must be in (0, 1)");
  if (!(kappa_w_plus > 1 && kappa_w_plus_first > 1))
    e.push_back("kappa_w_plus: kappa_w_plus and kappa_w_plus_first must be > 1");
  return e;
}

namespace {

// One solve's state; all buffers are the workspace's.
class Solver {
 public:
  Solver(OcpTnlp& nlp, const IpmOptions& o, IpmWorkspace& w)
      : nlp_(nlp),
        o_(o),
        w_(w),
        var_time_(w.var_time),
        row_ptr_(w.row_ptr),
        row_idx_(w.row_idx),
        stage_(w.stage),
        row_stage_(w.row_stage),
        rd_(w.rd),
        rs_(w.rs),
        keep_(w.keep) {}

  void run(const IpmStart& start, IpmResult& res);

 private:
  bool setup(const IpmStart& start);
  bool eval_at(const std::vector<double>& x, const std::vector<double>& s, double* f, double* theta,
               double* phi);
  bool eval_derivatives();
  void assemble(bool soc_only);
  bool factor_solve();
  double barrier_phi(double f, const std::vector<double>& x, const std::vector<double>& s) const;

  OcpTnlp& nlp_;
  const IpmOptions& o_;
  IpmWorkspace& w_;
  int n_ = 0, m_ = 0, nnz_j_ = 0, nnz_h_ = 0, nf_ = 0, mi_ = 0;
  double mu_ = 0, delta_w_last_ = 0, delta_w_ = 0;
  // The workspace's (names of the solver's own).
  std::vector<int>& var_time_;
  std::vector<int>&row_ptr_, &row_idx_;  // inequality rows' Jacobian entries (CSR over ineq index)
  std::vector<int>&stage_, &row_stage_;  // stage of each free position, of each dynamics row
  std::vector<double>&rd_, &rs_;         // d(x) - s and the slack stationarity with mu
  IpmWorkspace::Kept& keep_;             // the step before second-order corrections
};

bool Solver::setup(const IpmStart& start) {
  Ipopt::Index n, m, nj, nh;
  Ipopt::TNLP::IndexStyleEnum style;
  nlp_.get_nlp_info(n, m, nj, nh, style);
  n_ = n;
  m_ = m;
  nnz_j_ = nj;
  nnz_h_ = nh;
  if (static_cast<int>(start.x.size()) != n_) return false;
  if (start.has_duals &&
      (static_cast<int>(start.z_l.size()) != n_ || static_cast<int>(start.z_u.size()) != n_ ||
       static_cast<int>(start.lambda.size()) != m_))
    return false;
  auto& W = w_;
  W.xl.resize(n_);
  W.xu.resize(n_);
  W.gl.resize(m_);
  W.gu.resize(m_);
  nlp_.get_bounds_info(n_, W.xl.data(), W.xu.data(), m_, W.gl.data(), W.gu.data());
  // Ipopt's bound_relax_factor: every finite one-sided bound moves out by a relative
  // bound_relax, so bounds that are active together (a box bound and the speed row) are not
  // degenerate in the barrier; fixed variables and equality rows are not relaxed.
  auto relax = [&](double& lo, double& hi) {
    if (lo == hi) return;
    if (has_lo(lo)) lo -= o_.bound_relax * std::max(1.0, std::abs(lo));
    if (has_hi(hi)) hi += o_.bound_relax * std::max(1.0, std::abs(hi));
  };
  for (int i = 0; i < n_; ++i) relax(W.xl[i], W.xu[i]);
  for (int j = 0; j < m_; ++j) relax(W.gl[j], W.gu[j]);
  W.jr.resize(nnz_j_);
  W.jc.resize(nnz_j_);
  W.jac.resize(nnz_j_);
  W.hr.resize(nnz_h_);
  W.hc.resize(nnz_h_);
  W.hess.resize(nnz_h_);
  nlp_.eval_jac_g(n_, nullptr, false, m_, nnz_j_, W.jr.data(), W.jc.data(), nullptr);
  nlp_.eval_h(n_, nullptr, false, 1.0, m_, nullptr, false, nnz_h_, W.hr.data(), W.hc.data(),
              nullptr);

  // The agent-major layout of ocp_problem.hpp -> stage order.
  const OcpProblem& P = nlp_.problem();
  const int T = P.T;
  const int K = static_cast<int>(P.agents.size());
  std::vector<int>&off = W.agent_off, &nx = W.agent_nx, &nu = W.agent_nu, &dyn = W.agent_dyn;
  off.assign(K, 0);
  nx.assign(K, 0);
  nu.assign(K, 0);
  dyn.assign(K, 0);
  int o = 0, r = 0;
  for (int k = 0; k < K; ++k) {
    nx[k] = P.agents[k].model->nx();
    nu[k] = P.agents[k].model->nu();
    off[k] = o;
    dyn[k] = r;
    o += T * (nx[k] + nu[k]);
    r += T * nx[k];
  }
  const int n_agents = o, m_dyn = r;
  var_time_.assign(n_, T);
  for (int k = 0; k < K; ++k)
    for (int t = 0; t < T; ++t) {
      for (int c = 0; c < nu[k]; ++c) var_time_[off[k] + t * (nx[k] + nu[k]) + c] = t;
      for (int c = 0; c < nx[k]; ++c) var_time_[off[k] + t * (nx[k] + nu[k]) + nu[k] + c] = t + 1;
    }
  // Slacks: the stage of their row (any agent variable in it).
  std::vector<int>&slack_t = W.slack_t, &row_t = W.row_t;
  slack_t.assign(n_ - n_agents, T);
  row_t.assign(m_, -1);
  for (int e = 0; e < nnz_j_; ++e)
    if (W.jc[e] < n_agents) row_t[W.jr[e]] = std::max(row_t[W.jr[e]], var_time_[W.jc[e]]);
  for (int e = 0; e < nnz_j_; ++e)
    if (W.jc[e] >= n_agents && row_t[W.jr[e]] >= 0) slack_t[W.jc[e] - n_agents] = row_t[W.jr[e]];
  for (int i = n_agents; i < n_; ++i) var_time_[i] = slack_t[i - n_agents];

  StageLayout& L = W.layout;
  L.T = T;
  L.nx.assign(T + 1, 0);
  L.nu.assign(T + 1, 0);
  L.offset.assign(T + 1, 0);
  L.row.assign(T, 0);
  W.free_pos.assign(n_, -1);
  L.agent_nx = nx;
  // Rows and entries beyond T, K are kept (their storage serves a larger problem later).
  if (static_cast<int>(L.agent_nu.size()) < T) L.agent_nu.resize(T);
  for (int t = 0; t < T; ++t) L.agent_nu[t].assign(K, 0);
  std::vector<int>& agent_of_pos = W.agent_of_pos;  // -1: a slack
  agent_of_pos.assign(n_, -1);
  int pos = 0;
  for (int t = 0; t <= T; ++t) {
    L.offset[t] = pos;
    if (t >= 1)
      for (int k = 0; k < K; ++k)
        for (int c = 0; c < nx[k]; ++c) {
          agent_of_pos[pos] = k;
          W.free_pos[off[k] + (t - 1) * (nx[k] + nu[k]) + nu[k] + c] = pos++;
        }
    L.nx[t] = pos - L.offset[t];
    if (t < T)
      for (int k = 0; k < K; ++k)
        for (int c = 0; c < nu[k]; ++c) {
          const int i = off[k] + t * (nx[k] + nu[k]) + c;
          if (W.xl[i] == W.xu[i]) continue;
          ++L.agent_nu[t][k];
          agent_of_pos[pos] = k;
          W.free_pos[i] = pos++;
        }
    for (int i = n_agents; i < n_; ++i)
      if (var_time_[i] == t && W.xl[i] != W.xu[i]) W.free_pos[i] = pos++;
    L.nu[t] = pos - L.offset[t] - L.nx[t];
  }
  nf_ = L.n = pos;
  W.eq_pos.assign(m_, -1);
  int row = 0;
  for (int t = 0; t < T; ++t) {
    L.row[t] = row;
    for (int k = 0; k < K; ++k)
      for (int c = 0; c < nx[k]; ++c) W.eq_pos[dyn[k] + t * nx[k] + c] = row++;
  }
  L.m = row;
  if (row != m_dyn) return false;
  for (int j = 0; j < m_; ++j)
    if ((W.gl[j] == W.gu[j]) != (W.eq_pos[j] >= 0)) return false;  // only dynamics are equalities
  W.ineq_rows.clear();
  std::vector<int>& ineq_of = W.ineq_of;
  ineq_of.assign(m_, -1);
  for (int j = 0; j < m_; ++j)
    if (W.eq_pos[j] < 0) {
      ineq_of[j] = static_cast<int>(W.ineq_rows.size());
      W.ineq_rows.push_back(j);
    }
  mi_ = static_cast<int>(W.ineq_rows.size());
  row_ptr_.assign(mi_ + 1, 0);
  for (int e = 0; e < nnz_j_; ++e)
    if (ineq_of[W.jr[e]] >= 0 && W.free_pos[W.jc[e]] >= 0) ++row_ptr_[ineq_of[W.jr[e]] + 1];
  for (int i = 0; i < mi_; ++i) row_ptr_[i + 1] += row_ptr_[i];
  row_idx_.assign(row_ptr_[mi_], 0);
  {
    std::vector<int>& fill = W.fill;
    fill.assign(row_ptr_.begin(), row_ptr_.end() - 1);
    for (int e = 0; e < nnz_j_; ++e)
      if (ineq_of[W.jr[e]] >= 0 && W.free_pos[W.jc[e]] >= 0) row_idx_[fill[ineq_of[W.jr[e]]]++] = e;
  }

  // Stage of every position and dynamics row; every Hessian entry, condensed row and dynamics
  // Jacobian entry must stay within one stage (the identity on x_{t+1} aside): the structure
  // the Riccati recursion relies on.
  stage_.assign(nf_, 0);
  for (int t = 0; t <= T; ++t)
    for (int i = 0; i < L.nx[t] + L.nu[t]; ++i) stage_[L.offset[t] + i] = t;
  row_stage_.assign(L.m, 0);
  for (int t = 0; t < T; ++t)
    for (int i = 0; i < L.nx[t + 1]; ++i) row_stage_[L.row[t] + i] = t;
  for (int e = 0; e < nnz_h_; ++e) {
    const int a = W.free_pos[W.hr[e]], c = W.free_pos[W.hc[e]];
    if (a >= 0 && c >= 0 && stage_[a] != stage_[c]) return false;
  }
  for (int e = 0; e < nnz_j_; ++e) {
    const int r = W.eq_pos[W.jr[e]], c = W.free_pos[W.jc[e]];
    if (r < 0 || c < 0) continue;
    const int t = row_stage_[r];
    if (stage_[c] == t) {
      // Block diagonal by agent: a dynamics row of agent k meets only agent k's variables.
      const int k = agent_of_pos[L.offset[t + 1] + (r - L.row[t])];
      if (agent_of_pos[c] != k) return false;
      continue;
    }
    if (stage_[c] != t + 1 || c - L.offset[t + 1] != r - L.row[t]) return false;
  }
  for (int i = 0; i < mi_; ++i)
    for (int p = row_ptr_[i]; p < row_ptr_[i + 1]; ++p)
      if (stage_[W.free_pos[W.jc[row_idx_[p]]]] != stage_[W.free_pos[W.jc[row_idx_[row_ptr_[i]]]]])
        return false;

  // The start.
  const bool warm = start.has_duals;  // dual values to start from
  double push = start.warm ? o_.warm_bound_push : o_.bound_push;
  mu_ = start.warm ? o_.warm_mu_init : o_.mu_init;
  // x pushed inside its bounds, its bound multipliers, g there.
  auto place = [&](double p) {
    W.x = start.x;
    W.zl.assign(n_, 0.0);
    W.zu.assign(n_, 0.0);
    for (int i = 0; i < n_; ++i) {
      if (W.free_pos[i] < 0) {
        W.x[i] = W.xl[i];
        continue;
      }
      W.x[i] = push_inside(W.x[i], W.xl[i], W.xu[i], p);
      if (has_lo(W.xl[i])) W.zl[i] = warm ? std::max(start.z_l[i], p) : 1.0;
      if (has_hi(W.xu[i])) W.zu[i] = warm ? std::max(start.z_u[i], p) : 1.0;
    }
    W.g.resize(m_);
    return nlp_.eval_g(n_, W.x.data(), true, m_, W.g.data());
  };
  if (!place(push)) return false;
  if (start.warm && o_.warm_infeasible_scale > 0) {
    // A warm start far from feasible (the shifted plan no longer fits the new snapshot) starts
    // at a larger barrier parameter and push, in proportion to its row violation: at mu 1e-6
    // and pushes 1e-6 its steps were cut short by the fraction to the boundary (or the line
    // search) for tens of iterations, and Table IV's ego hit the iteration cap.
    double v = 0;
    for (int j = 0; j < m_; ++j)
      v = std::max({v, W.gl[j] - W.g[j], W.g[j] - W.gu[j],
                    W.eq_pos[j] >= 0 ? std::abs(W.g[j] - W.gl[j]) : 0.0});
    if (v >= o_.warm_infeasible_min) {
      const double scaled = std::min(o_.warm_infeasible_max, o_.warm_infeasible_scale * v);
      mu_ = std::max(mu_, scaled);
      push = std::max(push, scaled);
      if (!place(push)) return false;
    }
  }
  if (warm)
    W.y = start.lambda;
  else
    W.y.assign(m_, 0.0);
  W.grad.resize(n_);
  W.gt.resize(m_);
  W.xt.resize(n_);
  W.s.resize(mi_);
  W.vl.assign(mi_, 0.0);
  W.vu.assign(mi_, 0.0);
  W.st.resize(mi_);
  for (int i = 0; i < mi_; ++i) {
    const int j = W.ineq_rows[i];
    W.s[i] = push_inside(W.g[j], W.gl[j], W.gu[j], push);
    if (has_lo(W.gl[j])) W.vl[i] = warm ? std::max(-W.y[j], push) : 1.0;
    if (has_hi(W.gu[j])) W.vu[i] = warm ? std::max(W.y[j], push) : 1.0;
    if (!warm) W.y[j] = W.vu[i] - W.vl[i];
  }
  rd_.resize(mi_);
  rs_.resize(mi_);
  return true;
}

double Solver::barrier_phi(double f, const std::vector<double>& x,
                           const std::vector<double>& s) const {
  double phi = f;
  for (int i = 0; i < n_; ++i) {
    if (w_.free_pos[i] < 0) continue;
    if (has_lo(w_.xl[i])) phi -= mu_ * std::log(x[i] - w_.xl[i]);
    if (has_hi(w_.xu[i])) phi -= mu_ * std::log(w_.xu[i] - x[i]);
  }
  for (int i = 0; i < mi_; ++i) {
    const int j = w_.ineq_rows[i];
    if (has_lo(w_.gl[j])) phi -= mu_ * std::log(s[i] - w_.gl[j]);
    if (has_hi(w_.gu[j])) phi -= mu_ * std::log(w_.gu[j] - s[i]);
  }
  return phi;
}

// f, theta (1-norm of the constraint residuals) and the barrier objective at (x, s); g into gt.
bool Solver::eval_at(const std::vector<double>& x, const std::vector<double>& s, double* f,
                     double* theta, double* phi) {
  if (!nlp_.eval_f(n_, x.data(), true, *f)) return false;
  if (!nlp_.eval_g(n_, x.data(), false, m_, w_.gt.data())) return false;
  double th = 0;
  for (int j = 0; j < m_; ++j)
    if (w_.eq_pos[j] >= 0) th += std::abs(w_.gt[j] - w_.gl[j]);
  for (int i = 0; i < mi_; ++i) th += std::abs(w_.gt[w_.ineq_rows[i]] - s[i]);
  *theta = th;
  *phi = barrier_phi(*f, x, s);
  return std::isfinite(*phi) && std::isfinite(th);
}

bool Solver::factor_solve() {
  auto& W = w_;
  W.d.resize(W.layout.n);
  W.dy.resize(W.layout.m);
  Eigen::Map<Eigen::VectorXd> d(W.d.data(), W.layout.n), dy(W.dy.data(), W.layout.m);
  auto attempt = [&](double dw) {
    return o_.linear_solver == IpmLinearSolver::dense ? W.dense.solve(W.layout, W.sys, dw, d, dy)
                                                      : W.riccati.solve(W.layout, W.sys, dw, d, dy);
  };
  delta_w_ = 0;
  if (attempt(0.0)) return true;
  delta_w_ = delta_w_last_ == 0 ? o_.delta_w_init
                                : std::max(o_.delta_w_min, o_.kappa_w_minus * delta_w_last_);
  const double grow = delta_w_last_ == 0 ? o_.kappa_w_plus_first : o_.kappa_w_plus;
  while (!attempt(delta_w_)) {
    delta_w_ *= grow;
    if (delta_w_ > o_.delta_w_max) return false;
  }
  delta_w_last_ = delta_w_;
  return true;
}

}  // namespace

void Solver::run(const IpmStart& start, IpmResult& res) {
  auto& W = w_;
  res.status = IpmStatus::error;
  res.objective = 0;
  res.iterations = 0;
  res.trace.clear();
  res.point.x.clear();
  res.point.z_l.clear();
  res.point.z_u.clear();
  res.point.lambda.clear();
  if (!o_.validate().empty()) return;
  // Entries: one per iteration, one more per return from restoration (at most one per two).
  res.trace.reserve(2 * static_cast<size_t>(o_.max_iterations) + 2);
  W.filter.reserve(2 * static_cast<size_t>(o_.max_iterations) + 2);
  if (!setup(start)) return;
  const StageLayout& L = W.layout;
  CondensedSystem& S = W.sys;
  double f = 0, theta = 0, phi = 0;
  if (!eval_at(W.x, W.s, &f, &theta, &phi)) return;
  W.g = W.gt;
  const double theta_max = 1e4 * std::max(1.0, theta), theta_min = 1e-4 * std::max(1.0, theta);
  W.filter.clear();
  W.dx_flat.assign(n_, 0.0);
  std::vector<double>&gphi_x = W.gphi_x, &sl = W.sl, &su = W.su;
  gphi_x.assign(n_, 0.0);
  sl.assign(mi_, 0.0);
  su.assign(mi_, 0.0);
  int iter = 0;
  double alpha_pr = 0, alpha_du = 0;
  int ls_trials = 0;
  bool soc_used = false;
  // z, v after a step with dual step length az, kept within kappa_sigma of mu / slack.
  auto update_bound_multipliers = [&](double az) {
    for (int i = 0; i < n_; ++i) {
      if (W.free_pos[i] < 0) continue;
      if (has_lo(W.xl[i])) {
        const double s_i = W.x[i] - W.xl[i];
        W.zl[i] = std::clamp(W.zl[i] + az * W.dzl[i], mu_ / (o_.kappa_sigma * s_i),
                             o_.kappa_sigma * mu_ / s_i);
      }
      if (has_hi(W.xu[i])) {
        const double s_i = W.xu[i] - W.x[i];
        W.zu[i] = std::clamp(W.zu[i] + az * W.dzu[i], mu_ / (o_.kappa_sigma * s_i),
                             o_.kappa_sigma * mu_ / s_i);
      }
    }
    for (int i = 0; i < mi_; ++i) {
      const int j = W.ineq_rows[i];
      if (has_lo(W.gl[j])) {
        const double s_i = W.s[i] - W.gl[j];
        W.vl[i] = std::clamp(W.vl[i] + az * W.dvl[i], mu_ / (o_.kappa_sigma * s_i),
                             o_.kappa_sigma * mu_ / s_i);
      }
      if (has_hi(W.gu[j])) {
        const double s_i = W.gu[j] - W.s[i];
        W.vu[i] = std::clamp(W.vu[i] + az * W.dvu[i], mu_ / (o_.kappa_sigma * s_i),
                             o_.kappa_sigma * mu_ / s_i);
      }
    }
  };
  res.status = IpmStatus::iteration_limit;
  for (;;) {
    // Derivatives and the optimality errors at the current point.
    if (!nlp_.eval_grad_f(n_, W.x.data(), false, W.grad.data()) ||
        !nlp_.eval_jac_g(n_, W.x.data(), false, m_, nnz_j_, nullptr, nullptr, W.jac.data())) {
      res.status = IpmStatus::error;
      break;
    }
    // grad_x L (free variables), in gphi_x.
    for (int i = 0; i < n_; ++i) gphi_x[i] = W.grad[i];
    for (int e = 0; e < nnz_j_; ++e) gphi_x[W.jc[e]] += W.jac[e] * W.y[W.jr[e]];
    double inf_du = 0, inf_pr = 0, compl0 = 0, compl_mu = 0, compl_min = 0;
    double sum_mult = 0, sum_z = 0;
    int n_mult = m_, n_z = 0;
    auto pair = [&](double slack, double z) {
      compl0 = std::max(compl0, std::abs(slack * z));
      compl_mu = std::max(compl_mu, std::abs(slack * z - mu_));
      compl_min = std::max(compl_min, std::abs(std::min(slack, z)));
      sum_z += std::abs(z);
      ++n_z;
    };
    for (int i = 0; i < n_; ++i) {
      if (W.free_pos[i] < 0) continue;
      inf_du = std::max(inf_du, std::abs(gphi_x[i] - W.zl[i] + W.zu[i]));
      if (has_lo(W.xl[i])) pair(W.x[i] - W.xl[i], W.zl[i]);
      if (has_hi(W.xu[i])) pair(W.xu[i] - W.x[i], W.zu[i]);
    }
    for (int j = 0; j < m_; ++j) {
      sum_mult += std::abs(W.y[j]);
      if (W.eq_pos[j] >= 0) inf_pr = std::max(inf_pr, std::abs(W.g[j] - W.gl[j]));
    }
    for (int i = 0; i < mi_; ++i) {
      const int j = W.ineq_rows[i];
      inf_pr = std::max(inf_pr, std::abs(W.g[j] - W.s[i]));
      inf_du = std::max(inf_du, std::abs(-W.y[j] - W.vl[i] + W.vu[i]));
      if (has_lo(W.gl[j])) pair(W.s[i] - W.gl[j], W.vl[i]);
      if (has_hi(W.gu[j])) pair(W.gu[j] - W.s[i], W.vu[i]);
    }
    const double s_d = std::max(kSMax, (sum_mult + sum_z) / std::max(1, n_mult + n_z)) / kSMax;
    const double s_c = std::max(kSMax, sum_z / std::max(1, n_z)) / kSMax;
    const double e0 = std::max({inf_du / s_d, inf_pr, compl0 / s_c});
    {
      IpmIteration it;
      it.objective = f;
      it.inf_pr = inf_pr;
      it.inf_du = inf_du;
      it.mu = mu_;
      it.alpha_pr = alpha_pr;
      it.alpha_du = alpha_du;
      it.delta_w = delta_w_;
      it.ls_trials = ls_trials;
      it.soc = soc_used;
      res.trace.push_back(it);
    }
    if (e0 <= o_.tol && compl_min <= o_.complementarity_tol && inf_pr <= o_.constraint_tol) {
      res.status = IpmStatus::converged;
      break;
    }
    if (iter >= o_.max_iterations) {
      res.status = IpmStatus::iteration_limit;
      break;
    }
    if (o_.deadline && std::chrono::steady_clock::now() >= *o_.deadline) {
      res.status = IpmStatus::time_limit;
      break;
    }
    // Monotone barrier update (Fiacco-McCormick).
    for (;;) {
      double cm = 0;
      for (int i = 0; i < n_; ++i) {
        if (W.free_pos[i] < 0) continue;
        if (has_lo(W.xl[i])) cm = std::max(cm, std::abs((W.x[i] - W.xl[i]) * W.zl[i] - mu_));
        if (has_hi(W.xu[i])) cm = std::max(cm, std::abs((W.xu[i] - W.x[i]) * W.zu[i] - mu_));
      }
      for (int i = 0; i < mi_; ++i) {
        const int j = W.ineq_rows[i];
        if (has_lo(W.gl[j])) cm = std::max(cm, std::abs((W.s[i] - W.gl[j]) * W.vl[i] - mu_));
        if (has_hi(W.gu[j])) cm = std::max(cm, std::abs((W.gu[j] - W.s[i]) * W.vu[i] - mu_));
      }
      const double e_mu = std::max({inf_du / s_d, inf_pr, cm / s_c});
      if (e_mu > o_.kappa_eps * mu_ || mu_ <= o_.mu_min) break;
      mu_ = std::max(o_.mu_min, std::min(o_.kappa_mu * mu_, std::pow(mu_, o_.theta_mu)));
      W.filter.clear();
    }
    (void)compl_mu;
    const double tau = std::max(o_.tau_min, 1.0 - mu_);

    // The condensed Newton system in stage order.
    if (!nlp_.eval_h(n_, W.x.data(), false, 1.0, m_, W.y.data(), true, nnz_h_, nullptr, nullptr,
                     W.hess.data())) {
      res.status = IpmStatus::error;
      break;
    }
    // The condensed system at the current point; `resto`: the restoration phase's (no
    // objective: min of a proximal term and the barrier subject to the linearised rows).
    auto assemble = [&](bool resto) {
      S.set_zero(L);
      for (int e = 0; e < (resto ? 0 : nnz_h_); ++e) {
        const int a = W.free_pos[W.hr[e]], c = W.free_pos[W.hc[e]];
        if (a < 0 || c < 0) continue;
        const int t = stage_[a], la = a - L.offset[t], lc = c - L.offset[t];
        S.H[t](la, lc) += W.hess[e];
        if (a != c) S.H[t](lc, la) += W.hess[e];
      }
      for (int e = 0; e < nnz_j_; ++e) {
        const int r = W.eq_pos[W.jr[e]], c = W.free_pos[W.jc[e]];
        if (r < 0 || c < 0) continue;
        const int t = row_stage_[r];
        if (stage_[c] == t) S.AB[t](r - L.row[t], c - L.offset[t]) += W.jac[e];
        // else: the identity on x_{t+1} (checked in setup)
      }
      for (int i = 0; i < n_; ++i) {
        const int a = W.free_pos[i];
        if (a < 0) continue;
        double sig = resto ? kRestorationProximal : 0, gb = resto ? 0 : gphi_x[i];
        if (has_lo(W.xl[i])) {
          sig += W.zl[i] / (W.x[i] - W.xl[i]);
          gb -= mu_ / (W.x[i] - W.xl[i]);
        }
        if (has_hi(W.xu[i])) {
          sig += W.zu[i] / (W.xu[i] - W.x[i]);
          gb += mu_ / (W.xu[i] - W.x[i]);
        }
        S.H[stage_[a]](a - L.offset[stage_[a]], a - L.offset[stage_[a]]) += sig;
        S.b[a] = -gb;
      }
      W.sigma_s.resize(mi_);
      for (int i = 0; i < mi_; ++i) {
        const int j = W.ineq_rows[i];
        double sig = 0, gs = resto ? 0 : -W.y[j];
        if (has_lo(W.gl[j])) {
          sl[i] = W.s[i] - W.gl[j];
          sig += W.vl[i] / sl[i];
          gs -= mu_ / sl[i];
        }
        if (has_hi(W.gu[j])) {
          su[i] = W.gu[j] - W.s[i];
          sig += W.vu[i] / su[i];
          gs += mu_ / su[i];
        }
        W.sigma_s[i] = sig;
        rs_[i] = gs;
        rd_[i] = W.g[j] - W.s[i];
        const double w = sig * rd_[i] + gs;
        for (int p = row_ptr_[i]; p < row_ptr_[i + 1]; ++p) {
          const int ea = row_idx_[p];
          const int a = W.free_pos[W.jc[ea]];
          const int t = stage_[a];
          S.b[a] -= W.jac[ea] * w;
          for (int q = row_ptr_[i]; q < row_ptr_[i + 1]; ++q) {
            const int eb = row_idx_[q];
            S.H[t](a - L.offset[t], W.free_pos[W.jc[eb]] - L.offset[t]) +=
                sig * W.jac[ea] * W.jac[eb];
          }
        }
      }
      for (int j = 0; j < m_; ++j)
        if (W.eq_pos[j] >= 0) S.e[W.eq_pos[j]] = -(W.g[j] - W.gl[j]);
    };
    assemble(false);
    if (!factor_solve()) {
      res.status = IpmStatus::error;
      break;
    }
    // Back to the flat layout; the eliminated parts of the step.
    auto recover = [&](std::vector<double>& dx, std::vector<double>& ds) {
      dx.assign(n_, 0.0);
      for (int i = 0; i < n_; ++i)
        if (W.free_pos[i] >= 0) dx[i] = W.d[W.free_pos[i]];
      ds.resize(mi_);
      for (int i = 0; i < mi_; ++i) {
        double jd = rd_[i];
        for (int p = row_ptr_[i]; p < row_ptr_[i + 1]; ++p)
          jd += W.jac[row_idx_[p]] * dx[W.jc[row_idx_[p]]];
        ds[i] = jd;
      }
    };
    // Fraction to the boundary: the largest step that leaves a slack approaching its bound at
    // rate `rate` at least (1 - tau) of itself, and no closer to the bound than the resolution
    // of doubles there allows (else the trial point rounds onto the bound and the barrier is
    // infinite: with tau = 1 - mu at mu ~ 1e-14 every such step was cut in half).
    auto to_boundary = [&](double slack, double rate, double bound) {
      const double res = kResolution * std::max(1.0, std::abs(bound));
      const double floor = std::max((1 - tau) * slack, std::min(res, 0.5 * slack));
      return (slack - floor) / rate;
    };
    auto parts = [&](double& amax, double& az) {
      recover(W.dx_flat, W.ds);
      W.dyd.resize(m_);
      // The system's multiplier unknowns are steps (b holds J^T y).
      for (int j = 0; j < m_; ++j)
        if (W.eq_pos[j] >= 0) W.dyd[j] = W.dy[W.eq_pos[j]];
      for (int i = 0; i < mi_; ++i) {
        const int j = W.ineq_rows[i];
        W.dyd[j] = W.sigma_s[i] * W.ds[i] + rs_[i];
      }
      W.dzl.assign(n_, 0.0);
      W.dzu.assign(n_, 0.0);
      amax = 1.0;
      az = 1.0;
      for (int i = 0; i < n_; ++i) {
        if (W.free_pos[i] < 0) continue;
        const double dxi = W.dx_flat[i];
        if (has_lo(W.xl[i])) {
          const double sl_i = W.x[i] - W.xl[i];
          W.dzl[i] = (mu_ - W.zl[i] * sl_i - W.zl[i] * dxi) / sl_i;
          if (dxi < 0) amax = std::min(amax, to_boundary(sl_i, -dxi, W.xl[i]));
          if (W.dzl[i] < 0) az = std::min(az, -tau * W.zl[i] / W.dzl[i]);
        }
        if (has_hi(W.xu[i])) {
          const double su_i = W.xu[i] - W.x[i];
          W.dzu[i] = (mu_ - W.zu[i] * su_i + W.zu[i] * dxi) / su_i;
          if (dxi > 0) amax = std::min(amax, to_boundary(su_i, dxi, W.xu[i]));
          if (W.dzu[i] < 0) az = std::min(az, -tau * W.zu[i] / W.dzu[i]);
        }
      }
      W.dvl.assign(mi_, 0.0);
      W.dvu.assign(mi_, 0.0);
      for (int i = 0; i < mi_; ++i) {
        const int j = W.ineq_rows[i];
        const double dsi = W.ds[i];
        if (has_lo(W.gl[j])) {
          W.dvl[i] = (mu_ - W.vl[i] * sl[i] - W.vl[i] * dsi) / sl[i];
          if (dsi < 0) amax = std::min(amax, to_boundary(sl[i], -dsi, W.gl[j]));
          if (W.dvl[i] < 0) az = std::min(az, -tau * W.vl[i] / W.dvl[i]);
        }
        if (has_hi(W.gu[j])) {
          W.dvu[i] = (mu_ - W.vu[i] * su[i] + W.vu[i] * dsi) / su[i];
          if (dsi > 0) amax = std::min(amax, to_boundary(su[i], dsi, W.gu[j]));
          if (W.dvu[i] < 0) az = std::min(az, -tau * W.vu[i] / W.dvu[i]);
        }
      }
    };
    double amax = 1.0, az = 1.0;
    parts(amax, az);

    // Filter line search (backtracking; second-order corrections on the first trial).
    phi = barrier_phi(f, W.x, W.s);
    double gphi_d = 0;
    for (int i = 0; i < n_; ++i) {
      if (W.free_pos[i] < 0) continue;
      double gb = W.grad[i];
      if (has_lo(W.xl[i])) gb -= mu_ / (W.x[i] - W.xl[i]);
      if (has_hi(W.xu[i])) gb += mu_ / (W.xu[i] - W.x[i]);
      gphi_d += gb * W.dx_flat[i];
    }
    for (int i = 0; i < mi_; ++i) {
      const int j = W.ineq_rows[i];
      double gs = 0;
      if (has_lo(W.gl[j])) gs -= mu_ / sl[i];
      if (has_hi(W.gu[j])) gs += mu_ / su[i];
      gphi_d += gs * W.ds[i];
    }
    double alpha_min = o_.gamma_theta;
    if (gphi_d < 0) {
      alpha_min = std::min(o_.gamma_theta, o_.gamma_phi * theta / -gphi_d);
      if (theta <= theta_min)
        alpha_min = std::min(alpha_min,
                             o_.delta * std::pow(theta, o_.s_theta) / std::pow(-gphi_d, o_.s_phi));
    }
    alpha_min *= o_.gamma_alpha;
    double alpha = amax, f_t = 0, th_t = 0, phi_t = 0;
    bool accepted = false, f_type = false;
    ls_trials = 0;
    soc_used = false;
    std::vector<double>& st = W.st;
    // Comparisons of phi allow for its rounding (Ipopt: 10 eps |phi|).
    const double round = 10 * std::numeric_limits<double>::epsilon() * std::max(1.0, std::abs(phi));
    auto acceptable = [&](double th, double ph, double a, bool* ftype) {
      if (!(th <= theta_max)) return false;
      for (const auto& [fth, fph] : W.filter)
        if (th >= fth && ph >= fph) return false;
      const bool switching =
          gphi_d < 0 && a * std::pow(-gphi_d, o_.s_phi) > o_.delta * std::pow(theta, o_.s_theta);
      if (theta <= theta_min && switching) {
        *ftype = true;
        return ph <= phi + o_.eta_phi * a * gphi_d + round;
      }
      *ftype = false;
      return th <= (1 - o_.gamma_theta) * theta || ph <= phi - o_.gamma_phi * theta + round;
    };
    // A step at the level of rounding in x: taken whole, no line search (Ipopt's tiny step).
    double rel = 0;
    for (int i = 0; i < n_; ++i)
      rel = std::max(rel, std::abs(W.dx_flat[i]) / (1 + std::abs(W.x[i])));
    const bool tiny = rel < kTinyStep && theta <= o_.constraint_tol;
    for (;;) {
      ++ls_trials;
      for (int i = 0; i < n_; ++i) W.xt[i] = W.x[i] + alpha * W.dx_flat[i];
      for (int i = 0; i < mi_; ++i) st[i] = W.s[i] + alpha * W.ds[i];
      const bool ok = eval_at(W.xt, st, &f_t, &th_t, &phi_t);
      if (ok && tiny) {
        accepted = f_type = true;
        break;
      }
      if (ok && acceptable(th_t, phi_t, alpha, &f_type)) {
        accepted = true;
        break;
      }
      if (ls_trials == 1 && o_.max_soc > 0 && ok && th_t >= theta) {
        // Second-order corrections: the constraint part of the right-hand side becomes
        // c_soc = alpha c(x) + c(x_trial), accumulated (Wachter and Biegler 2006, section 2.4).
        keep_.dx = W.dx_flat;
        keep_.ds = W.ds;
        keep_.dy = W.dyd;
        keep_.dzl = W.dzl;
        keep_.dzu = W.dzu;
        keep_.dvl = W.dvl;
        keep_.dvu = W.dvu;
        keep_.b.assign(S.b.data(), S.b.data() + S.b.size());
        keep_.e.assign(S.e.data(), S.e.data() + S.e.size());
        keep_.rd = rd_;
        double a_soc = alpha, th_old = theta;
        for (int p = 0; p < o_.max_soc && !accepted; ++p) {
          for (int j = 0; j < m_; ++j)
            if (W.eq_pos[j] >= 0) S.e[W.eq_pos[j]] = a_soc * S.e[W.eq_pos[j]] - (W.gt[j] - W.gl[j]);
          for (int i = 0; i < mi_; ++i) {
            rd_[i] = a_soc * rd_[i] + (W.gt[W.ineq_rows[i]] - st[i]);
          }
          std::copy(keep_.b.begin(), keep_.b.end(), S.b.data());
          for (int i = 0; i < mi_; ++i) {
            const double w = W.sigma_s[i] * (rd_[i] - keep_.rd[i]);
            for (int q = row_ptr_[i]; q < row_ptr_[i + 1]; ++q)
              S.b[W.free_pos[W.jc[row_idx_[q]]]] -= W.jac[row_idx_[q]] * w;
          }
          // The matrix is unchanged: the last factorisation serves.
          Eigen::Map<Eigen::VectorXd> d(W.d.data(), L.n), dy(W.dy.data(), L.m);
          const bool solved = o_.linear_solver == IpmLinearSolver::dense
                                  ? W.dense.substitute(L, S, d, dy)
                                  : W.riccati.substitute(L, S, d, dy);
          if (!solved) break;
          double am = 1, azs = 1;
          parts(am, azs);
          ++ls_trials;
          for (int i = 0; i < n_; ++i) W.xt[i] = W.x[i] + am * W.dx_flat[i];
          for (int i = 0; i < mi_; ++i) st[i] = W.s[i] + am * W.ds[i];
          double f_s = 0, th_s = 0, phi_s = 0;
          if (!eval_at(W.xt, st, &f_s, &th_s, &phi_s)) break;
          if (acceptable(th_s, phi_s, alpha, &f_type)) {
            accepted = soc_used = true;
            alpha = am;
            az = azs;
            f_t = f_s;
            th_t = th_s;
            phi_t = phi_s;
            break;
          }
          if (th_s > kKappaSoc * th_old) break;
          th_old = th_s;
          a_soc = am;
        }
        if (accepted) break;
        W.dx_flat = keep_.dx;
        W.ds = keep_.ds;
        W.dyd = keep_.dy;
        W.dzl = keep_.dzl;
        W.dzu = keep_.dzu;
        W.dvl = keep_.dvl;
        W.dvu = keep_.dvu;
        std::copy(keep_.b.begin(), keep_.b.end(), S.b.data());
        std::copy(keep_.e.begin(), keep_.e.end(), S.e.data());
        rd_ = keep_.rd;
      }
      alpha *= 0.5;
      if (alpha < alpha_min) break;
    }
    if (!accepted && theta > o_.constraint_tol) {
      // Restoration (a simple one, not Ipopt's): steps that satisfy the linearised rows with the
      // smallest proximal-plus-barrier change, backtracked on theta alone, until the point is
      // acceptable to the filter against where the line search failed.
      const double theta_r = theta, phi_r = phi;
      W.filter.push_back({(1 - o_.gamma_theta) * theta_r, phi_r - o_.gamma_phi * theta_r});
      // The bound multipliers restart on the central path (z = mu / slack): every bound then
      // weighs in the step by how close it is.
      for (int i = 0; i < n_; ++i) {
        if (W.free_pos[i] < 0) continue;
        if (has_lo(W.xl[i])) W.zl[i] = mu_ / (W.x[i] - W.xl[i]);
        if (has_hi(W.xu[i])) W.zu[i] = mu_ / (W.xu[i] - W.x[i]);
      }
      for (int i = 0; i < mi_; ++i) {
        const int j = W.ineq_rows[i];
        if (has_lo(W.gl[j])) W.vl[i] = mu_ / (W.s[i] - W.gl[j]);
        if (has_hi(W.gu[j])) W.vu[i] = mu_ / (W.gu[j] - W.s[i]);
      }
      bool back = false, stuck = false, late = false;
      for (int r = 0; r < kMaxRestorationSteps && iter < o_.max_iterations && !back && !stuck;
           ++r) {
        // Up to kMaxRestorationSteps iterations here: the deadline is checked at each (after the
        // first, so a restoration always moves).
        if (r > 0 && o_.deadline && std::chrono::steady_clock::now() >= *o_.deadline) {
          late = true;
          break;
        }
        assemble(true);
        W.d.resize(L.n);
        W.dy.resize(L.m);
        Eigen::Map<Eigen::VectorXd> d(W.d.data(), L.n), dy(W.dy.data(), L.m);
        const bool solved = o_.linear_solver == IpmLinearSolver::dense
                                ? W.dense.solve(L, S, 0.0, d, dy)
                                : W.riccati.solve(L, S, 0.0, d, dy);
        if (!solved) break;
        double am = 1, azr = 1;
        parts(am, azr);
        double a = am;
        stuck = true;
        while (a > 1e-10) {
          for (int i = 0; i < n_; ++i) W.xt[i] = W.x[i] + a * W.dx_flat[i];
          for (int i = 0; i < mi_; ++i) st[i] = W.s[i] + a * W.ds[i];
          if (eval_at(W.xt, st, &f_t, &th_t, &phi_t) && th_t <= (1 - o_.gamma_theta) * theta) {
            stuck = false;
            break;
          }
          a *= 0.5;
        }
        if (stuck) break;
        W.x.swap(W.xt);
        W.s.swap(st);
        W.g = W.gt;
        f = f_t;
        theta = th_t;
        update_bound_multipliers(azr);
        ++iter;
        IpmIteration it;
        it.objective = f;
        it.inf_pr = theta;
        it.mu = mu_;
        it.alpha_pr = a;
        it.alpha_du = azr;
        it.restoration = true;
        res.trace.push_back(it);
        if (!nlp_.eval_jac_g(n_, W.x.data(), false, m_, nnz_j_, nullptr, nullptr, W.jac.data()))
          break;
        phi_t = barrier_phi(f, W.x, W.s);
        bool in_filter = false;
        for (const auto& [fth, fph] : W.filter)
          if (theta >= fth && phi_t >= fph) in_filter = true;
        back = !in_filter && theta <= 0.9 * theta_r;
      }
      if (back) continue;
      res.status = late                        ? IpmStatus::time_limit
                   : iter >= o_.max_iterations ? IpmStatus::iteration_limit
                                               : IpmStatus::infeasible;
      break;
    }
    if (!accepted) {
      res.status = e0 <= o_.acceptable_tol && compl_min <= o_.complementarity_tol &&
                           inf_pr <= o_.constraint_tol
                       ? IpmStatus::acceptable
                       : IpmStatus::restoration_failed;
      break;
    }
    if (!f_type) W.filter.push_back({(1 - o_.gamma_theta) * theta, phi - o_.gamma_phi * theta});
    alpha_pr = alpha;
    alpha_du = az;
    // Accept.
    W.x.swap(W.xt);
    W.s.swap(st);
    W.g = W.gt;
    f = f_t;
    theta = th_t;
    for (int j = 0; j < m_; ++j) W.y[j] += alpha * W.dyd[j];
    update_bound_multipliers(az);
    ++iter;
  }
  res.iterations = iter;
  res.objective = f;
  res.point.x = W.x;  // copy-assignment: the result's capacity is reused
  res.point.z_l = W.zl;
  res.point.z_u = W.zu;
  res.point.lambda = W.y;
}

IpmWorkspace::IpmWorkspace() = default;
IpmWorkspace::~IpmWorkspace() = default;
IpmWorkspace::IpmWorkspace(IpmWorkspace&&) noexcept = default;
IpmWorkspace& IpmWorkspace::operator=(IpmWorkspace&&) noexcept = default;

void ipm_solve(const OcpProblem& problem, const IpmStart& start, const IpmOptions& options,
               IpmWorkspace& workspace, IpmResult& result) {
  if (workspace.nlp)
    workspace.nlp->reset(problem);
  else
    workspace.nlp = std::make_unique<OcpTnlp>(problem);
  Solver solver(*workspace.nlp, options, workspace);
  solver.run(start, result);
}

IpmResult ipm_solve(const OcpProblem& problem, const IpmStart& start, const IpmOptions& options,
                    IpmWorkspace& workspace) {
  IpmResult result;
  ipm_solve(problem, start, options, workspace, result);
  return result;
}

}  // namespace rapid::solver::detail
