// `rapid tracks list` and `rapid tracks show NAME_OR_FILE`.
#include <algorithm>
#include <cstdio>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "common.hpp"
#include "rapid/io/race_log.hpp"
#include "rapid/sim/builtin_tracks.hpp"

namespace rapid::cli {

namespace {

using nlohmann::json;

struct ShowArgs {
  std::string track;
  std::string svg;
  bool json = false;
  double radius = 0.15;
  std::optional<bool> closed;
};

json track_facts(const solver::Track& track, double radius) {
  double wl_min = 1e300, wl_max = 0, wr_min = 1e300, wr_max = 0;
  for (const solver::TrackPoint& p : track.sample(0.1)) {
    wl_min = std::min(wl_min, p.w_left);
    wl_max = std::max(wl_max, p.w_left);
    wr_min = std::min(wr_min, p.w_right);
    wr_max = std::max(wr_max, p.w_right);
  }
  json issues = json::array();
  for (const solver::CurvatureIssue& c : track.curvature_issues(radius)) {
    issues.push_back(json{{"s", c.s}, {"radius", c.radius}, {"required", c.required}});
  }
  const solver::BoundingBox b = track.bounds();
  return json{
      {"name", track.name()},
      {"closed", track.closed()},
      {"length", track.length()},
      {"start_s", track.start_s()},
      {"finish_s", track.finish_s()},
      {"laps", track.laps()},
      {"points", track.spec().points.size()},
      {"min_radius_of_curvature", track.min_radius_of_curvature()},
      {"w_left", {{"min", wl_min}, {"max", wl_max}}},
      {"w_right", {{"min", wr_min}, {"max", wr_max}}},
      {"bounds", {{"x_min", b.x_min}, {"y_min", b.y_min}, {"x_max", b.x_max}, {"y_max", b.y_max}}},
      {"agent_radius", radius},
      {"curvature_issues", issues}};
}

int run_list(bool as_json) {
  json rows = json::array();
  for (const std::string& name : sim::builtin_track_names()) {
    auto track = sim::builtin_track(name);
    if (!track) {
      std::cerr << "rapid tracks list: error: built-in track '" << name
                << "' does not build: " << track.error().message << "\n";
      return kExitRuntime;
    }
    rows.push_back(json{{"name", name},
                        {"length", track->length()},
                        {"closed", track->closed()},
                        {"min_radius_of_curvature", track->min_radius_of_curvature()}});
  }
  if (as_json) {
    std::cout << json{{"tracks", rows}}.dump(2) << "\n";
    return kExitOk;
  }
  std::printf("%-10s %10s  %-6s  %s\n", "name", "length[m]", "kind", "min radius[m]");
  for (const json& r : rows) {
    std::printf("%-10s %10.2f  %-6s  %.2f\n", r["name"].get<std::string>().c_str(),
                r["length"].get<double>(), r["closed"].get<bool>() ? "closed" : "open",
                r["min_radius_of_curvature"].get<double>());
  }
  return kExitOk;
}

int run_show(const ShowArgs& args) {
  auto loaded = load_track(args.track, 1, args.closed);
  if (!loaded) return usage_error("tracks show", loaded.error().message);
  const solver::Track& track = **loaded;
  const json facts = track_facts(track, args.radius);
  if (!args.svg.empty()) {
    if (!write_output("tracks show", args.svg, io::track_svg(track))) return kExitRuntime;
  }
  if (args.json) {
    std::cout << facts.dump(2) << "\n";
    return kExitOk;
  }
  std::printf("track      %s (%s)\n", track.name().c_str(), track.closed() ? "closed" : "open");
  std::printf("length     %.3f m, %zu points\n", track.length(), track.spec().points.size());
  std::printf("start      s = %.3f m\n", track.start_s());
  std::printf("finish     s = %.3f m (%d lap%s)\n", track.finish_s(), track.laps(),
              track.laps() == 1 ? "" : "s");
  std::printf("half-width left %.2f..%.2f m, right %.2f..%.2f m\n",
              facts["w_left"]["min"].get<double>(), facts["w_left"]["max"].get<double>(),
              facts["w_right"]["min"].get<double>(), facts["w_right"]["max"].get<double>());
  std::printf("min radius of curvature %.3f m\n", track.min_radius_of_curvature());
  const solver::BoundingBox b = track.bounds();
  std::printf("bounds     x %.2f..%.2f, y %.2f..%.2f m\n", b.x_min, b.x_max, b.y_min, b.y_max);
  const json& issues = facts["curvature_issues"];
  if (issues.empty()) {
    std::printf("curvature  no issues for an agent radius of %.2f m\n", args.radius);
  } else {
    std::printf("curvature  %zu issue%s for an agent radius of %.2f m:\n", issues.size(),
                issues.size() == 1 ? "" : "s", args.radius);
    for (const json& c : issues) {
      std::printf("  s = %8.3f m: radius %.3f m < required %.3f m\n", c["s"].get<double>(),
                  c["radius"].get<double>(), c["required"].get<double>());
    }
  }
  if (!args.svg.empty()) std::printf("svg        %s\n", args.svg.c_str());
  return kExitOk;
}

}  // namespace

void add_tracks_command(CLI::App& app, int* code) {
  CLI::App* tracks = app.add_subcommand("tracks", "List the built-in tracks or show one track");
  tracks->require_subcommand(1);

  auto list_json = std::make_shared<bool>(false);
  CLI::App* list = tracks->add_subcommand(
      "list", "Built-in tracks: name, length, closed/open, min radius of curvature");
  list->add_flag("--json", *list_json, "Print JSON instead of a table");
  list->callback([code, list_json] { *code = run_list(*list_json); });

  auto args = std::make_shared<ShowArgs>();
  CLI::App* show = tracks->add_subcommand(
      "show", "Facts of one track (built-in name or track file): length, lines, widths, curvature");
  show->add_option("track", args->track, "Built-in track name or track file (TUM CSV or JSON)")
      ->required();
  show->add_option("--svg", args->svg, "Write the track as an SVG file");
  show->add_flag("--json", args->json, "Print the facts as JSON");
  add_closed_flags(*show, &args->closed);
  show->add_option("--radius", args->radius,
                   "Agent radius for the curvature check [m] (default 0.15)")
      ->check(CLI::NonNegativeNumber);
  show->callback([code, args] { *code = run_show(*args); });
}

}  // namespace rapid::cli
