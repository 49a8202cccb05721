#pragma once
// Internal: the description of one optimal control problem over a set of planned agents, the
// common ground of RAPID's joint OCP (every agent planned, pairwise attraction and collision
// constraints), reactive MPC (one agent, the others as predicted obstacles), the equilibrium
// certificate's best responses (one agent, the others fixed at the joint plan, its own J^i) and
// SE-IBR's best responses.
//
// Decision vector (multiple shooting). Planned agents k = 0..K-1 are laid out one after the
// other; agent k's block, stage by stage for t = 0..T-1, is
//     [ u^k_t (nu_k entries), x^k_{t+1} (nx_k entries) ]
// so x^k_t (t >= 1), component c, sits at offset_k + (t - 1) * (nu_k + nx_k) + nu_k + c and
// u^k_t at offset_k + t * (nu_k + nx_k). x^k_0 is the snapshot's state: a constant, not a variable.
//
// Constraint rows, in this order:
//   dynamics   x^k_{t+1} - f(x^k_t, u^k_t) = 0             k, t = 0..T-1, nx_k rows each
//   track      w_left(s(p)) - e(p) >= r_k,  w_right(s(p)) + e(p) >= r_k    k, t = lag_k..T
//   speed      vx^2 + vy^2 <= v_max^2 (quadrotor only)      k, t = 0..T-1
//   collisions |p_a,t - p_b,t|^2 >= d_min^2                 as listed (b an agent or an obstacle)
//   half-planes n^T p_a,t >= b                               as listed (linearised collisions)
// Objective: sum_k -w_k s(p^k_T) + sum pair_costs weight * |p_a,t - p_b,t|^2
//            + sum linear_costs c^T p_a,t + soft_penalty * sum of slacks.
// Soft rows (soft track margins, soft collisions) each own one slack variable sigma >= 0, placed
// after all agents' blocks, added to the row: g(x) + sigma >= lower bound.
#include <Eigen/Core>
#include <vector>

#include "rapid/solver/agent.hpp"
#include "rapid/solver/dynamics.hpp"
#include "rapid/solver/track.hpp"

