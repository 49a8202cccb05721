#pragma once
// An agent of a race: its model and its physical limits. Plain values.
#include <string>
#include <vector>

#include "rapid/solver/dynamics.hpp"
#include "rapid/solver/error.hpp"

namespace rapid::solver {

// Positions within this of a limit count as at it [m]: an agent whose |e| is w - radius + 1e-7
// is on the track, two agents d_min + safety_margin - 1e-7 apart are not inside the margin.
// Converged plans touch active rows to within the solvers' tolerances (ipm's tight stop and its
// bounds relaxed by 1e-8 relative), and the plant's integration rounds: plans sat within 1e-9 m
// outside the track limit, were counted off the track and sent the next plan to the soft
// problem. Collisions (d < d_min) are counted without it.
inline constexpr double kPositionTolerance = 1e-6;

struct AgentLimits {
  // Planar speed bound [m/s]. Dubins: a bound on the state v; quadrotor: on sqrt(vx^2 + vy^2).
  // The paper gives the leader 2.4 and the follower 2.5 (simulation), 1.5 / 1.8 (hardware).
  double v_max = 2.5;
  double v_min = 0.0;   // Dubins only: no reversing [m/s]
  double a_min = -4.0;  // Dubins: strongest braking [m/s^2]
  double a_max = 2.0;   // Dubins: strongest acceleration [m/s^2]
  // Dubins yaw rate bound [rad/s]. 3 rad/s turns a car at 2.5 m/s on a 0.83 m radius, well inside
  // the tightest built-in corner (centerline radius >= 1.5 m minus its half-width).
  double omega_max = 3.0;
  double radius = 0.15;  // body radius [m], kept off the track edges
};

struct AgentSpec {
  std::string id;
  ModelKind model = ModelKind::dubins;
  AgentLimits limits;
};

// Defaults by model: Dubins as above; quadrotor v_max 1.8 m/s (the paper's hardware follower),
// radius 0.15 m (a Crazyflie with a downwash margin).
AgentLimits default_limits(ModelKind model);

// Field errors of one agent (field names prefixed with `prefix`, e.g. "agents[1].").
std::vector<Error> validate(const AgentSpec& agent, const std::string& prefix);

// Size of the state vector of a model and a check of a state (finite, right size).
Status validate_state(const Dynamics& model, const double* x, int size, const std::string& field);

}  // namespace rapid::solver
