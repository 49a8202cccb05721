#pragma once
// Motion-capture sources behind one interface: `sim` (built-in drones, sim.hpp), `replay` (a CSV),
// `ros-tf` (ros/, when built with roscpp). Poses are in the mocap world frame.
#include <memory>
#include <string>
#include <vector>

namespace rapid::adapter {

struct Pose {
  std::string frame;  // the mocap frame name (cf1, ...)
  double stamp = 0;   // mocap time stamp [s] (the source's clock)
  double x = 0, y = 0, z = 0;
  double roll = 0, pitch = 0, yaw = 0;  // [rad]
};

class MocapSource {
 public:
  virtual ~MocapSource() = default;
  virtual const char* kind() const = 0;
  // Poses that arrived since the last call (now: the adapter's monotonic time [s]).
  virtual void poll(double now, std::vector<Pose>* out) = 0;
};

// Replays a recorded CSV (`t,frame,x,y,z,yaw` with t in seconds, yaw in radians; a header line and
// lines starting with '#' are skipped): a row is delivered once now - start >= t - t0.
class ReplaySource : public MocapSource {
 public:
  // nullptr and *error on an unreadable or malformed file.
  static std::unique_ptr<ReplaySource> open(const std::string& path, std::string* error);
  const char* kind() const override { return "replay"; }
  void poll(double now, std::vector<Pose>* out) override;
  bool finished() const { return next_ >= rows_.size(); }

 private:
  std::vector<Pose> rows_;
  std::size_t next_ = 0;
  double start_ = -1;
};

}  // namespace rapid::adapter
