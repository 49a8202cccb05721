#pragma once
// The ROS1 (roscpp) source and sink: `ros-tf` reads /tf (world -> cfN, as crazyswarm_server
// publishes them at the mocap rate), `crazyswarm-ros` streams /cfN/cmd_position and calls the
// takeoff, land, notify_setpoints_stop and /emergency services.
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "rapid/adapter/mocap.hpp"
#include "rapid/adapter/sink.hpp"

namespace rapid::adapter::ros_io {

// ros::init without ROS's own SIGINT handler (the adapter's lands the drones first).
// node_name: "rapid_adapter" for the one adapter that flies; anonymous (a suffix per process) for
// the one-shot commands (check, emergency): ROS shuts down a node when another registers under
// its name, so a `rapid-adapter emergency` or `check` with the flying adapter's name kicked one of
// the two off the master (an emergency stop whose /emergency call then never went out).
void init(int argc, char** argv, const std::string& node_name, bool anonymous = false);
bool master_up();

class RosTfSource : public MocapSource {
 public:
  explicit RosTfSource(std::string world_frame = "world");
  ~RosTfSource() override;
  const char* kind() const override { return "ros-tf"; }
  void poll(double now, std::vector<Pose>* out) override;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

class CrazyswarmSink : public WaypointSink {
 public:
  explicit CrazyswarmSink(const std::vector<std::string>& frames, double service_timeout_s = 2.0);
  ~CrazyswarmSink() override;
  const char* kind() const override { return "crazyswarm-ros"; }
  bool takeoff(const std::vector<std::string>& frames, double height, double duration) override;
  void send(const std::string& frame, const Waypoint& waypoint) override;
  bool land(const std::vector<std::string>& frames, double duration) override;
  void emergency() override;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Calls /emergency once (the `rapid-adapter emergency` command); false if the service failed.
bool call_emergency(double timeout_s);

}  // namespace rapid::adapter::ros_io
