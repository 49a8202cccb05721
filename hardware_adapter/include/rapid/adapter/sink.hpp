#pragma once
// Waypoint sinks: `sim` (sim.hpp) and `crazyswarm-ros` (ros/). Waypoints are in the mocap frame.
#include <string>
#include <vector>

namespace rapid::adapter {

struct Waypoint {
  double x = 0, y = 0, z = 0;
  double yaw_deg = 0;  // degrees, as the Crazyflie firmware reads cmd_position
};

class WaypointSink {
 public:
  virtual ~WaypointSink() = default;
  virtual const char* kind() const = 0;
  virtual bool takeoff(const std::vector<std::string>& frames, double height, double duration) = 0;
  // A streamed position setpoint (the firmware levels after 500 ms without one).
  virtual void send(const std::string& frame, const Waypoint& waypoint) = 0;
  // Ends streaming (notify_setpoints_stop) and lands through the high-level commander.
  virtual bool land(const std::vector<std::string>& frames, double duration) = 0;
  // Motors off at once (Crazyswarm's /emergency).
  virtual void emergency() = 0;
};

}  // namespace rapid::adapter
