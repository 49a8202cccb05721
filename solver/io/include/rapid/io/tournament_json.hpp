#pragma once
// A tournament (sim/tournament.hpp) as JSON text, schema "rapid.tournament/1" (documented in
// docs/tournament.md): the totals, solve-time summaries of the ego and the opponents, and one
// record per race with its initial states, so any race can be re-run on its own.
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "rapid/sim/tournament.hpp"

namespace rapid::io {

inline constexpr const char* kTournamentSchema = "rapid.tournament/1";

// The track as the JSON's "track" block names it: what a merge of shards carries over without
// loading the track again (its file may be on another machine).
struct TournamentTrack {
  std::string name;
  std::string source;  // how the user named it (built-in name or file path)
  bool closed = true;
  double length = 0, start_s = 0, finish_s = 0;  // [m]
};
// track_label: how the user named it; empty: the track's name.
TournamentTrack tournament_track(const solver::Track& track, const std::string& track_label);

struct TournamentJsonOptions {
  std::string track_label;      // how the user named the track (built-in name or file path)
  bool include_races = true;    // the per-race "races" array
  bool include_machine = true;  // nproc / compiler / build (facts of this run, not of the result)
  int jobs = 1;                 // races run at once (machine.jobs)
  // How they ran (machine.parallelism: "none", "threads", "processes"; choose_parallelism).
  sim::Parallelism parallelism = sim::Parallelism::none;
  // Set: the document is this shard of the tournament (`rapid tournament --shard`), written for
  // `rapid tournament merge`: a "shard" block (index, count, the tournament's options in full)
  // and each race's raw solve-time samples ("solve_ms_samples"), so that the merge recomputes
  // every total, solve times included, as the whole run does. Needs include_races.
  std::optional<sim::Shard> shard;
  // Set: written as the "machine" block instead of this process's (a merge names its shards').
  std::optional<nlohmann::json> machine;
  int indent = 2;  // -1: one line
};

std::string tournament_json(const solver::Track& track, const sim::TournamentResult& result,
                            const TournamentJsonOptions& options = {});
std::string tournament_json(const TournamentTrack& track, const sim::TournamentResult& result,
                            const TournamentJsonOptions& options = {});

// What `rapid tournament --json` writes: tournament_json of the result and, with a baseline
// (--baseline-ego: the same starts with the ego's planner swapped), its block under "baseline"
// (the same keys) and "pairs" (sim::pair_starts: the two start by start). A merge of shards
// writes it too, from the merged results.
std::string tournament_report_json(const TournamentTrack& track,
                                   const sim::TournamentResult& result,
                                   const sim::TournamentResult* baseline,
                                   const TournamentJsonOptions& options = {});

// This process's "machine" block: nproc, jobs, parallelism, build.
nlohmann::json machine_json(int jobs, sim::Parallelism parallelism);

// Race records with their raw solve-time samples as one line of JSON, and back (bitwise: doubles
// are written to round-trip). The worker processes of `rapid tournament --jobs` hand their races
// to the parent this way. Parse errors have code parse_error and name the field.
std::string race_records_json(const std::vector<sim::RaceRecord>& records);
solver::Result<std::vector<sim::RaceRecord>> parse_race_records(std::string_view text);
// The same from a parsed array (a shard's "races", each with its "solve_ms_samples").
solver::Result<std::vector<sim::RaceRecord>> parse_race_record_array(const nlohmann::json& races);

// Tournament options as JSON, every field (the planner's by planner_options_json, under
// "planner"; "max_steps" null when unset), and back: parse(json(o)) == o, doubles bitwise. The
// worker processes of `rapid tournament --jobs` are sent their options this way. The reader is
// strict (unknown keys, wrong types, unknown planner, model or solver names: an Error naming the
// field, e.g. "planner.horizon", "sampling.speed", "v_max_by_position[1]"); a key absent or null
// keeps its default. Values are not range-checked: sim::validate is (run_races calls it).
nlohmann::json tournament_options_json(const sim::TournamentOptions& options);
solver::Result<sim::TournamentOptions> parse_tournament_options(const nlohmann::json& j);

}  // namespace rapid::io
