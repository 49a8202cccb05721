#pragma once
// A simulated race as files: the summary JSON (with the full per-step log, schema in
// docs/race_log.md) and the race SVG (track, paths, one marker per second, collisions).
// JSON stays inside rapid_io: callers get text.
#include <string>

#include "rapid/solver/track.hpp"

#include "rapid/sim/simulator.hpp"

namespace rapid::io {

// Schema tag written as "schema" at the top of every race JSON.
inline constexpr const char* kRaceLogSchema = "rapid.race/1";

struct RaceJsonOptions {
  std::string track_label;  // how the user named the track (built-in name or file path)
  bool include_log = true;  // the per-step "log" array (most of the size)
  int indent = 2;           // -1: one line
};

// The summary of `result` and the race that produced it (`sim` gives the track, agents, options,
// seed and initial states) as JSON text.
std::string race_json(const sim::Simulator& sim, const sim::SimResult& result,
                      const RaceJsonOptions& options = {});
// The same for a live (or stopped) race: `result` is session.result().
std::string race_json(const sim::SimSession& session, const sim::SimResult& result,
                      const RaceJsonOptions& options = {});

// The race as an SVG document: the track with its start and finish lines, each agent's path in its
// colour, a marker every second (every round(1 / dt) steps) and a cross at each collision.
std::string race_svg(const sim::Simulator& sim, const sim::SimResult& result);

// The track alone (edges, centerline, start and finish lines) as an SVG document.
std::string track_svg(const solver::Track& track);

}  // namespace rapid::io
