#include "equilibrium_selection.hpp"

#include <algorithm>
#include <cmath>

namespace rapid::solver::detail {

int choose_candidate(const std::vector<EquilibriumCandidate>& candidates) {
  int best = -1;
  for (int i = 0; i < static_cast<int>(candidates.size()); ++i) {
    if (candidates[i].kept && (best < 0 || candidates[i].ego_cost < candidates[best].ego_cost))
      best = i;
  }
  if (best < 0) return -1;
  const double floor = candidates[best].ego_cost;
  int chosen = -1;
  for (int i = 0; i < static_cast<int>(candidates.size()); ++i) {
    const EquilibriumCandidate& c = candidates[i];
    if (!c.kept || c.ego_cost > floor + kEgoCostTieTolerance) continue;
    if (c.start == EquilibriumStart::warm) return i;
    if (chosen < 0 || c.potential < candidates[chosen].potential) chosen = i;
  }
  return chosen;
}

namespace {

// Places the agent's guess at arc length s and offset e at step t (position, and the Dubins
// heading along the track). The velocity-like states keep the cold guess's.
void place(const Track& track, const OcpAgent& agent, double s, double e,
           OcpSolution::AgentPart& part, int t) {
  const Eigen::Vector2d p = track.position(s) + e * track.normal(s);
  Eigen::VectorXd& x = part.x[t];
  x[0] = p.x();
  x[1] = p.y();
  if (agent.model->kind() == ModelKind::dubins) x[3] = track.heading(s);
}

// The offset of an agent of radius r on the track at s, clamped inside its edges.
double clamp_offset(const Track& track, double s, double e, double r) {
  return std::clamp(e, -(track.width_right(s) - r), track.width_left(s) - r);
}

}  // namespace

OcpSolution cold_start(const OcpProblem& problem) {
  OcpSolution start;
  start.T = problem.T;
  for (const auto& a : problem.agents)
    start.agents.push_back(cold_guess(*problem.track, a, problem.T, problem.dt));
  return start;
}

OcpSolution hold_line_start(const OcpProblem& problem, int ego_k, double gap, double near) {
  OcpSolution start = cold_start(problem);
  const Track& track = *problem.track;
  const int T = problem.T;
  const OcpAgent& ego = problem.agents[ego_k];
  const TrackFrame f0 = track.project(ego.x0[0], ego.x0[1], ego.s_hint[0]);
  // The ego's line: its own offset, or the line of the nearest opponent behind it within reach
  // (it covers that line: the opponent has to go around).
  double e0 = f0.e;
  double nearest = near;
  for (int k = 0; k < static_cast<int>(problem.agents.size()); ++k) {
    if (k == ego_k) continue;
    const OcpAgent& a = problem.agents[k];
    const double d = std::hypot(a.x0[0] - ego.x0[0], a.x0[1] - ego.x0[1]);
    const TrackFrame fk = track.project(a.x0[0], a.x0[1], a.s_hint[0]);
    if (fk.s < f0.s && d <= nearest) {
      nearest = d;
      e0 = fk.e;
    }
  }
  // The ego's progress along its cold guess, re-projected step by step.
  std::vector<double> s_ego(T + 1, f0.s);
  for (int t = 1; t <= T; ++t) {
    const Eigen::VectorXd& x = start.agents[ego_k].x[t];
    s_ego[t] = track.project(x[0], x[1], s_ego[t - 1]).s;
  }
  for (int t = 1; t <= T; ++t)
    place(track, ego, s_ego[t], clamp_offset(track, s_ego[t], e0, ego.limits.radius),
          start.agents[ego_k], t);
  for (int k = 0; k < static_cast<int>(problem.agents.size()); ++k) {
    if (k == ego_k) continue;
    const OcpAgent& a = problem.agents[k];
    if (std::hypot(a.x0[0] - ego.x0[0], a.x0[1] - ego.x0[1]) > near) continue;
    const TrackFrame fk = track.project(a.x0[0], a.x0[1], a.s_hint[0]);
    const bool behind = fk.s < f0.s;
    // Beside: on the opponent's side of the ego, or the other side when there is no room.
    const double side = fk.e >= e0 ? 1.0 : -1.0;
    for (int t = 1; t <= T; ++t) {
      double s = s_ego[t], e = e0;
      if (behind) {
        s -= gap;
      } else {
        e = e0 + side * gap;
        const bool room = side > 0 ? e <= track.width_left(s) - a.limits.radius
                                   : e >= -(track.width_right(s) - a.limits.radius);
        if (!room) e = e0 - side * gap;
      }
      place(track, a, s, clamp_offset(track, s, e, a.limits.radius), start.agents[k], t);
    }
  }
  return start;
}

}  // namespace rapid::solver::detail