namespace rapid::solver::detail {

struct OcpAgent {
  int id = 0;  // race index (warm-start keys, results)
  const Dynamics* model = nullptr;
  AgentLimits limits;
  Eigen::VectorXd x0;
  double progress_weight = 1.0;  // objective term -w * s(p_T)
  std::vector<double> s_hint;    // t = 0..T: unwrapped hint for the track projection
  bool track_constraint = true;
  // Soft track margins: each row gets a slack sigma >= 0 (margin + sigma >= radius) priced at
  // OcpProblem::soft_penalty per metre, so an agent already at or beyond an edge gets the plan
  // that violates least instead of an infeasible problem.
  bool soft_track = false;
};

// Positions of something not planned in this problem, t = 0..T.
struct OcpObstacle {
  int id = 0;
  std::vector<Eigen::Vector2d> p;
};

// The other end of a pairwise term: a planned agent or an obstacle (index into the lists).
struct Other {
  bool obstacle = false;
  int index = 0;
};

struct OcpPairCost {
  int a = 0;  // planned agent
  Other b;
  int t = 0;
  double weight = 0;  // weight * |p_a,t - p_b,t|^2
};

struct OcpCollision {
  int a = 0;
  Other b;
  int t = 0;
  double d_min = 0;
  bool soft = false;  // |p_a - p_b|^2 + sigma >= d_min^2, sigma >= 0 priced at soft_penalty
};

// Linearised collision avoidance (SE-IBR): n^T p_a,t >= b, with n the unit vector from the other
// agent's position to a's previous one, so the row is d_min measured along n.
struct OcpHalfPlane {
  int a = 0;
  int t = 0;
  int other_id = 0;  // race index of the agent it keeps a away from (warm-start key)
  Eigen::Vector2d n = Eigen::Vector2d::UnitX();
  double b = 0;
  bool soft = false;
};

struct OcpLinearCost {
  int a = 0;
  int t = 0;
  Eigen::Vector2d c = Eigen::Vector2d::Zero();  // c^T p_a,t
};

struct OcpProblem {
  int T = 5;
  double dt = 0.1;
  const Track* track = nullptr;
  std::vector<OcpAgent> agents;
  std::vector<OcpObstacle> obstacles;
  std::vector<OcpPairCost> pair_costs;
  std::vector<OcpCollision> collisions;
  std::vector<OcpLinearCost> linear_costs;
  std::vector<OcpHalfPlane> half_planes;
  // Price of a soft row's slack in the objective (progress metres per unit of the row: m for
  // track margins, m^2 for collisions). Far above any multiplier of these rows in practice, so
  // the slacks are zero whenever the hard problem is feasible (an exact penalty).
  double soft_penalty = 100.0;
};

// A primal-dual point of a problem, keyed by race indices so that it can be shifted onto the next
// step's problem even when the set of agents or collision pairs changed.
struct OcpSolution {
  int T = 0;
  struct AgentPart {
    int id = -1;
    std::vector<Eigen::VectorXd> x;           // t = 0..T
    std::vector<Eigen::VectorXd> u;           // t = 0..T-1
    std::vector<Eigen::VectorXd> zl_x, zu_x;  // bound multipliers of x_t, t = 1..T (index t-1)
    std::vector<Eigen::VectorXd> zl_u, zu_u;  // of u_t
    std::vector<Eigen::VectorXd> lam_dyn;     // t = 0..T-1, nx rows
    std::vector<Eigen::Vector2d> lam_track;   // t = 0..T (rows before lag unused)
    std::vector<double> lam_speed;            // t = 0..T-1
  };
  std::vector<AgentPart> agents;
  struct CollisionPart {
    int a_id = 0, b_id = 0;
    bool b_obstacle = false;
    int t = 0;
    double lambda = 0;
  };
  std::vector<CollisionPart> collisions;
  struct HalfPlanePart {
    int a_id = 0, other_id = 0, t = 0;
    double lambda = 0;  // Ipopt's multiplier (<= 0 when active: the row is a lower bound)
  };
  std::vector<HalfPlanePart> half_planes;
  bool has_duals = false;

  const AgentPart* find(int id) const {
    for (const auto& a : agents)
      if (a.id == id) return &a;
    return nullptr;
  }
};

// Rolls agent dynamics forward.
std::vector<Eigen::VectorXd> rollout(const Dynamics& model, const Eigen::VectorXd& x0,
                                     const std::vector<Eigen::VectorXd>& controls, double dt);

// A control that follows the track towards `v_target` (Dubins: accelerate/brake and steer onto
// the centerline heading; quadrotor: velocity along the track, pulled back toward the centre),
// within the agent's bounds. Used for cold starts and for the braking fallback (v_target = 0).
Eigen::VectorXd track_following_control(const Track& track, const Dynamics& model,
                                        const AgentLimits& limits, const Eigen::VectorXd& x,
                                        double s_hint, double v_target, double dt);

// The cold-start guess: T track-following controls towards v_max, rolled out.
OcpSolution::AgentPart cold_guess(const Track& track, const OcpAgent& agent, int T, double dt);

// How far from the previous plan's x[1] (where it put the agent now) a snapshot's position may
// be for the shifted plan to be its warm start [m]. Closed loop, the two differ by the model
// mismatch (centimetres at dt 0.1 s); 1 m is no prediction error, it is a reset or a gap.
constexpr double kWarmStartJumpM = 1.0;

// Shifts a previous solution one step onto the next problem's agents (new x0s): every stage moves
// one step earlier, the last control is repeated, multipliers move with their rows.
OcpSolution shift_solution(const OcpSolution& previous, const OcpProblem& next);

}  // namespace rapid::solver::detail
