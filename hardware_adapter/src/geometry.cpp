#include "rapid/adapter/geometry.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace rapid::adapter {

Transform2D::Transform2D(const FrameConfig& f)
    : theta_(f.theta), tx_(f.tx), ty_(f.ty), c_(std::cos(f.theta)), s_(std::sin(f.theta)) {}

Vec3 Transform2D::to_track(const Vec3& m) const {
  return {c_ * m.x - s_ * m.y + tx_, s_ * m.x + c_ * m.y + ty_, m.z};
}

Vec3 Transform2D::to_mocap(const Vec3& t) const {
  const double dx = t.x - tx_, dy = t.y - ty_;
  return {c_ * dx + s_ * dy, -s_ * dx + c_ * dy, t.z};
}

Geofence::Geofence(std::vector<std::array<double, 2>> centerline, std::vector<double> w_left,
                   std::vector<double> w_right, double margin, double z_min, double z_max)
    : center_(std::move(centerline)),
      w_left_(std::move(w_left)),
      w_right_(std::move(w_right)),
      margin_(margin),
      z_min_(z_min),
      z_max_(z_max) {}

std::size_t Geofence::nearest(double x, double y, double* lateral) const {
  std::size_t best = 0;
  double best_d2 = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < center_.size(); ++i) {
    const double dx = x - center_[i][0], dy = y - center_[i][1];
    const double d2 = dx * dx + dy * dy;
    if (d2 < best_d2) {
      best_d2 = d2;
      best = i;
    }
  }
  // Left normal of the local tangent (a neighbour sample; the samples are ~0.1 m apart).
  const std::size_t a = best > 0 ? best - 1 : best;
  const std::size_t b = best + 1 < center_.size() ? best + 1 : best;
  double tx = center_[b][0] - center_[a][0], ty = center_[b][1] - center_[a][1];
  const double n = std::hypot(tx, ty);
  if (n > 0) {
    tx /= n;
    ty /= n;
  }
  const double dx = x - center_[best][0], dy = y - center_[best][1];
  *lateral = -ty * dx + tx * dy;
  return best;
}

bool Geofence::contains(const Vec3& p) const {
  bool clamped = false;
  clamp(p, &clamped);
  return !clamped;
}

Vec3 Geofence::clamp(const Vec3& p, bool* clamped) const {
  *clamped = false;
  Vec3 out = p;
  if (p.z < z_min_ || p.z > z_max_ || !std::isfinite(p.z)) {
    out.z = std::clamp(std::isfinite(p.z) ? p.z : z_min_, z_min_, z_max_);
    *clamped = true;
  }
  if (center_.empty()) return out;
  if (!std::isfinite(p.x) || !std::isfinite(p.y)) {
    out.x = center_.front()[0];
    out.y = center_.front()[1];
    *clamped = true;
    return out;
  }
  double lateral = 0;
  const std::size_t i = nearest(p.x, p.y, &lateral);
  const double left = w_left_[i] + margin_, right = w_right_[i] + margin_;
  const double dx = p.x - center_[i][0], dy = p.y - center_[i][1];
  const double dist = std::hypot(dx, dy);
  // Beyond the end samples of an open track the nearest point is the end sample itself.
  const double limit = lateral >= 0 ? left : right;
  if (dist > limit && dist > 0) {
    out.x = center_[i][0] + dx / dist * limit;
    out.y = center_[i][1] + dy / dist * limit;
    *clamped = true;
  }
  return out;
}

Vec3 limit_step(const Vec3& from, const Vec3& to, double max_step, bool* limited) {
  const double dx = to.x - from.x, dy = to.y - from.y;
  const double d = std::hypot(dx, dy);
  *limited = d > max_step;
  if (!*limited) return to;
  return {from.x + dx / d * max_step, from.y + dy / d * max_step, to.z};
}

double unwrap_near(double angle, double reference) {
  constexpr double two_pi = 6.283185307179586;
  return angle + two_pi * std::round((reference - angle) / two_pi);
}

}  // namespace rapid::adapter
