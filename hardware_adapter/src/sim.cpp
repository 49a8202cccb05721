#include "rapid/adapter/sim.hpp"

#include <cmath>

#include "rapid/adapter/geometry.hpp"
#include "rapid/client/types.hpp"

namespace rapid::adapter {

void SimSource::poll(double now, std::vector<Pose>* out) {
  world_->advance_to(now);  // the source drives the simulated world's clock
  poses_.clear();
  world_->mocap_poses(now, &poses_);
  for (const auto& q : poses_) {
    Pose p;
    p.frame = q.frame;
    p.stamp = q.stamp;
    p.x = q.x;
    p.y = q.y;
    p.z = q.z;
    p.yaw = q.yaw;
    out->push_back(p);
  }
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

void place_sim_drones(sim::Plant* world, const AdapterConfig& config, const client::Track& track) {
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
