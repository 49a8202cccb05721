#include "rapid/sim/builtin_tracks.hpp"

#include <cmath>
#include <numbers>

namespace rapid::sim {

using namespace rapid::solver;  // the planning types the harness drives
namespace {

// Draws a centerline from straights and circular arcs, one point every ~kStep metres.
class Turtle {
 public:
  Turtle(double x, double y, double heading, double w) : x_(x), y_(y), th_(heading), w_(w) {
    emit();
  }

  void straight(double len) {
    const int n = std::max(1, static_cast<int>(std::round(len / kStep)));
    const double d = len / n;
    for (int i = 0; i < n; ++i) {
      x_ += d * std::cos(th_);
      y_ += d * std::sin(th_);
      emit();
    }
  }

  // Arc of `radius` through `degrees` (positive: turn left).
  void arc(double radius, double degrees) {
    const double angle = degrees * std::numbers::pi / 180.0;
    const double len = radius * std::abs(angle);
    const int n = std::max(2, static_cast<int>(std::round(len / kStep)));
    const double sign = angle > 0 ? 1.0 : -1.0;
    const double cx = x_ - sign * radius * std::sin(th_);
    const double cy = y_ + sign * radius * std::cos(th_);
    const double th0 = th_;
    for (int i = 1; i <= n; ++i) {
      th_ = th0 + angle * i / n;
      x_ = cx + sign * radius * std::sin(th_);
      y_ = cy - sign * radius * std::cos(th_);
      emit();
    }
  }

  std::vector<TrackPoint> points;

 private:
  static constexpr double kStep = 0.25;
  void emit() { points.push_back(TrackPoint{x_, y_, w_, w_}); }
  double x_, y_, th_, w_;
};

// A stadium: two straights and two half-circle turns, closed, one lap, starting at (x0, y0) in
// the middle of the bottom straight, heading +x (so the grid behind s = 0 is straight too).
TrackSpec stadium(const std::string& name, double x0, double y0, double radius, double straight,
                  double half_width) {
  Turtle t(x0, y0, 0.0, half_width);
  t.straight(0.5 * straight);
  t.arc(radius, 180);
  t.straight(straight);
  t.arc(radius, 180);
  t.straight(0.5 * straight);
  TrackSpec spec;
  spec.name = name;
  spec.points = std::move(t.points);
  spec.points.pop_back();  // back at the first point
  spec.closed = true;
  spec.start_s = 0.0;
  spec.laps = 1;
  return spec;
}

TrackSpec oval() {
  return stadium("oval", 7.5, 0.0, 5.0, 15.0, 1.25);
}

// 3 m grid + 7 m straight, a right hairpin of radius 2.25 m, a short straight back, a left-right
// S of radius 3 m, then the run to the finish: about 34.5 m.
TrackSpec hairpin_layout(const std::string& name, double half_width) {
  Turtle t(0.0, 0.0, 0.0, half_width);
  t.straight(10.0);
  t.arc(2.25, -180);
  t.straight(4.0);
  t.arc(3.0, 90);
  t.arc(3.0, -90);
  t.straight(4.0);
  TrackSpec spec;
  spec.name = name;
  spec.points = std::move(t.points);
  spec.closed = false;
  spec.start_s = kDefaultOpenStartOffset;
  return spec;
}

// A motion-capture room's track (the paper's hardware races): a stadium whose outer edges fill
// 6 x 4 m centred on the origin (the room's centre) at half-width 0.6 m: 2 m straights, turns of
// 1.4 m radius on the centerline, 12.8 m a lap, starting in the middle of the bottom straight.
// `lab_narrow` (three drones, as the paper's narrower three-drone track) is the same centerline at
// half-width 0.45 m.
TrackSpec lab_layout(const std::string& name, double half_width) {
  constexpr double kRadius = 1.4, kStraight = 2.0;
  return stadium(name, 0.0, -kRadius, kRadius, kStraight, half_width);
}

}  // namespace

std::vector<std::string> builtin_track_names() {
  return {"oval", "hairpin", "narrow", "lab", "lab_narrow"};
}

TrackSpec builtin_track_spec(const std::string& name) {
  if (name == "oval") return oval();
  if (name == "hairpin") return hairpin_layout("hairpin", 1.0);
  if (name == "narrow") return hairpin_layout("narrow", 0.75);
  if (name == "lab") return lab_layout("lab", 0.6);
  if (name == "lab_narrow") return lab_layout("lab_narrow", 0.45);
  return TrackSpec{};
}

Result<Track> builtin_track(const std::string& name) {
  TrackSpec spec = builtin_track_spec(name);
  if (spec.points.empty()) {
    std::string list;
    for (const auto& n : builtin_track_names()) list += (list.empty() ? "" : ", ") + n;
    return make_error(ErrorCode::invalid_argument,
                      "unknown built-in track '" + name + "' (known: " + list + ")", "track");
  }
  return Track::build(std::move(spec));
}

}  // namespace rapid::sim
