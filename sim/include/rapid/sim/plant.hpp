#pragma once
// The built-in stand-in for the drones and the mocap: each drone follows its last waypoint with a
// first-order lag (takeoff and land are waypoints too); the source reports the drones' poses with
// noise, dropouts and latency. The whole adapter runs on it with no hardware.
#include <deque>
#include <map>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "rapid/adapter/config.hpp"
#include "rapid/adapter/mocap.hpp"
#include "rapid/adapter/sink.hpp"

namespace rapid::adapter {

struct SimDrone {
  std::string frame;
  double x = 0, y = 0, z = 0, yaw = 0;  // mocap frame
  double tx = 0, ty = 0, tz = 0;        // the waypoint it follows
  bool motors = true;                   // false after an emergency stop
  bool streaming = false;               // streamed setpoints (not the high-level commander)
  int setpoints = 0;                    // streamed setpoints received
};

class SimWorld {
 public:
  explicit SimWorld(SimSourceConfig config) : config_(config), rng_(config.seed) {}
  void add_drone(const std::string& frame, double x, double y, double z = 0);
  // Advances the drones to time now [s] (monotonic; the first call sets the start).
  void advance_to(double now);
  double now() const { return now_; }

  SimDrone* drone(const std::string& frame);
  const std::map<std::string, SimDrone>& drones() const { return drones_; }
  // Tests: a mocap that stops publishing (all frames or one).
  void set_mocap_frozen(bool frozen, const std::string& frame = "");
  bool emergency_called() const { return emergency_; }
  void emergency();

  // The poses the mocap reports at `now` (latency, dropout, noise applied), one per drone.
  void mocap_poses(double now, std::vector<Pose>* out);
  double min_pair_distance_flying(double z_flying = 0.1) const { return min_pair_; }

 private:
  struct Sample {
    double t;
    std::map<std::string, SimDrone> drones;
  };
  SimSourceConfig config_;
  std::mt19937 rng_;
  std::map<std::string, SimDrone> drones_;
  std::deque<Sample> history_;  // for latency
  double now_ = -1, last_mocap_ = -1;
  bool frozen_all_ = false;
  std::map<std::string, bool> frozen_;
  bool emergency_ = false;
  double min_pair_ = 1e9;
};

class SimSource : public MocapSource {
 public:
  explicit SimSource(SimWorld* world) : world_(world) {}
  const char* kind() const override { return "sim"; }
  void poll(double now, std::vector<Pose>* out) override;

 private:
  SimWorld* world_;
};

class SimSink : public WaypointSink {
 public:
  explicit SimSink(SimWorld* world) : world_(world) {}
  const char* kind() const override { return "sim"; }
  bool takeoff(const std::vector<std::string>& frames, double height, double duration) override;
  void send(const std::string& frame, const Waypoint& waypoint) override;
  bool land(const std::vector<std::string>& frames, double duration) override;
  void emergency() override { world_->emergency(); }

 private:
  SimWorld* world_;
};

}  // namespace rapid::adapter

namespace rapid::client {
struct Track;
}

namespace rapid::adapter {
// One simulated drone per configured agent, on the ground at config.sim_start (track frame) or a
// staggered grid behind the start line, placed in the mocap frame by config.frame.
void place_sim_drones(SimWorld* world, const AdapterConfig& config, const client::Track& track);
}  // namespace rapid::adapter
