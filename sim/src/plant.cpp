#include "rapid/sim/plant.hpp"

#include <algorithm>
#include <cmath>

namespace rapid::sim {

void Plant::add_drone(const std::string& frame, double x, double y, double z) {
  PlantDrone d;
  d.frame = frame;
  d.x = d.tx = x;
  d.y = d.ty = y;
  d.z = d.tz = z;
  drones_[frame] = d;
}

PlantDrone* Plant::drone(const std::string& frame) {
  auto it = drones_.find(frame);
  return it == drones_.end() ? nullptr : &it->second;
}

void Plant::emergency() {
  emergency_ = true;
  for (auto& [f, d] : drones_) {
    d.motors = false;
    d.z = d.tz = 0;  // it drops
  }
}

void Plant::set_mocap_frozen(bool frozen, const std::string& frame) {
  if (frame.empty())
    frozen_all_ = frozen;
  else
    frozen_[frame] = frozen;
}

void Plant::advance_to(double now) {
  if (now_ < 0) now_ = now;
  // Integrate in small steps so the lag is the same at any loop rate.
  while (now_ < now - 1e-9) {
    const double dt = std::min(0.005, now - now_);
    const double a = 1.0 - std::exp(-dt / config_.lag_tau_s);
    for (auto& [f, d] : drones_) {
      if (!d.motors) continue;
      d.x += a * (d.tx - d.x);
      d.y += a * (d.ty - d.y);
      d.z += a * (d.tz - d.z);
    }
    now_ += dt;
    if (history_.empty() || now_ - history_.back().t >= 0.01 - 1e-9)
      history_.push_back({now_, drones_});
    while (history_.size() > 2 && history_.front().t < now_ - config_.latency_s - 0.05)
      history_.pop_front();
  }
  // Pairwise distances of flying drones (for the tests' no-collision check).
  for (auto a = drones_.begin(); a != drones_.end(); ++a)
    for (auto b = std::next(a); b != drones_.end(); ++b)
      if (a->second.z > 0.1 && b->second.z > 0.1)
        min_pair_ =
            std::min(min_pair_, std::hypot(a->second.x - b->second.x, a->second.y - b->second.y));
}

void Plant::mocap_poses(double now, std::vector<PlantPose>* out) {
  if (frozen_all_) return;
  if (last_mocap_ >= 0 && now - last_mocap_ < 1.0 / config_.rate_hz - 1e-9) return;
  last_mocap_ = now;
  // The sample `latency` ago (the newest one at or before it).
  const double t_seen = now - config_.latency_s;
  const std::map<std::string, PlantDrone>* seen = &drones_;
  double stamp = now_;
  for (auto it = history_.rbegin(); it != history_.rend(); ++it)
    if (it->t <= t_seen + 1e-9) {
      seen = &it->drones;
      stamp = it->t;
      break;
    }
  std::normal_distribution<double> noise(0.0, config_.noise_std_m);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (const auto& [f, d] : *seen) {
    if (auto fz = frozen_.find(f); fz != frozen_.end() && fz->second) continue;
    if (config_.dropout > 0 && u(rng_) < config_.dropout) continue;
    PlantPose p;
    p.frame = f;
    p.stamp = stamp;
    p.x = d.x + noise(rng_);
    p.y = d.y + noise(rng_);
    p.z = d.z + noise(rng_);
    p.yaw = d.yaw;
    out->push_back(p);
  }
}

}  // namespace rapid::sim
