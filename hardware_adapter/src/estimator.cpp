#include "rapid/adapter/estimator.hpp"

#include <cmath>

namespace rapid::adapter {

void AgentEstimator::update(const Pose& p) {
  if (!have_) {
    last_ = p;
    have_ = true;
    heading_ = p.yaw;
    return;
  }
  const double dt = p.stamp - last_.stamp;
  if (!(dt > 0)) return;  // duplicate or out of order
  const double rx = (p.x - last_.x) / dt, ry = (p.y - last_.y) / dt;
  const double a = tau_ > 0 ? 1.0 - std::exp(-dt / tau_) : 1.0;
  if (!have_velocity_) {
    vx_ = rx;
    vy_ = ry;
    have_velocity_ = true;
  } else {
    vx_ += a * (rx - vx_);
    vy_ += a * (ry - vy_);
  }
  last_ = p;
  if (from_velocity_) {
    // Below walking pace the direction of a noisy velocity means nothing: keep the last heading.
    if (speed() > 0.2) heading_ = unwrap_near(std::atan2(vy_, vx_), heading_);
  } else {
    heading_ = unwrap_near(p.yaw, heading_);
  }
}

double AgentEstimator::speed() const {
  return std::hypot(vx_, vy_);
}

std::vector<double> AgentEstimator::state(const std::string& model) const {
  if (model == "dubins") return {last_.x, last_.y, speed(), heading_};
  return {last_.x, last_.y, last_.z, last_.roll, last_.pitch, heading_};
}

}  // namespace rapid::adapter
