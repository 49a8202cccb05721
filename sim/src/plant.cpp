#include "rapid/sim/plant.hpp"

#include <algorithm>
#include <cmath>

namespace rapid::sim {

namespace {
// Draws from the engine itself (its output is fixed by the standard), not through
// std::normal_distribution (whose algorithm each standard library chooses): a seed gives the same
// mocap everywhere.
double unit_open(std::mt19937& rng) {  // in (0, 1)
  return (static_cast<double>(rng()) + 0.5) * 0x1.0p-32;
}
double gaussian(std::mt19937& rng, double std_dev) {  // Box-Muller, one of the pair
  const double r = std::sqrt(-2.0 * std::log(unit_open(rng)));
  return std_dev * r * std::cos(2.0 * 3.14159265358979323846 * unit_open(rng));
}
}  // namespace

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
    const double a = config_.lag_tau_s > 0 ? 1.0 - std::exp(-dt / config_.lag_tau_s) : 1.0;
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
  for (const auto& [f, d] : *seen) {
    if (auto fz = frozen_.find(f); fz != frozen_.end() && fz->second) continue;
    if (config_.dropout > 0 && unit_open(rng_) < config_.dropout) continue;
    PlantPose p;
    p.frame = f;
    p.stamp = stamp;
    p.x = d.x + gaussian(rng_, config_.noise_std_m);
    p.y = d.y + gaussian(rng_, config_.noise_std_m);
    p.z = d.z + gaussian(rng_, config_.noise_std_m);
    p.yaw = d.yaw;
    out->push_back(p);
  }
}

}  // namespace rapid::sim
