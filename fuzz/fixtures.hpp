#pragma once
// What the request-body targets parse against: the built-in hairpin and a two-agent race on it
// ("ego", Dubins, RAPID; "q", quadrotor, reactive MPC), as the daemon would hold them.
#include <memory>
#include <string>

#include "race_json.hpp"
#include "rapid/sim/builtin_tracks.hpp"

namespace rapid::fuzz {

inline const std::shared_ptr<const solver::Track>& hairpin() {
  static const auto track =
      std::make_shared<const solver::Track>(sim::builtin_track("hairpin").value());
  return track;
}

// Only "hairpin" exists, as if the daemon held no uploaded track.
inline std::shared_ptr<const solver::Track> lookup_track(const std::string& name) {
  return name == "hairpin" ? hairpin() : nullptr;
}

inline const server::RaceDef& two_agents() {
  static const server::RaceDef def = [] {
    const server::Json body = server::Json::parse(R"({"track": "hairpin", "agents": [
      {"id": "ego", "model": "dubins"}, {"id": "q", "model": "quadrotor", "planner": "reactive"}]})");
    return server::parse_race_def(body, server::Limits{}, lookup_track).value();
  }();
  return def;
}

}  // namespace rapid::fuzz
