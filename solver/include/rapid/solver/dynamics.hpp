#pragma once
// Discrete-time agent models x_{t+1} = f(x_t, u_t) with exact first and second derivatives.
//
// Dubins car (the paper's simulation model), state [px, py, v, theta], control [a, omega]:
//   px' = px + v cos(theta) dt,  py' = py + v sin(theta) dt,  v' = v + a dt,  theta' = theta +
//   omega dt
// Quadrotor single integrator (the paper's hardware model), state [px, py, pz, roll, pitch, yaw],
// control the six rates [vx, vy, vz, p, q, r]:  x' = x + u dt.  Racing is planar: vz and the
// angular rates are bounded to zero (altitude and attitude held) and the planar speed
// sqrt(vx^2 + vy^2) <= v_max is a constraint of the OCP.
//
// Units: metres, seconds, radians. Angles are unwrapped (theta is never reduced modulo 2 pi).
// Models are immutable and shareable between threads.
#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace rapid::solver {

enum class ModelKind { dubins, quadrotor };
const char* to_string(ModelKind kind);
bool parse_model_kind(const std::string& text, ModelKind* out);

// Sparsity as (row, col) pairs; Hessians list the lower triangle only (row >= col).
using Pattern = std::vector<std::pair<int, int>>;

class Dynamics {
 public:
  virtual ~Dynamics() = default;
  virtual ModelKind kind() const = 0;
  virtual int nx() const = 0;
  virtual int nu() const = 0;
  // Index of px and py in the state (distances, collisions and the track use them).
  int ipx() const { return 0; }
  int ipy() const { return 1; }
  // The first step t whose position depends on u_0 (Dubins: 2, quadrotor: 1). Constraints on the
  // position at an earlier step depend on x_0 only and are never handed to the solver.
  virtual int position_lag() const = 0;
  // Planar speed of a state, when the state carries it (Dubins: v); -1 if it does not.
  virtual double state_speed(const double* x) const = 0;

  // xn = f(x, u)
  virtual void step(const double* x, const double* u, double dt, double* xn) const = 0;
  // Jacobian of f with respect to z = [x; u]: values at jacobian_pattern() entries, in order.
  virtual const Pattern& jacobian_pattern() const = 0;
  virtual void jacobian(const double* x, const double* u, double dt, double* values) const = 0;
  // Hessian of sum_k lambda_k f_k(z) with respect to z = [x; u], lower triangle, values at
  // hessian_pattern() entries, in order (added to nothing: written).
  virtual const Pattern& hessian_pattern() const = 0;
  virtual void hessian(const double* x, const double* u, double dt, const double* lambda,
                       double* values) const = 0;
};

std::shared_ptr<const Dynamics> make_dynamics(ModelKind kind);

}  // namespace rapid::solver
