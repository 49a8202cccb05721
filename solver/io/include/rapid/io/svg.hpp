#pragma once
// Top-view SVG pictures of a track and, optionally, a race on it: asphalt and edges, dashed
// centerline, start line (brown) and finish line (gold), a metre scale bar and a title; then each
// agent's path in its palette colour with a legend, markers every `marker_every` samples, and red
// crosses at collisions. World x to the right, y up, equal axis scale.
//
// Element classes, for tools and tests: <polyline class="agent-path"> (one per agent),
// <circle class="agent-marker">, <g class="collision">, <line class="start-line">,
// <line class="finish-line">, <path class="asphalt">, <path class="edge">,
// <path class="centerline">, <g class="scale-bar">, <text class="title">, <g class="legend">.
#include <Eigen/Core>
#include <memory>
#include <string>
#include <vector>

#include "rapid/solver/error.hpp"
#include "rapid/solver/track.hpp"

namespace rapid::io {

struct SvgAgentPath {
  std::string label;                    // legend text; empty: "agent <i>"
  std::vector<Eigen::Vector2d> points;  // world positions [m]
  int marker_every = 10;                // a dot every N points (0: none)
};

struct SvgScene {
  std::shared_ptr<const solver::Track> track;  // required
  std::vector<SvgAgentPath> agents;
  std::vector<Eigen::Vector2d> collisions;  // world positions [m]
  std::string title;                        // empty: the track's name
  double width_px = 1000;                   // drawing width (the height follows the track)
};

// Agent i's colour: green, blue, orange, purple, then cyan, magenta, olive, brown, grey, ...
std::string agent_color(int index);

// The SVG document; an empty scene (no track) gives a small SVG saying so.
std::string render_svg(const SvgScene& scene);

// Writes text to a file (error code io_error if it cannot).
solver::Status write_text_file(const std::string& path, const std::string& text);

}  // namespace rapid::io
