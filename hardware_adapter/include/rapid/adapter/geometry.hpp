#pragma once
// Frames and the geofence. The track frame is the daemon's (the race's coordinates); the mocap
// frame is the motion-capture world. Waypoints go out in the mocap frame.
#include <array>
#include <vector>

#include "rapid/adapter/config.hpp"

namespace rapid::adapter {

struct Vec3 {
  double x = 0, y = 0, z = 0;
};

class Transform2D {
 public:
  Transform2D() = default;
  explicit Transform2D(const FrameConfig& f);
  Vec3 to_track(const Vec3& mocap) const;
  Vec3 to_mocap(const Vec3& track) const;
  double yaw_to_track(double yaw_mocap) const { return yaw_mocap + theta_; }
  double yaw_to_mocap(double yaw_track) const { return yaw_track - theta_; }

 private:
  double theta_ = 0, tx_ = 0, ty_ = 0, c_ = 1, s_ = 0;
};

// The track corridor (centerline samples with their widths, track frame) plus a margin, and an
// altitude band. Clamping pulls a point back onto the corridor's edge at its nearest sample.
class Geofence {
 public:
  Geofence() = default;
  Geofence(std::vector<std::array<double, 2>> centerline, std::vector<double> w_left,
           std::vector<double> w_right, double margin, double z_min, double z_max);
  bool empty() const { return center_.empty(); }
  bool contains(const Vec3& track) const;
  // The point itself when inside, else the nearest admissible one; *clamped says which.
  Vec3 clamp(const Vec3& track, bool* clamped) const;

 private:
  // Nearest sample and the signed lateral offset (left positive) of p there.
  std::size_t nearest(double x, double y, double* lateral) const;
  std::vector<std::array<double, 2>> center_;
  std::vector<double> w_left_, w_right_;
  double margin_ = 0, z_min_ = 0, z_max_ = 0;
};

// Moves `to` toward `from` so that the planar step is at most max_step; *limited says if it did.
Vec3 limit_step(const Vec3& from, const Vec3& to, double max_step, bool* limited);

// angle + 2 pi k closest to `reference` (the daemon's angles are unwrapped).
double unwrap_near(double angle, double reference);

}  // namespace rapid::adapter
