#include "ocp_tnlp.hpp"

#include <IpIpoptCalculatedQuantities.hpp>
#include <IpIpoptData.hpp>
#include <algorithm>
#include <cmath>

namespace rapid::solver::detail {

using Ipopt::Index;
using Ipopt::Number;

namespace {
constexpr double kInf = 1e20;

// Appends a lower-triangle entry.
void push_lower(std::vector<int>& rows, std::vector<int>& cols, int i, int j) {
  rows.push_back(std::max(i, j));
  cols.push_back(std::min(i, j));
}
}  // namespace

double OcpKkt::residual() const {
  return std::max({constraint_violation, dual_infeasibility, complementarity});
}

OcpTnlp::OcpTnlp(const OcpProblem& problem) : problem_(problem) {
  init();
}

void OcpTnlp::reset(const OcpProblem& problem) {
  assign_problem(problem);
  max_slack_ = 0;
  frames_valid_ = false;
  start_has_duals_ = false;
  deadline_.reset();
  finalized_ = deadline_hit_ = false;
  solution_ = OcpSolution{};
  objective_ = 0;
  kkt_ = OcpKkt{};
  solver_return_ = Ipopt::INTERNAL_ERROR;
  iterations_ = 0;
  init();
}

void OcpTnlp::assign_problem(const OcpProblem& p) {
  // Every field of OcpProblem is copied here: a new one must be too.
  static_assert(sizeof(OcpProblem) == 4 * sizeof(double) + 6 * sizeof(std::vector<int>));
  OcpProblem& q = problem_;
  q.T = p.T;
  q.dt = p.dt;
  q.track = p.track;
  q.soft_penalty = p.soft_penalty;
  q.pair_costs = p.pair_costs;  // vectors of plain values: copy-assignment reuses capacity
  q.collisions = p.collisions;
  q.linear_costs = p.linear_costs;
  q.half_planes = p.half_planes;
  // Agents and obstacles own storage (x0, s_hint, p): the ones held go to the spare lists and
  // each new one is copied into a spare one (an agent into one with the same state size, so its
  // x0 keeps its storage; of those, the one with the most room), a fresh one only when none is
  // left.
  for (auto& a : q.agents) spare_agents_.push_back(std::move(a));
  q.agents.clear();
  for (const OcpAgent& a : p.agents) {
    auto best = spare_agents_.end();
    for (auto it = spare_agents_.begin(); it != spare_agents_.end(); ++it)
      if (it->x0.size() == a.x0.size() &&
          (best == spare_agents_.end() || it->s_hint.capacity() > best->s_hint.capacity()))
        best = it;
    if (best == spare_agents_.end()) {
      q.agents.emplace_back();
    } else {
      q.agents.push_back(std::move(*best));
      spare_agents_.erase(best);
    }
    q.agents.back() = a;
  }
  for (auto& o : q.obstacles) spare_obstacles_.push_back(std::move(o));
  q.obstacles.clear();
  for (const OcpObstacle& o : p.obstacles) {
    auto best = std::max_element(
        spare_obstacles_.begin(), spare_obstacles_.end(),
        [](const OcpObstacle& u, const OcpObstacle& v) { return u.p.capacity() < v.p.capacity(); });
    if (best == spare_obstacles_.end()) {
      q.obstacles.emplace_back();
    } else {
      q.obstacles.push_back(std::move(*best));
      spare_obstacles_.erase(best);
    }
    q.obstacles.back() = o;
  }
}

// From the constructor (empty buffers) and reset() (buffers of an earlier problem: cleared, so
// that the state is the constructor's).
void OcpTnlp::init() {
  layout_.clear();
  soft_rows_.clear();
  jac_rows_.clear();
  jac_cols_.clear();
  hess_rows_.clear();
  hess_cols_.clear();
  frames_.clear();
  memos_.clear();
  scratch_.clear();
  const int T = problem_.T;
  int offset = 0, row = 0;
  layout_.resize(problem_.agents.size());
  for (size_t k = 0; k < problem_.agents.size(); ++k) {
    const OcpAgent& a = problem_.agents[k];
    AgentLayout& L = layout_[k];
    L.nx = a.model->nx();
    L.nu = a.model->nu();
    L.stage = L.nx + L.nu;
    L.offset = offset;
    L.lag = a.model->position_lag();
    L.first_track_t = std::clamp(L.lag, 1, T);
    offset += T * L.stage;
    L.dyn_row = row;
    row += T * L.nx;
  }
  for (size_t k = 0; k < problem_.agents.size(); ++k) {
    AgentLayout& L = layout_[k];
    if (problem_.agents[k].track_constraint && L.lag <= T) {
      L.track_row = row;
      row += 2 * (T - L.first_track_t + 1);
    }
  }
  for (size_t k = 0; k < problem_.agents.size(); ++k) {
    if (problem_.agents[k].model->kind() == ModelKind::quadrotor) {
      layout_[k].speed_row = row;
      row += T;
    }
  }
  coll_row_ = row;
  row += static_cast<int>(problem_.collisions.size());
  half_row_ = row;
  row += static_cast<int>(problem_.half_planes.size());
  n_ = offset;
  m_ = row;
  for (size_t k = 0; k < problem_.agents.size(); ++k) {
    const AgentLayout& L = layout_[k];
    if (L.track_row < 0 || !problem_.agents[k].soft_track) continue;
    for (int r = L.track_row; r < L.track_row + 2 * (T - L.first_track_t + 1); ++r)
      soft_rows_.push_back(r);
  }
  for (size_t q = 0; q < problem_.collisions.size(); ++q)
    if (problem_.collisions[q].soft) soft_rows_.push_back(coll_row_ + static_cast<int>(q));
  for (size_t q = 0; q < problem_.half_planes.size(); ++q)
    if (problem_.half_planes[q].soft) soft_rows_.push_back(half_row_ + static_cast<int>(q));
  frames_.resize(problem_.agents.size() * (T + 1));
  memos_.resize(frames_.size());
  int scratch = 0;
  for (const auto& a : problem_.agents) {
    scratch = std::max<int>(scratch, a.model->jacobian_pattern().size());
    scratch = std::max<int>(scratch, a.model->hessian_pattern().size() + a.model->nx());
  }
  scratch_.resize(scratch + 16);
  build_structure();
  start_x_.assign(num_variables(), 0.0);
  start_zl_.assign(num_variables(), 0.0);
  start_zu_.assign(num_variables(), 0.0);
  start_lambda_.assign(m_, 0.0);
  final_x_ = start_x_;
  final_zl_ = start_zl_;
  final_zu_ = start_zu_;
  final_lambda_ = start_lambda_;
}

void OcpTnlp::set_start_flat(const std::vector<double>& x, const std::vector<double>& z_l,
                             const std::vector<double>& z_u, const std::vector<double>& lambda,
                             bool has_duals) {
  start_x_ = x;
  start_zl_ = z_l;
  start_zu_ = z_u;
  start_lambda_ = lambda;
  start_has_duals_ = has_duals;
}

Eigen::Vector2d OcpTnlp::pos(const double* x, int k, int t) const {
  if (t == 0) {
    const auto& x0 = problem_.agents[k].x0;
    return {x0[0], x0[1]};
  }
  const int i = xidx(k, t, 0);
  return {x[i], x[i + 1]};
}

Eigen::Vector2d OcpTnlp::other_pos(const double* x, const Other& o, int t) const {
  return o.obstacle ? problem_.obstacles[o.index].p[t] : pos(x, o.index, t);
}

void OcpTnlp::build_structure() {
  const int T = problem_.T;
  const int K = static_cast<int>(problem_.agents.size());
  // Jacobian, in the order eval_jac_g writes values.
  for (int k = 0; k < K; ++k) {
    const AgentLayout& L = layout_[k];
    const Pattern& jp = problem_.agents[k].model->jacobian_pattern();
    for (int t = 0; t < T; ++t) {
      for (const auto& [r, z] : jp) {
        if (z < L.nx && t == 0) continue;
        jac_rows_.push_back(L.dyn_row + t * L.nx + r);
        jac_cols_.push_back(z < L.nx ? xidx(k, t, z) : uidx(k, t, z - L.nx));
      }
      for (int c = 0; c < L.nx; ++c) {
        jac_rows_.push_back(L.dyn_row + t * L.nx + c);
        jac_cols_.push_back(xidx(k, t + 1, c));
      }
    }
  }
  for (int k = 0; k < K; ++k) {
    const AgentLayout& L = layout_[k];
    if (L.track_row < 0) continue;
    for (int t = L.first_track_t; t <= T; ++t) {
      const int r = L.track_row + 2 * (t - L.first_track_t);
      for (int side = 0; side < 2; ++side) {
        for (int c = 0; c < 2; ++c) {
          jac_rows_.push_back(r + side);
          jac_cols_.push_back(xidx(k, t, c));
        }
      }
    }
  }
  for (int k = 0; k < K; ++k) {
    const AgentLayout& L = layout_[k];
    if (L.speed_row < 0) continue;
    for (int t = 0; t < T; ++t) {
      for (int c = 0; c < 2; ++c) {
        jac_rows_.push_back(L.speed_row + t);
        jac_cols_.push_back(uidx(k, t, c));
      }
    }
  }
  for (size_t q = 0; q < problem_.collisions.size(); ++q) {
    const OcpCollision& cl = problem_.collisions[q];
    for (int c = 0; c < 2; ++c) {
      jac_rows_.push_back(coll_row_ + q);
      jac_cols_.push_back(xidx(cl.a, cl.t, c));
    }
    if (!cl.b.obstacle) {
      for (int c = 0; c < 2; ++c) {
        jac_rows_.push_back(coll_row_ + q);
        jac_cols_.push_back(xidx(cl.b.index, cl.t, c));
      }
    }
  }

  for (size_t q = 0; q < problem_.half_planes.size(); ++q) {
    for (int c = 0; c < 2; ++c) {
      jac_rows_.push_back(half_row_ + q);
      jac_cols_.push_back(xidx(problem_.half_planes[q].a, problem_.half_planes[q].t, c));
    }
  }
  for (size_t k = 0; k < soft_rows_.size(); ++k) {
    jac_rows_.push_back(soft_rows_[k]);
    jac_cols_.push_back(n_ + static_cast<int>(k));
  }

  // Hessian of the Lagrangian (lower triangle; duplicates are summed by Ipopt), in the order
  // eval_h writes values.
  auto& hr = hess_rows_;
  auto& hc = hess_cols_;
  for (int k = 0; k < K; ++k) {  // progress
    const int X = xidx(k, T, 0);
    push_lower(hr, hc, X, X);
    push_lower(hr, hc, X + 1, X);
    push_lower(hr, hc, X + 1, X + 1);
  }
  auto pair_structure = [&](int a, const Other& b, int t) {
    const int A = xidx(a, t, 0);
    push_lower(hr, hc, A, A);
    push_lower(hr, hc, A + 1, A + 1);
    if (!b.obstacle) {
      const int B = xidx(b.index, t, 0);
      push_lower(hr, hc, B, B);
      push_lower(hr, hc, B + 1, B + 1);
      push_lower(hr, hc, A, B);
      push_lower(hr, hc, A + 1, B + 1);
    }
  };
  for (const auto& pc : problem_.pair_costs) pair_structure(pc.a, pc.b, pc.t);
  for (int k = 0; k < K; ++k) {  // dynamics
    const AgentLayout& L = layout_[k];
    const Pattern& hp = problem_.agents[k].model->hessian_pattern();
    for (int t = 0; t < T; ++t) {
      for (const auto& [r, c] : hp) {
        if ((r < L.nx || c < L.nx) && t == 0) continue;
        const int gi = r < L.nx ? xidx(k, t, r) : uidx(k, t, r - L.nx);
        const int gj = c < L.nx ? xidx(k, t, c) : uidx(k, t, c - L.nx);
        push_lower(hr, hc, gi, gj);
      }
    }
  }
  for (int k = 0; k < K; ++k) {  // track
    const AgentLayout& L = layout_[k];
    if (L.track_row < 0) continue;
    for (int t = L.first_track_t; t <= T; ++t) {
      const int X = xidx(k, t, 0);
      push_lower(hr, hc, X, X);
      push_lower(hr, hc, X + 1, X);
      push_lower(hr, hc, X + 1, X + 1);
    }
  }
  for (int k = 0; k < K; ++k) {  // speed
    const AgentLayout& L = layout_[k];
    if (L.speed_row < 0) continue;
    for (int t = 0; t < T; ++t) {
      push_lower(hr, hc, uidx(k, t, 0), uidx(k, t, 0));
      push_lower(hr, hc, uidx(k, t, 1), uidx(k, t, 1));
    }
  }
  for (const auto& cl : problem_.collisions) pair_structure(cl.a, cl.b, cl.t);
}

void OcpTnlp::update_frames(const double* x, bool new_x) {
  if (frames_valid_ && !new_x) return;
  const int T = problem_.T;
  for (size_t k = 0; k < problem_.agents.size(); ++k) {
    const OcpAgent& a = problem_.agents[k];
    for (int t = layout_[k].first_track_t; t <= T; ++t) {
      const Eigen::Vector2d p = pos(x, k, t);
      const size_t i = k * (T + 1) + t;
      frames_[i] = problem_.track->project(p.x(), p.y(), a.s_hint[t], memos_[i]);
    }
  }
  frames_valid_ = true;
}

bool OcpTnlp::get_nlp_info(Index& n, Index& m, Index& nnz_jac_g, Index& nnz_h_lag,
                           IndexStyleEnum& index_style) {
  n = num_variables();
  m = m_;
  nnz_jac_g = static_cast<Index>(jac_rows_.size());
  nnz_h_lag = static_cast<Index>(hess_rows_.size());
  index_style = C_STYLE;
  return true;
}

bool OcpTnlp::get_bounds_info(Index n, Number* x_l, Number* x_u, Index m, Number* g_l,
                              Number* g_u) {
  const int T = problem_.T;
  const double dt = problem_.dt;
  std::fill(x_l, x_l + n, -kInf);
  std::fill(x_u, x_u + n, kInf);
  for (size_t k = 0; k < problem_.agents.size(); ++k) {
    const OcpAgent& a = problem_.agents[k];
    const AgentLimits& lim = a.limits;
    const AgentLayout& L = layout_[k];
    for (int t = 0; t < T; ++t) {
      if (a.model->kind() == ModelKind::dubins) {
        x_l[uidx(k, t, 0)] = lim.a_min;
        x_u[uidx(k, t, 0)] = lim.a_max;
        x_l[uidx(k, t, 1)] = -lim.omega_max;
        x_u[uidx(k, t, 1)] = lim.omega_max;
        // Speed bound on v_{t+1}, relaxed along the fastest admissible change when the snapshot
        // is outside [v_min, v_max] (otherwise the problem would be infeasible from the start).
        const double v0 = a.x0[2];
        const int steps = t + 1;
        x_l[xidx(k, t + 1, 2)] = std::min(lim.v_min, v0 + lim.a_max * dt * steps);
        x_u[xidx(k, t + 1, 2)] = std::max(lim.v_max, v0 + lim.a_min * dt * steps);
      } else {
        x_l[uidx(k, t, 0)] = -lim.v_max;
        x_u[uidx(k, t, 0)] = lim.v_max;
        x_l[uidx(k, t, 1)] = -lim.v_max;
        x_u[uidx(k, t, 1)] = lim.v_max;
        for (int c = 2; c < L.nu; ++c) x_l[uidx(k, t, c)] = x_u[uidx(k, t, c)] = 0.0;
      }
    }
    for (int r = 0; r < T * L.nx; ++r) g_l[L.dyn_row + r] = g_u[L.dyn_row + r] = 0.0;
    if (L.track_row >= 0) {
      for (int t = L.first_track_t; t <= T; ++t) {
        const int r = L.track_row + 2 * (t - L.first_track_t);
        g_l[r] = g_l[r + 1] = lim.radius;
        g_u[r] = g_u[r + 1] = kInf;
      }
    }
    if (L.speed_row >= 0) {
      for (int t = 0; t < T; ++t) {
        g_l[L.speed_row + t] = -kInf;
        g_u[L.speed_row + t] = lim.v_max * lim.v_max;
      }
    }
  }
  for (size_t q = 0; q < problem_.collisions.size(); ++q) {
    const double d = problem_.collisions[q].d_min;
    g_l[coll_row_ + q] = d * d;
    g_u[coll_row_ + q] = kInf;
  }
  for (size_t q = 0; q < problem_.half_planes.size(); ++q) {
    g_l[half_row_ + q] = problem_.half_planes[q].b;
    g_u[half_row_ + q] = kInf;
  }
  for (size_t k = 0; k < soft_rows_.size(); ++k) x_l[n_ + k] = 0.0;
  (void)m;
  return true;
}

void OcpTnlp::set_start(const OcpSolution& start) {
  pack(start, start_x_.data(), start_zl_.data(), start_zu_.data(), start_lambda_.data());
  start_has_duals_ = start.has_duals;
  if (!soft_rows_.empty()) {
    // Each slack starts where its row is satisfied (with a little room), so the start is as
    // feasible in the soft rows as it can be.
    std::vector<double> xl(num_variables()), xu(num_variables()), gl(m_), gu(m_), g(m_);
    get_bounds_info(num_variables(), xl.data(), xu.data(), m_, gl.data(), gu.data());
    for (size_t k = 0; k < soft_rows_.size(); ++k) start_x_[n_ + k] = 0.0;
    eval_g(num_variables(), start_x_.data(), true, m_, g.data());
    for (size_t k = 0; k < soft_rows_.size(); ++k) {
      const int r = soft_rows_[k];
      start_x_[n_ + k] = std::max(0.0, gl[r] - g[r]) + 1e-4;
    }
  }
}

void OcpTnlp::pack(const OcpSolution& s, double* x, double* zl, double* zu, double* lambda) const {
  const int T = problem_.T;
  std::fill(x, x + num_variables(), 0.0);
  std::fill(zl, zl + num_variables(), 0.0);
  std::fill(zu, zu + num_variables(), 0.0);
  std::fill(lambda, lambda + m_, 0.0);
  for (size_t k = 0; k < problem_.agents.size(); ++k) {
    const AgentLayout& L = layout_[k];
    const OcpSolution::AgentPart* part = s.find(problem_.agents[k].id);
    if (part == nullptr) continue;
    for (int t = 0; t < T; ++t) {
      for (int c = 0; c < L.nu; ++c) {
        x[uidx(k, t, c)] = part->u[t][c];
        if (s.has_duals) {
          zl[uidx(k, t, c)] = part->zl_u[t][c];
          zu[uidx(k, t, c)] = part->zu_u[t][c];
        }
      }
      for (int c = 0; c < L.nx; ++c) {
        x[xidx(k, t + 1, c)] = part->x[t + 1][c];
        if (s.has_duals) {
          zl[xidx(k, t + 1, c)] = part->zl_x[t][c];
          zu[xidx(k, t + 1, c)] = part->zu_x[t][c];
          lambda[L.dyn_row + t * L.nx + c] = part->lam_dyn[t][c];
        }
      }
      if (s.has_duals && L.speed_row >= 0) lambda[L.speed_row + t] = part->lam_speed[t];
    }
    if (s.has_duals && L.track_row >= 0) {
      for (int t = L.first_track_t; t <= T; ++t) {
        const int r = L.track_row + 2 * (t - L.first_track_t);
        lambda[r] = part->lam_track[t][0];
        lambda[r + 1] = part->lam_track[t][1];
      }
    }
  }
  if (s.has_duals) {
    for (size_t q = 0; q < problem_.collisions.size(); ++q) {
      const OcpCollision& cl = problem_.collisions[q];
      const int a_id = problem_.agents[cl.a].id;
      const int b_id =
          cl.b.obstacle ? problem_.obstacles[cl.b.index].id : problem_.agents[cl.b.index].id;
      for (const auto& sc : s.collisions) {
        if (sc.t == cl.t && sc.b_obstacle == cl.b.obstacle &&
            ((sc.a_id == a_id && sc.b_id == b_id) ||
             (!cl.b.obstacle && sc.a_id == b_id && sc.b_id == a_id))) {
          lambda[coll_row_ + q] = sc.lambda;
          break;
        }
      }
    }
    for (size_t q = 0; q < problem_.half_planes.size(); ++q) {
      const OcpHalfPlane& h = problem_.half_planes[q];
      const int a_id = problem_.agents[h.a].id;
      for (const auto& sh : s.half_planes) {
        if (sh.t == h.t && sh.a_id == a_id && sh.other_id == h.other_id) {
          lambda[half_row_ + q] = sh.lambda;
          break;
        }
      }
    }
  }
}

OcpSolution OcpTnlp::unpack(const double* x, const double* zl, const double* zu,
                            const double* lambda) const {
  const int T = problem_.T;
  OcpSolution s;
  s.T = T;
  s.has_duals = zl != nullptr && zu != nullptr && lambda != nullptr;
  for (size_t k = 0; k < problem_.agents.size(); ++k) {
    const OcpAgent& a = problem_.agents[k];
    const AgentLayout& L = layout_[k];
    OcpSolution::AgentPart part;
    part.id = a.id;
    part.x.assign(T + 1, Eigen::VectorXd::Zero(L.nx));
    part.u.assign(T, Eigen::VectorXd::Zero(L.nu));
    part.zl_x.assign(T, Eigen::VectorXd::Zero(L.nx));
    part.zu_x.assign(T, Eigen::VectorXd::Zero(L.nx));
    part.zl_u.assign(T, Eigen::VectorXd::Zero(L.nu));
    part.zu_u.assign(T, Eigen::VectorXd::Zero(L.nu));
    part.lam_dyn.assign(T, Eigen::VectorXd::Zero(L.nx));
    part.lam_track.assign(T + 1, Eigen::Vector2d::Zero());
    part.lam_speed.assign(T, 0.0);
    part.x[0] = a.x0;
    for (int t = 0; t < T; ++t) {
      for (int c = 0; c < L.nu; ++c) {
        part.u[t][c] = x[uidx(k, t, c)];
        if (s.has_duals) {
          part.zl_u[t][c] = zl[uidx(k, t, c)];
          part.zu_u[t][c] = zu[uidx(k, t, c)];
        }
      }
      for (int c = 0; c < L.nx; ++c) {
        part.x[t + 1][c] = x[xidx(k, t + 1, c)];
        if (s.has_duals) {
          part.zl_x[t][c] = zl[xidx(k, t + 1, c)];
          part.zu_x[t][c] = zu[xidx(k, t + 1, c)];
          part.lam_dyn[t][c] = lambda[L.dyn_row + t * L.nx + c];
        }
      }
      if (s.has_duals && L.speed_row >= 0) part.lam_speed[t] = lambda[L.speed_row + t];
    }
    if (s.has_duals && L.track_row >= 0) {
      for (int t = L.first_track_t; t <= T; ++t) {
        const int r = L.track_row + 2 * (t - L.first_track_t);
        part.lam_track[t] = {lambda[r], lambda[r + 1]};
      }
    }
    s.agents.push_back(std::move(part));
  }
  for (size_t q = 0; q < problem_.collisions.size(); ++q) {
    const OcpCollision& cl = problem_.collisions[q];
    OcpSolution::CollisionPart cp;
    cp.a_id = problem_.agents[cl.a].id;
    cp.b_obstacle = cl.b.obstacle;
    cp.b_id = cl.b.obstacle ? problem_.obstacles[cl.b.index].id : problem_.agents[cl.b.index].id;
    cp.t = cl.t;
    cp.lambda = s.has_duals ? lambda[coll_row_ + q] : 0.0;
    s.collisions.push_back(cp);
  }
  for (size_t q = 0; q < problem_.half_planes.size(); ++q) {
    const OcpHalfPlane& h = problem_.half_planes[q];
    s.half_planes.push_back(
        {problem_.agents[h.a].id, h.other_id, h.t, s.has_duals ? lambda[half_row_ + q] : 0.0});
  }
  return s;
}

bool OcpTnlp::get_starting_point(Index n, bool init_x, Number* x, bool init_z, Number* z_L,
                                 Number* z_U, Index m, bool init_lambda, Number* lambda) {
  if (init_x) std::copy(start_x_.begin(), start_x_.end(), x);
  if (init_z) {
    std::copy(start_zl_.begin(), start_zl_.end(), z_L);
    std::copy(start_zu_.begin(), start_zu_.end(), z_U);
  }
  if (init_lambda) std::copy(start_lambda_.begin(), start_lambda_.end(), lambda);
  return true;
}

bool OcpTnlp::eval_f(Index n, const Number* x, bool new_x, Number& obj) {
  update_frames(x, new_x);
  const int T = problem_.T;
  double f = 0;
  for (size_t k = 0; k < problem_.agents.size(); ++k)
    f -= problem_.agents[k].progress_weight * frame(k, T).s;
  for (const auto& pc : problem_.pair_costs)
    f += pc.weight * (pos(x, pc.a, pc.t) - other_pos(x, pc.b, pc.t)).squaredNorm();
  for (const auto& lc : problem_.linear_costs) f += lc.c.dot(pos(x, lc.a, lc.t));
  for (size_t k = 0; k < soft_rows_.size(); ++k) f += problem_.soft_penalty * x[n_ + k];
  obj = f;
  return std::isfinite(f);
}

bool OcpTnlp::eval_grad_f(Index n, const Number* x, bool new_x, Number* grad) {
  update_frames(x, new_x);
  const int T = problem_.T;
  std::fill(grad, grad + n, 0.0);
  for (size_t k = 0; k < problem_.agents.size(); ++k) {
    const int X = xidx(k, T, 0);
    const double w = problem_.agents[k].progress_weight;
    grad[X] -= w * frame(k, T).ds_dp[0];
    grad[X + 1] -= w * frame(k, T).ds_dp[1];
  }
  for (const auto& pc : problem_.pair_costs) {
    const Eigen::Vector2d d = pos(x, pc.a, pc.t) - other_pos(x, pc.b, pc.t);
    const int A = xidx(pc.a, pc.t, 0);
    grad[A] += 2 * pc.weight * d[0];
    grad[A + 1] += 2 * pc.weight * d[1];
    if (!pc.b.obstacle) {
      const int B = xidx(pc.b.index, pc.t, 0);
      grad[B] -= 2 * pc.weight * d[0];
      grad[B + 1] -= 2 * pc.weight * d[1];
    }
  }
  for (const auto& lc : problem_.linear_costs) {
    const int A = xidx(lc.a, lc.t, 0);
    grad[A] += lc.c[0];
    grad[A + 1] += lc.c[1];
  }
  for (size_t k = 0; k < soft_rows_.size(); ++k) grad[n_ + k] = problem_.soft_penalty;
  return true;
}

bool OcpTnlp::eval_g(Index n, const Number* x, bool new_x, Index m, Number* g) {
  update_frames(x, new_x);
  const int T = problem_.T;
  const double dt = problem_.dt;
  for (size_t k = 0; k < problem_.agents.size(); ++k) {
    const OcpAgent& a = problem_.agents[k];
    const AgentLayout& L = layout_[k];
    double* fx = scratch_.data();
    for (int t = 0; t < T; ++t) {
      const double* xt = t == 0 ? a.x0.data() : x + xidx(k, t, 0);
      a.model->step(xt, x + uidx(k, t, 0), dt, fx);
      for (int c = 0; c < L.nx; ++c) g[L.dyn_row + t * L.nx + c] = x[xidx(k, t + 1, c)] - fx[c];
    }
    if (L.track_row >= 0) {
      for (int t = L.first_track_t; t <= T; ++t) {
        const TrackFrame& fr = frame(k, t);
        const int r = L.track_row + 2 * (t - L.first_track_t);
        g[r] = fr.w_left - fr.e;
        g[r + 1] = fr.w_right + fr.e;
      }
    }
    if (L.speed_row >= 0) {
      for (int t = 0; t < T; ++t) {
        const double vx = x[uidx(k, t, 0)], vy = x[uidx(k, t, 1)];
        g[L.speed_row + t] = vx * vx + vy * vy;
      }
    }
  }
  for (size_t q = 0; q < problem_.collisions.size(); ++q) {
    const OcpCollision& cl = problem_.collisions[q];
    g[coll_row_ + q] = (pos(x, cl.a, cl.t) - other_pos(x, cl.b, cl.t)).squaredNorm();
  }
  for (size_t q = 0; q < problem_.half_planes.size(); ++q) {
    const OcpHalfPlane& h = problem_.half_planes[q];
    g[half_row_ + q] = h.n.dot(pos(x, h.a, h.t));
  }
  for (size_t k = 0; k < soft_rows_.size(); ++k) g[soft_rows_[k]] += x[n_ + k];
  return true;
}

bool OcpTnlp::eval_jac_g(Index n, const Number* x, bool new_x, Index m, Index nele_jac, Index* iRow,
                         Index* jCol, Number* values) {
  if (values == nullptr) {
    std::copy(jac_rows_.begin(), jac_rows_.end(), iRow);
    std::copy(jac_cols_.begin(), jac_cols_.end(), jCol);
    return true;
  }
  update_frames(x, new_x);
  const int T = problem_.T;
  const double dt = problem_.dt;
  Number* v = values;
  for (size_t k = 0; k < problem_.agents.size(); ++k) {
    const OcpAgent& a = problem_.agents[k];
    const AgentLayout& L = layout_[k];
    const Pattern& jp = a.model->jacobian_pattern();
    double* J = scratch_.data();
    for (int t = 0; t < T; ++t) {
      const double* xt = t == 0 ? a.x0.data() : x + xidx(k, t, 0);
      a.model->jacobian(xt, x + uidx(k, t, 0), dt, J);
      for (size_t e = 0; e < jp.size(); ++e) {
        if (jp[e].second < L.nx && t == 0) continue;
        *v++ = -J[e];
      }
      for (int c = 0; c < L.nx; ++c) *v++ = 1.0;
    }
  }
  for (size_t k = 0; k < problem_.agents.size(); ++k) {
    const AgentLayout& L = layout_[k];
    if (L.track_row < 0) continue;
    for (int t = L.first_track_t; t <= T; ++t) {
      const TrackFrame& fr = frame(k, t);
      const Eigen::Vector2d gl = fr.dwl_ds * fr.ds_dp - fr.de_dp;
      const Eigen::Vector2d gr = fr.dwr_ds * fr.ds_dp + fr.de_dp;
      *v++ = gl[0];
      *v++ = gl[1];
      *v++ = gr[0];
      *v++ = gr[1];
    }
  }
  for (size_t k = 0; k < problem_.agents.size(); ++k) {
    const AgentLayout& L = layout_[k];
    if (L.speed_row < 0) continue;
    for (int t = 0; t < T; ++t) {
      *v++ = 2 * x[uidx(k, t, 0)];
      *v++ = 2 * x[uidx(k, t, 1)];
    }
  }
  for (const auto& cl : problem_.collisions) {
    const Eigen::Vector2d d = pos(x, cl.a, cl.t) - other_pos(x, cl.b, cl.t);
    *v++ = 2 * d[0];
    *v++ = 2 * d[1];
    if (!cl.b.obstacle) {
      *v++ = -2 * d[0];
      *v++ = -2 * d[1];
    }
  }
  for (const auto& h : problem_.half_planes) {
    *v++ = h.n[0];
    *v++ = h.n[1];
  }
  for (size_t k = 0; k < soft_rows_.size(); ++k) *v++ = 1.0;
  return v - values == nele_jac;
}

bool OcpTnlp::eval_h(Index n, const Number* x, bool new_x, Number obj_factor, Index m,
                     const Number* lambda, bool new_lambda, Index nele_hess, Index* iRow,
                     Index* jCol, Number* values) {
  if (values == nullptr) {
    std::copy(hess_rows_.begin(), hess_rows_.end(), iRow);
    std::copy(hess_cols_.begin(), hess_cols_.end(), jCol);
    return true;
  }
  update_frames(x, new_x);
  const int T = problem_.T;
  const double dt = problem_.dt;
  Number* v = values;
  for (size_t k = 0; k < problem_.agents.size(); ++k) {
    const double w = -obj_factor * problem_.agents[k].progress_weight;
    const Eigen::Matrix2d& H = frame(k, T).d2s_dp2;
    *v++ = w * H(0, 0);
    *v++ = w * H(1, 0);
    *v++ = w * H(1, 1);
  }
  auto pair_values = [&](const Other& b, double w2) {
    *v++ = w2;
    *v++ = w2;
    if (!b.obstacle) {
      *v++ = w2;
      *v++ = w2;
      *v++ = -w2;
      *v++ = -w2;
    }
  };
  for (const auto& pc : problem_.pair_costs) pair_values(pc.b, 2 * obj_factor * pc.weight);
  for (size_t k = 0; k < problem_.agents.size(); ++k) {
    const OcpAgent& a = problem_.agents[k];
    const AgentLayout& L = layout_[k];
    const Pattern& hp = a.model->hessian_pattern();
    double* neg = scratch_.data();
    double* H = scratch_.data() + L.nx;
    for (int t = 0; t < T; ++t) {
      for (int c = 0; c < L.nx; ++c) neg[c] = -lambda[L.dyn_row + t * L.nx + c];
      const double* xt = t == 0 ? a.x0.data() : x + xidx(k, t, 0);
      a.model->hessian(xt, x + uidx(k, t, 0), dt, neg, H);
      for (size_t e = 0; e < hp.size(); ++e) {
        if ((hp[e].first < L.nx || hp[e].second < L.nx) && t == 0) continue;
        *v++ = H[e];
      }
    }
  }
  for (size_t k = 0; k < problem_.agents.size(); ++k) {
    const AgentLayout& L = layout_[k];
    if (L.track_row < 0) continue;
    for (int t = L.first_track_t; t <= T; ++t) {
      const TrackFrame& fr = frame(k, t);
      const int r = L.track_row + 2 * (t - L.first_track_t);
      const Eigen::Matrix2d dsds = fr.ds_dp * fr.ds_dp.transpose();
      const Eigen::Matrix2d H =
          lambda[r] * (fr.d2wl_ds2 * dsds + fr.dwl_ds * fr.d2s_dp2 - fr.d2e_dp2) +
          lambda[r + 1] * (fr.d2wr_ds2 * dsds + fr.dwr_ds * fr.d2s_dp2 + fr.d2e_dp2);
      *v++ = H(0, 0);
      *v++ = H(1, 0);
      *v++ = H(1, 1);
    }
  }
  for (size_t k = 0; k < problem_.agents.size(); ++k) {
    const AgentLayout& L = layout_[k];
    if (L.speed_row < 0) continue;
    for (int t = 0; t < T; ++t) {
      *v++ = 2 * lambda[L.speed_row + t];
      *v++ = 2 * lambda[L.speed_row + t];
    }
  }
  for (size_t q = 0; q < problem_.collisions.size(); ++q)
    pair_values(problem_.collisions[q].b, 2 * lambda[coll_row_ + q]);
  return v - values == nele_hess;
}

void OcpTnlp::finalize_solution(Ipopt::SolverReturn status, Index n, const Number* x,
                                const Number* z_L, const Number* z_U, Index m, const Number* g,
                                const Number* lambda, Number obj_value,
                                const Ipopt::IpoptData* ip_data,
                                Ipopt::IpoptCalculatedQuantities* ip_cq) {
  finalized_ = true;
  solver_return_ = status;
  objective_ = obj_value;
  solution_ = unpack(x, z_L, z_U, lambda);
  if (x != nullptr) std::copy(x, x + n, final_x_.begin());
  if (z_L != nullptr) std::copy(z_L, z_L + n, final_zl_.begin());
  if (z_U != nullptr) std::copy(z_U, z_U + n, final_zu_.begin());
  if (lambda != nullptr) std::copy(lambda, lambda + m, final_lambda_.begin());
  max_slack_ = 0;
  for (size_t k = 0; k < soft_rows_.size(); ++k) max_slack_ = std::max(max_slack_, x[n_ + k]);
  if (ip_data != nullptr) iterations_ = ip_data->iter_count();
  if (ip_cq != nullptr) {
    kkt_.constraint_violation = ip_cq->unscaled_curr_nlp_constraint_violation(Ipopt::NORM_MAX);
    kkt_.dual_infeasibility = ip_cq->unscaled_curr_dual_infeasibility(Ipopt::NORM_MAX);
    kkt_.complementarity = ip_cq->unscaled_curr_complementarity(0.0, Ipopt::NORM_MAX);
  }
}

void OcpTnlp::set_result(const std::vector<double>& x, const std::vector<double>& z_l,
                         const std::vector<double>& z_u, const std::vector<double>& lambda,
                         double objective, int iterations, const OcpKkt& kkt, bool deadline_hit) {
  finalize_solution(Ipopt::SUCCESS, num_variables(), x.data(), z_l.data(), z_u.data(), m_, nullptr,
                    lambda.data(), objective, nullptr, nullptr);
  iterations_ = iterations;
  kkt_ = kkt;
  deadline_hit_ = deadline_hit;
}

bool OcpTnlp::intermediate_callback(Ipopt::AlgorithmMode, Index iter, Number, Number, Number,
                                    Number, Number, Number, Number, Number, Index,
                                    const Ipopt::IpoptData*, Ipopt::IpoptCalculatedQuantities*) {
  iterations_ = iter;
  if (deadline_ && std::chrono::steady_clock::now() >= *deadline_) {
    deadline_hit_ = true;
    return false;
  }
  return true;
}

double OcpTnlp::violation(const double* x) {
  const int n = num_variables();
  std::vector<double> xl(n), xu(n), gl(m_), gu(m_), g(m_);
  get_bounds_info(n, xl.data(), xu.data(), m_, gl.data(), gu.data());
  eval_g(n, x, true, m_, g.data());
  double worst = 0;
  for (int i = 0; i < n; ++i) worst = std::max({worst, xl[i] - x[i], x[i] - xu[i]});
  for (int j = 0; j < m_; ++j) worst = std::max({worst, gl[j] - g[j], g[j] - gu[j]});
  return worst;
}

}  // namespace rapid::solver::detail
