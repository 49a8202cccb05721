#pragma once
// Built-in tracks, pure data in metres (see docs/tracks.md for their layout):
//   oval     closed, two 15 m straights and two 5 m-radius semicircles, half-widths 1.25 m
//   hairpin  open, 3 m grid, straight, a 2.25 m-radius hairpin, an S, finish; half-widths 1.0 m
//   narrow   the hairpin layout with half-widths 0.75 m, for three agents
//   lab      closed, a motion-capture room's stadium: outer edges 6 x 4 m centred on the origin,
//            2 m straights, 1.4 m-radius turns, half-widths 0.6 m, 12.8 m a lap
//   lab_narrow  the lab layout with half-widths 0.45 m, for three drones
// Every built-in passes curvature_issues(0.15) with margin and does not overlap itself.
#include <string>
#include <vector>

#include "rapid/solver/error.hpp"
#include "rapid/solver/track.hpp"

namespace rapid::sim {

std::vector<std::string> builtin_track_names();

// The spec of a built-in track; empty points if the name is unknown.
solver::TrackSpec builtin_track_spec(const std::string& name);

// Error (code invalid_argument, field "track") for unknown names.
solver::Result<solver::Track> builtin_track(const std::string& name);

}  // namespace rapid::sim
