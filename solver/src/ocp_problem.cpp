#include "ocp_problem.hpp"

#include <algorithm>
#include <cmath>

namespace rapid::solver::detail {

std::vector<Eigen::VectorXd> rollout(const Dynamics& model, const Eigen::VectorXd& x0,
                                     const std::vector<Eigen::VectorXd>& controls, double dt) {
  std::vector<Eigen::VectorXd> xs{x0};
  xs.reserve(controls.size() + 1);
  for (const auto& u : controls) {
    Eigen::VectorXd next(model.nx());
    model.step(xs.back().data(), u.data(), dt, next.data());
    xs.push_back(std::move(next));
  }
  return xs;
}

namespace {
double wrap_pi(double a) {
  return std::remainder(a, 2 * M_PI);
}
}  // namespace

Eigen::VectorXd track_following_control(const Track& track, const Dynamics& model,
                                        const AgentLimits& limits, const Eigen::VectorXd& x,
                                        double s_hint, double v_target, double dt) {
  const TrackFrame fr = track.project(x[0], x[1], s_hint);
  Eigen::VectorXd u = Eigen::VectorXd::Zero(model.nu());
  const Eigen::Vector2d p(x[0], x[1]);
  if (model.kind() == ModelKind::dubins) {
    const double v = x[2];
    // Pure pursuit of the centerline point one lookahead ahead: curvature 2 sin(err) / L.
    const double lookahead = std::max(1.0, 0.8 * std::max(v, v_target));
    const Eigen::Vector2d target = track.position(fr.s + lookahead);
    const double err = wrap_pi(std::atan2(target.y() - p.y(), target.x() - p.x()) - x[3]);
    const double omega = std::max(v, 0.3) * 2.0 * std::sin(err) / lookahead;
    u[0] = std::clamp((v_target - v) / dt, limits.a_min, limits.a_max);
    u[1] = std::clamp(omega, -limits.omega_max, limits.omega_max);
  } else {
    const double speed = std::clamp(v_target, 0.0, limits.v_max);
    if (speed > 0) {
      const double lookahead = std::max(0.5, 0.5 * speed);
      const Eigen::Vector2d d = track.position(fr.s + lookahead) - p;
      const Eigen::Vector2d dir =
          d.norm() > 1e-9 ? Eigen::Vector2d(d.normalized()) : track.tangent(fr.s);
      u[0] = speed * dir.x();
      u[1] = speed * dir.y();
    }
  }
  return u;
}

OcpSolution::AgentPart cold_guess(const Track& track, const OcpAgent& agent, int T, double dt) {
  OcpSolution::AgentPart part;
  part.id = agent.id;
  const Dynamics& model = *agent.model;
  part.x.push_back(agent.x0);
  double s = agent.s_hint.empty() ? track.project(agent.x0[0], agent.x0[1], 0).s : agent.s_hint[0];
  for (int t = 0; t < T; ++t) {
    const Eigen::VectorXd& x = part.x.back();
    s = track.project(x[0], x[1], s).s;
    Eigen::VectorXd u =
        track_following_control(track, model, agent.limits, x, s, agent.limits.v_max, dt);
    Eigen::VectorXd next(model.nx());
    model.step(x.data(), u.data(), dt, next.data());
    part.u.push_back(std::move(u));
    part.x.push_back(std::move(next));
  }
  part.zl_x.assign(T, Eigen::VectorXd::Zero(model.nx()));
  part.zu_x = part.zl_x;
  part.zl_u.assign(T, Eigen::VectorXd::Zero(model.nu()));
  part.zu_u = part.zl_u;
  part.lam_dyn.assign(T, Eigen::VectorXd::Zero(model.nx()));
  part.lam_track.assign(T + 1, Eigen::Vector2d::Zero());
  part.lam_speed.assign(T, 0.0);
  return part;
}

namespace {
// Multipliers keyed by step move one step earlier; the last step's stay as they were.
template <typename Part>
void shift_keyed(const std::vector<Part>& previous, int T, std::vector<Part>& out) {
  for (const Part& part : previous) {
    if (part.t >= 2) {
      Part moved = part;
      moved.t = part.t - 1;
      out.push_back(moved);
    }
    if (part.t == T) out.push_back(part);
  }
}
}  // namespace

OcpSolution shift_solution(const OcpSolution& previous, const OcpProblem& next) {
  const int T = next.T;
  OcpSolution out;
  out.T = T;
  out.has_duals = previous.has_duals && previous.T == T;
  for (const auto& agent : next.agents) {
    const OcpSolution::AgentPart* prev = previous.T == T ? previous.find(agent.id) : nullptr;
    // The previous plan put the agent at x[1] now: a snapshot far from it (a reset, a client
    // that skipped steps) gets a cold guess: shifted, that plan was declared infeasible by ipm
    // where a cold start solves (tests/unit/test_planner.cpp, "a snapshot far ...").
    const bool jumped = prev != nullptr && prev->x.size() > 1 &&
                        prev->x[1].size() == agent.x0.size() &&
                        (agent.x0.head<2>() - prev->x[1].head<2>()).norm() > kWarmStartJumpM;
    if (prev == nullptr || jumped || prev->x.empty() || prev->x[0].size() != agent.x0.size()) {
      out.agents.push_back(cold_guess(*next.track, agent, T, next.dt));
      continue;
    }
    const Dynamics& model = *agent.model;
    OcpSolution::AgentPart p = *prev;
    auto at = [](int t, int last) { return std::min(t, last); };
    for (int t = 0; t < T; ++t) {
      p.u[t] = prev->u[at(t + 1, T - 1)];
      p.zl_u[t] = prev->zl_u[at(t + 1, T - 1)];
      p.zu_u[t] = prev->zu_u[at(t + 1, T - 1)];
      p.lam_dyn[t] = prev->lam_dyn[at(t + 1, T - 1)];
      p.lam_speed[t] = prev->lam_speed[at(t + 1, T - 1)];
      p.zl_x[t] = prev->zl_x[at(t + 1, T - 1)];
      p.zu_x[t] = prev->zu_x[at(t + 1, T - 1)];
    }
    for (int t = 0; t <= T; ++t) p.lam_track[t] = prev->lam_track[at(t + 1, T)];
    p.x[0] = agent.x0;
    for (int t = 1; t < T; ++t) p.x[t] = prev->x[t + 1];
    Eigen::VectorXd last(model.nx());
    model.step(prev->x[T].data(), prev->u[T - 1].data(), next.dt, last.data());
    p.x[T] = last;
    // Headings are unwrapped: move the guess by whole turns to sit next to the snapshot's heading.
    const int ih = model.kind() == ModelKind::dubins ? 3 : 5;
    const double turns = std::round((agent.x0[ih] - p.x[1][ih]) / (2 * M_PI));
    if (turns != 0) {
      for (int t = 1; t <= T; ++t) p.x[t][ih] += turns * 2 * M_PI;
    }
    out.agents.push_back(std::move(p));
  }
  if (out.has_duals) {
    shift_keyed(previous.collisions, T, out.collisions);
    shift_keyed(previous.half_planes, T, out.half_planes);
  }
  return out;
}

}  // namespace rapid::solver::detail
