#include "rapid/adapter/sim.hpp"

#include <cmath>

namespace rapid::adapter {

void SimWorld::add_drone(const std::string& frame, double x, double y, double z) {
  SimDrone d;
  d.frame = frame;
  d.x = d.tx = x;
  d.y = d.ty = y;
  d.z = d.tz = z;
  drones_[frame] = d;
}

SimDrone* SimWorld::drone(const std::string& frame) {
  auto it = drones_.find(frame);
  return it == drones_.end() ? nullptr : &it->second;
}

void SimWorld::emergency() {
  emergency_ = true;
  for (auto& [f, d] : drones_) {
    d.motors = false;
    d.z = d.tz = 0;  // it drops
  }
}

void SimWorld::set_mocap_frozen(bool frozen, const std::string& frame) {
  if (frame.empty())
    frozen_all_ = frozen;
  else
    frozen_[frame] = frozen;
}

void SimWorld::advance_to(double now) {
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

void SimWorld::mocap_poses(double now, std::vector<Pose>* out) {
  if (frozen_all_) return;
  if (last_mocap_ >= 0 && now - last_mocap_ < 1.0 / config_.rate_hz - 1e-9) return;
  last_mocap_ = now;
  // The sample `latency` ago (the newest one at or before it).
  const double t_seen = now - config_.latency_s;
  const std::map<std::string, SimDrone>* seen = &drones_;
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
    Pose p;
    p.frame = f;
    p.stamp = stamp;
    p.x = d.x + noise(rng_);
    p.y = d.y + noise(rng_);
    p.z = d.z + noise(rng_);
    p.yaw = d.yaw;
    out->push_back(p);
  }
}

void SimSource::poll(double now, std::vector<Pose>* out) {
  world_->advance_to(now);  // the source drives the simulated world's clock
  world_->mocap_poses(now, out);
}

bool SimSink::takeoff(const std::vector<std::string>& frames, double height, double) {
  for (const auto& f : frames)
    if (auto* d = world_->drone(f)) d->tz = height;
  return true;
}

void SimSink::send(const std::string& frame, const Waypoint& w) {
  if (auto* d = world_->drone(frame)) {
    if (!d->motors) return;
    d->tx = w.x;
    d->ty = w.y;
    d->tz = w.z;
    d->yaw = w.yaw_deg * 3.14159265358979323846 / 180.0;
    d->streaming = true;
    ++d->setpoints;
  }
}

bool SimSink::land(const std::vector<std::string>& frames, double) {
  for (const auto& f : frames)
    if (auto* d = world_->drone(f)) {
      d->streaming = false;  // notify_setpoints_stop
      d->tz = 0;
    }
  return true;
}

}  // namespace rapid::adapter

#include "rapid/adapter/geometry.hpp"
#include "rapid/client/types.hpp"

namespace rapid::adapter {

void place_sim_drones(SimWorld* world, const AdapterConfig& config, const client::Track& track) {
  const Transform2D frame(config.frame);
  for (std::size_t i = 0; i < config.agents.size(); ++i) {
    double x = 0, y = 0;
    if (!config.sim_start.empty()) {
      x = config.sim_start[i][0];
      y = config.sim_start[i][1];
    } else if (!track.s.empty()) {
      // Rows 0.6 m apart behind the start line, alternating 0.35 m left and right.
      const double s = track.start_s - 0.3 - 0.6 * static_cast<double>(i);
      std::size_t k = 0;
      while (k + 1 < track.s.size() && track.s[k] < s) ++k;
      const std::size_t a = k > 0 ? k - 1 : k, b = k + 1 < track.s.size() ? k + 1 : k;
      double tx = track.centerline[b][0] - track.centerline[a][0];
      double ty = track.centerline[b][1] - track.centerline[a][1];
      const double n = std::hypot(tx, ty);
      if (n > 0) tx /= n, ty /= n;
      const double lateral = (i % 2 == 0) ? 0.35 : -0.35;
      x = track.centerline[k][0] - ty * lateral;
      y = track.centerline[k][1] + tx * lateral;
    }
    const Vec3 m = frame.to_mocap({x, y, 0});
    world->add_drone(config.agents[i].mocap_frame, m.x, m.y, 0);
  }
}

}  // namespace rapid::adapter
