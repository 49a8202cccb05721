#pragma once
// The `sim` source and sink: the adapter's interfaces over the simulated plant
// (rapid/sim/plant.hpp: drones that follow their waypoint with a first-order lag, a mocap with
// noise, dropouts and latency). The whole adapter runs on it with no hardware.
#include <string>
#include <vector>

#include "rapid/adapter/config.hpp"
#include "rapid/adapter/mocap.hpp"
#include "rapid/adapter/sink.hpp"
#include "rapid/sim/plant.hpp"

namespace rapid::adapter {

class SimSource : public MocapSource {
 public:
  explicit SimSource(sim::Plant* world) : world_(world) {}
  const char* kind() const override { return "sim"; }
  void poll(double now, std::vector<Pose>* out) override;

 private:
  sim::Plant* world_;
  std::vector<sim::PlantPose> poses_;  // scratch
};

class SimSink : public WaypointSink {
 public:
  explicit SimSink(sim::Plant* world) : world_(world) {}
  const char* kind() const override { return "sim"; }
  bool takeoff(const std::vector<std::string>& frames, double height, double duration) override;
  void send(const std::string& frame, const Waypoint& waypoint) override;
  bool land(const std::vector<std::string>& frames, double duration) override;
  void emergency() override { world_->emergency(); }

 private:
  sim::Plant* world_;
};

}  // namespace rapid::adapter

namespace rapid::client {
struct Track;
}

namespace rapid::adapter {
// One simulated drone per configured agent, on the ground at config.sim_start (track frame) or a
// staggered grid behind the start line, placed in the mocap frame by config.frame.
void place_sim_drones(sim::Plant* world, const AdapterConfig& config, const client::Track& track);
}  // namespace rapid::adapter
