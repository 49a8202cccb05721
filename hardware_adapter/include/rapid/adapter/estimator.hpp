#pragma once
// Agent states from poses: position, heading from the pose or the velocity, velocity by a
// low-passed finite difference over the mocap time stamps. Everything in the track frame.
#include <optional>
#include <string>
#include <vector>

#include "rapid/adapter/geometry.hpp"
#include "rapid/adapter/mocap.hpp"

namespace rapid::adapter {

class AgentEstimator {
 public:
  AgentEstimator() = default;
  AgentEstimator(bool heading_from_velocity, double velocity_tau_s)
      : from_velocity_(heading_from_velocity), tau_(velocity_tau_s) {}

  // A pose already in the track frame (yaw too). Older or duplicate stamps are ignored.
  void update(const Pose& track_pose);
  bool has_pose() const { return have_; }
  const Pose& pose() const { return last_; }
  double vx() const { return vx_; }
  double vy() const { return vy_; }
  double speed() const;
  double heading() const { return heading_; }  // unwrapped [rad]
  // The daemon's state for the model: quadrotor [px, py, pz, roll, pitch, yaw], dubins [px, py,
  // v, theta].
  std::vector<double> state(const std::string& model) const;

 private:
  bool from_velocity_ = false;
  double tau_ = 0.1;
  bool have_ = false, have_velocity_ = false;
  Pose last_;
  double vx_ = 0, vy_ = 0, heading_ = 0;
};

}  // namespace rapid::adapter
