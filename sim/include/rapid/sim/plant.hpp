#pragma once
// The simulated plant of a drone race: each drone follows its last waypoint with a first-order lag
// (takeoff and land are waypoints too); the mocap reports the drones' poses with noise, dropouts
// and latency. Positions in the mocap frame [m], times in seconds. Standard library only: the
// hardware adapter runs its `sim` source and sink on it (hardware_adapter/src/sim.cpp) without the
// solver.
#include <deque>
#include <map>
#include <random>
#include <string>
#include <vector>

namespace rapid::sim {

struct PlantConfig {
  double lag_tau_s = 0.15;  // first-order lag of the simulated drones toward their waypoint
  double noise_std_m = 0.002;
  double dropout = 0.0;    // probability a pose is not delivered
  double latency_s = 0.0;  // poses describe the drone this long ago (and are stamped so)
  double rate_hz = 100;
  unsigned seed = 1;
};

struct PlantDrone {
  std::string frame;
  double x = 0, y = 0, z = 0, yaw = 0;  // mocap frame
  double tx = 0, ty = 0, tz = 0;        // the waypoint it follows
  bool motors = true;                   // false after an emergency stop
  bool streaming = false;               // streamed setpoints (not the high-level commander)
  int setpoints = 0;                    // streamed setpoints received
};

// What the mocap reports of one drone.
struct PlantPose {
  std::string frame;  // the mocap frame name (cf1, ...)
  double stamp = 0;   // the time the pose describes [s] (now - latency)
  double x = 0, y = 0, z = 0;
  double yaw = 0;  // [rad]
};

class Plant {
 public:
  explicit Plant(PlantConfig config) : config_(config), rng_(config.seed) {}
  void add_drone(const std::string& frame, double x, double y, double z = 0);
  // Advances the drones to time now [s] (monotonic; the first call sets the start).
  void advance_to(double now);
  double now() const { return now_; }

  PlantDrone* drone(const std::string& frame);
  const std::map<std::string, PlantDrone>& drones() const { return drones_; }
  // Tests: a mocap that stops publishing (all frames or one).
  void set_mocap_frozen(bool frozen, const std::string& frame = "");
  bool emergency_called() const { return emergency_; }
  void emergency();

  // The poses the mocap reports at `now` (latency, dropout, noise applied), one per drone.
  void mocap_poses(double now, std::vector<PlantPose>* out);
  double min_pair_distance_flying(double z_flying = 0.1) const { return min_pair_; }

 private:
  struct Sample {
    double t;
    std::map<std::string, PlantDrone> drones;
  };
  PlantConfig config_;
  std::mt19937 rng_;
  std::map<std::string, PlantDrone> drones_;
  std::deque<Sample> history_;  // for latency
  double now_ = -1, last_mocap_ = -1;
  bool frozen_all_ = false;
  std::map<std::string, bool> frozen_;
  bool emergency_ = false;
  double min_pair_ = 1e9;
};

}  // namespace rapid::sim
