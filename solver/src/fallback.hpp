#pragma once
// Internal: predictions of other agents, the safety check of a single agent's trajectory, and the
// fallback plans (previous plan shifted, braking along the track).
#include <Eigen/Core>
#include <vector>

#include "rapid/solver/agent.hpp"
#include "rapid/solver/planner.hpp"
#include "rapid/solver/track.hpp"

namespace rapid::solver::detail {

// p0 + t * dt * v for t = 0..T.
std::vector<Eigen::Vector2d> constant_velocity(const Eigen::Vector2d& p0, const Eigen::Vector2d& v,
                                               int T, double dt);

// Worst violation [m, m/s, ...: the unit of each bound] of one agent's trajectory against its
// control bounds, speed bounds (relaxed as in the OCP when the snapshot is outside them), the
// track and the given positions of others (d_min), at the steps its controls affect (t >= lag).
// 0 means safe.
double trajectory_violation(const Track& track, const Dynamics& model, const AgentLimits& limits,
                            const Trajectory& traj, double s_hint, double dt,
                            const std::vector<std::vector<Eigen::Vector2d>>& others, double d_min);

// The previous plan's controls shifted one step, a braking control appended, re-simulated from
// the new snapshot x0.
Trajectory shifted_plan(const Track& track, const Dynamics& model, const AgentLimits& limits,
                        const Trajectory& previous, const Eigen::VectorXd& x0, double s_hint,
                        double dt);

// Braking along the track: Dubins decelerates at a_min steering along the centerline; the
// quadrotor stops (hovers).
Trajectory brake_plan(const Track& track, const Dynamics& model, const AgentLimits& limits,
                      const Eigen::VectorXd& x0, double s_hint, int T, double dt);

}  // namespace rapid::solver::detail
