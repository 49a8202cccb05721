#pragma once
// Test scenes: built-in tracks and cars placed by arc length and lateral offset.
#include <doctest/doctest.h>

#include <memory>
#include <string>

#include "rapid/sim/builtin_tracks.hpp"
#include "rapid/solver/track.hpp"

namespace rapid::test {

inline std::shared_ptr<const solver::Track> track_named(const std::string& name) {
  auto t = sim::builtin_track(name);
  REQUIRE(t.ok());
  return std::make_shared<const solver::Track>(std::move(t).value());
}

// A Dubins state at arc length s, lateral offset e (+ left), heading along the track, speed v.
inline Eigen::VectorXd car(const solver::Track& track, double s, double e, double v) {
  const Eigen::Vector2d p = track.position(s) + e * track.normal(s);
  Eigen::VectorXd x(4);
  x << p.x(), p.y(), v, track.heading(s);
  return x;
}

}  // namespace rapid::test
