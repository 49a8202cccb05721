#include "fallback.hpp"

#include <algorithm>
#include <cmath>

#include "ocp_problem.hpp"

namespace rapid::solver::detail {

std::vector<Eigen::Vector2d> constant_velocity(const Eigen::Vector2d& p0, const Eigen::Vector2d& v,
                                               int T, double dt) {
  std::vector<Eigen::Vector2d> out;
  out.reserve(T + 1);
  for (int t = 0; t <= T; ++t) out.push_back(p0 + v * (t * dt));
  return out;
}

double trajectory_violation(const Track& track, const Dynamics& model, const AgentLimits& lim,
                            const Trajectory& traj, double s_hint, double dt,
                            const std::vector<std::vector<Eigen::Vector2d>>& others, double d_min) {
  const int T = static_cast<int>(traj.controls.size());
  double worst = 0;
  const Eigen::VectorXd& x0 = traj.states[0];
  for (int t = 0; t < T; ++t) {
    const Eigen::VectorXd& u = traj.controls[t];
    if (model.kind() == ModelKind::dubins) {
      worst = std::max({worst, lim.a_min - u[0], u[0] - lim.a_max, std::abs(u[1]) - lim.omega_max});
      const double v = traj.states[t + 1][2];
      const double hi = std::max(lim.v_max, x0[2] + lim.a_min * dt * (t + 1));
      const double lo = std::min(lim.v_min, x0[2] + lim.a_max * dt * (t + 1));
      worst = std::max({worst, v - hi, lo - v});
    } else {
      worst = std::max(worst, std::hypot(u[0], u[1]) - lim.v_max);
      for (int c = 2; c < u.size(); ++c) worst = std::max(worst, std::abs(u[c]));
    }
  }
  double s = s_hint;
  for (int t = 1; t <= T; ++t) {
    const Eigen::VectorXd& x = traj.states[t];
    const TrackFrame fr = track.project(x[0], x[1], s);
    s = fr.s;
    if (t < model.position_lag()) continue;
    worst = std::max({worst, lim.radius - (fr.w_left - fr.e), lim.radius - (fr.w_right + fr.e)});
    for (const auto& o : others) {
      if (t < static_cast<int>(o.size())) {
        worst = std::max(worst, d_min - (Eigen::Vector2d(x[0], x[1]) - o[t]).norm());
      }
    }
  }
  return worst;
}

Trajectory shifted_plan(const Track& track, const Dynamics& model, const AgentLimits& limits,
                        const Trajectory& previous, const Eigen::VectorXd& x0, double s_hint,
                        double dt) {
  Trajectory out;
  const int T = static_cast<int>(previous.controls.size());
  for (int t = 1; t < T; ++t) out.controls.push_back(previous.controls[t]);
  out.states = rollout(model, x0, out.controls, dt);
  const Eigen::VectorXd& last = out.states.back();
  const double s = track.project(last[0], last[1], s_hint).s;
  out.controls.push_back(track_following_control(track, model, limits, last, s, 0.0, dt));
  out.states = rollout(model, x0, out.controls, dt);
  return out;
}

Trajectory brake_plan(const Track& track, const Dynamics& model, const AgentLimits& limits,
                      const Eigen::VectorXd& x0, double s_hint, int T, double dt) {
  Trajectory out;
  out.states.push_back(x0);
  double s = s_hint;
  for (int t = 0; t < T; ++t) {
    const Eigen::VectorXd& x = out.states.back();
    s = track.project(x[0], x[1], s).s;
    Eigen::VectorXd u = track_following_control(track, model, limits, x, s, 0.0, dt);
    if (model.kind() == ModelKind::dubins) u[0] = limits.a_min;
    // Never brake below v_min (Dubins cars do not reverse).
    if (model.kind() == ModelKind::dubins && x[2] + u[0] * dt < limits.v_min)
      u[0] = std::min(0.0, (limits.v_min - x[2]) / dt);
    Eigen::VectorXd next(model.nx());
    model.step(x.data(), u.data(), dt, next.data());
    out.controls.push_back(std::move(u));
    out.states.push_back(std::move(next));
  }
  return out;
}

}  // namespace rapid::solver::detail
