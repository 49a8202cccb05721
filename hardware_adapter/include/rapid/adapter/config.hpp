#pragma once
// The adapter's configuration (a JSON file, hardware_adapter/README.md): which agents it flies,
// with which planner, which it only observes, the frames, the rate and the safety limits.
// Units: metres, seconds, radians (yaw in the config: degrees, as Crazyswarm has it).
#include <optional>
#include <string>
#include <vector>

#include "rapid/sim/plant.hpp"

namespace rapid::adapter {

struct AgentConfig {
  std::string id;                 // the race's agent id (e.g. "cf1")
  std::string mocap_frame;        // the mocap frame name (default: id), e.g. /tf world -> cf1
  bool controlled = true;         // false: observed only (flown by someone else)
  std::string planner = "rapid";  // rapid | reactive | seibr (controlled and observed alike)
  std::string model = "quadrotor";
  std::optional<double> v_max;   // default: the daemon's model default
  std::string heading = "pose";  // pose | velocity: where the state's yaw comes from
};

struct FrameConfig {
  // track = R(theta) * mocap + (tx, ty); yaw_track = yaw_mocap + theta. z is not transformed.
  double theta = 0, tx = 0, ty = 0;
};

struct SafetyConfig {
  double mocap_hold_s = 0.25;      // a pose older than this: hold the last safe position
  double mocap_land_s = 1.0;       // ... still stale after this: land
  double daemon_land_s = 5.0;      // no usable plan for this long: land (hold before)
  double geofence_margin_m = 0.3;  // beyond the track edges
  double max_step_m = 0.3;         // per period, between consecutive waypoints
  double z_min = 0.2, z_max = 1.5;
  double max_duration_s = 120;  // then land everyone
};

struct AdapterConfig {
  // The daemon.
  std::string host = "127.0.0.1";
  int port = 8080;
  std::string token;
  std::string race_id;  // attach to this race; empty: create one from track + agents
  std::string track = "hairpin";
  double plan_deadline_ms = 30;  // sent as each plan's deadline_ms
  double plan_timeout_ms = 80;   // all of one period's plans together, wall clock
  bool delete_race_at_exit = false;

  double rate_hz = 10;  // the control loop (and the race's dt = 1 / rate_hz)
  int horizon = 5;
  double altitude_m = 0.5;  // flight altitude, held
  double takeoff_duration_s = 2.5;
  double land_duration_s = 3.0;
  double yaw_deg = 0;  // commanded yaw (mocap frame), held
  // crazyswarm-ros: a drone's last waypoint is re-sent when the loop sent none for this long
  // (keepalive_sink.hpp): the firmware levels after 0.5 s without a setpoint.
  double setpoint_keepalive_s = 0.15;
  double velocity_tau_s = 0.1;  // low-pass of the finite-difference velocity

  FrameConfig frame;
  SafetyConfig safety;
  std::vector<AgentConfig> agents;

  std::string source = "sim";         // sim | replay | ros-tf
  std::string sink = "sim";           // sim | crazyswarm-ros
  std::string world_frame = "world";  // ros-tf: the mocap world frame of /tf
  std::string replay_path;            // for source "replay": CSV t,frame,x,y,z,yaw
  sim::PlantConfig sim;               // the `sim` source and sink's plant
  // Start positions [x, y] of the simulated drones (track frame, in agents order); empty: a
  // staggered grid behind the start line. Observed agents' simulated drones hover there.
  std::vector<std::vector<double>> sim_start;

  std::string pid_file = "/tmp/rapid-adapter.pid";

  // Field errors ("agents[1].planner: ..."), empty when valid.
  std::vector<std::string> validate() const;
  std::vector<std::string> controlled_ids() const;
};

// Reads a JSON file; unknown fields are errors. On failure returns nullopt and fills *error.
std::optional<AdapterConfig> load_config(const std::string& path, std::string* error);
std::optional<AdapterConfig> parse_config(const std::string& json_text, std::string* error);

}  // namespace rapid::adapter
