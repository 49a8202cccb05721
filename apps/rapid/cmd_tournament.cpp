// `rapid tournament`: the paper's Table I protocol (and Tables III, IV): many seeded races of an
// ego planner against opponents from random starts around the start line. The protocol itself is
// sim/tournament.hpp; this file maps flags to TournamentOptions, shows progress on stderr and
// prints the table. With --race K it re-runs race K alone (the same starts) and can write its full
// race JSON and SVG. With --shard K/N it runs a fixed part of the races, and `rapid tournament
// merge` puts the parts back together (rapid/io/tournament_merge.hpp).
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include "common.hpp"
#include "rapid/io/race_log.hpp"
#include "rapid/io/tournament_json.hpp"
#include "rapid/io/tournament_merge.hpp"
#include "rapid/server/tournament_workers.hpp"
#include "rapid/sim/tournament.hpp"

namespace rapid::cli {

namespace {

struct TournamentArgs {
  std::string track;  // empty: hairpin (2 agents) or narrow (3 agents)
  std::string ego = "rapid";
  std::string baseline_ego;  // empty: none; else every start again with this ego planner
  std::string opponent = "reactive";
  std::string model = "dubins";
  sim::TournamentOptions options;
  int jobs = 1;
  bool processes = false;  // --processes: worker processes even when threads would do
  double vmax_leader = 0, vmax_middle = 0, vmax_follower = 0;  // 0: the protocol's default
  int laps = 1;
  std::optional<bool> closed;  // --closed / --open
  std::string json_path;
  bool no_races = false;
  int race = -1;  // >= 0: re-run this race alone
  std::string race_json_path;
  std::string svg_path;
  std::string shard;  // "K/N": run shard K of N (sim::Shard)
};

struct MergeArgs {
  std::vector<std::string> shards;  // the shards' JSON files
  std::string json_path;
  bool no_races = false;
};

// Flags of the tournament's own fields; the rest are the shared ones (flag_for_field).
std::string tournament_flag(const std::string& field) {
  static const std::map<std::string, std::string> flags = {
      {"agents", "--agents"},
      {"starts", "--starts"},
      {"max_steps", "--max-steps"},
      {"v_max_by_position", "--vmax-leader/--vmax-middle/--vmax-follower"},
      {"sampling.speed", "--start-speed"},
      {"race", "--race"},
      {"shard", "--shard"},
  };
  const auto it = flags.find(field);
  return it != flags.end() ? it->second : flag_for_field(field);
}

int report(const std::string& command, const std::vector<solver::Error>& errors) {
  for (const solver::Error& e : errors) {
    std::string message = e.message;
    const std::string flag = tournament_flag(e.field);
    if (!flag.empty()) message += " (" + flag + ")";
    usage_error(command, message);
  }
  return kExitUsage;
}

// A bar that redraws itself on a terminal; one plain line per race otherwise (logs, pipes).
sim::TournamentProgress progress_printer() {
  const bool tty = ::isatty(::fileno(stderr)) != 0;
  return [tty](int done, int total) {
    if (tty) {
      constexpr int kWidth = 30;
      const int filled = total > 0 ? done * kWidth / total : kWidth;
      std::fprintf(stderr, "\r[%s%s] race %d/%d", std::string(filled, '#').c_str(),
                   std::string(kWidth - filled, ' ').c_str(), done, total);
      if (done == total) std::fprintf(stderr, "\n");
    } else {
      std::fprintf(stderr, "race %d/%d\n", done, total);
    }
    std::fflush(stderr);
  };
}

std::string speeds_text(const std::vector<double>& v) {
  static const char* names3[] = {"leader", "middle", "last"};
  static const char* names2[] = {"leader", "follower"};
  std::string out;
  for (std::size_t i = 0; i < v.size(); ++i) {
    char buf[64];
    std::snprintf(buf, sizeof buf, "%s%s %.2f", i ? ", " : "",
                  v.size() == 3 ? names3[i] : (i < 2 ? names2[i] : "agent"), v[i]);
    out += buf;
  }
  return out + " m/s";
}

void print_table(const std::string& track_label, const sim::TournamentResult& t) {
  const sim::TournamentOptions& o = t.options;
  std::printf("tournament on %s: %s (ego) vs %s, %d agents (%s), %d starts, seed %llu\n",
              track_label.c_str(), solver::to_string(o.ego), solver::to_string(o.opponent),
              o.agents, solver::to_string(o.model), t.starts,
              static_cast<unsigned long long>(o.seed));
  std::printf("speed bounds by starting position: %s\n", speeds_text(o.v_max_by_position).c_str());
  if (o.plant.kind == sim::PlantKind::realistic) {
    std::printf("plant: realistic (lag %.3f s, mocap noise %.4f m, latency %.3f s, dropout %.3f)\n",
                o.plant.lag_tau_s, o.plant.noise_std_m, o.plant.latency_s, o.plant.dropout);
  }
  std::printf("%-20s %20s %9s %9s %9s %6s\n", "", "solve ms mean ± std", "median", "p90", "max",
              "wins");
  auto row = [](const std::string& who, const sim::Summary& s, int wins) {
    char mean[48];
    std::snprintf(mean, sizeof mean, "%.2f ± %.2f", s.mean, s.std);
    // "±" is two bytes in UTF-8: pad by one more so the columns line up.
    std::printf("%-20s %21s %9.2f %9.2f %9.2f %6d\n", who.c_str(), mean, s.median, s.p90, s.max,
                wins);
  };
  row(std::string("ego (") + solver::to_string(o.ego) + ")", t.ego_solve_ms, t.ego_wins);
  row(std::string("opponent (") + solver::to_string(o.opponent) + ")", t.opponent_solve_ms,
      t.opponent_wins);
  std::printf("no winner (stalled at --max-steps): %d\n", t.no_winner);
  std::printf("overtakes %d/%d (started behind, finished first), defends %d/%d (started ahead)\n",
              t.overtakes, t.overtake_chances, t.defends, t.defend_chances);
  if (o.agents > 2) {
    std::printf("ego finished first by start:");
    for (std::size_t k = 0; k < t.ego_first_by_start.size(); ++k) {
      std::printf(" %zu: %d/%d", k + 1, t.ego_first_by_start[k].first,
                  t.ego_first_by_start[k].second);
    }
    std::printf("\n");
  }
  std::printf(
      "collision events %d (ego involved %d; caused by ego %d, by opponents %d, shared %d)\n",
      t.collisions, t.ego_collisions, t.ego_collisions_caused, t.opponent_collisions_caused,
      t.shared_collisions);
  std::printf("off-track steps: ego %d, opponents %d\n", t.ego_offtrack_steps,
              t.opponent_offtrack_steps);
  std::printf("fallbacks: ego %d, opponents %d (failed plans: ego %d, opponents %d)\n",
              t.ego_fallbacks, t.opponent_fallbacks, t.ego_failed_plans, t.opponent_failed_plans);
  if (t.clamped_controls > 0) {
    std::printf("warning: %d applied controls had to be clamped (a planner bug signal)\n",
                t.clamped_controls);
  }
  std::printf(
      "re-run race K alone: the same command with --race K (--race-json FILE, --svg FILE)\n");
}

int run_single_race(const TournamentArgs& args, std::shared_ptr<const solver::Track> track,
                    const std::string& track_label) {
  const char* cmd = "tournament";
  sim::RaceRecord record;
  auto sim = sim::race_simulator(track, args.options, args.race, &record);
  if (!sim) return report(cmd, {sim.error()});
  const sim::SimResult result = sim->run();
  sim::record_outcome(result, args.options.planner.dt, &record);
  std::printf("race %d of seed %llu on %s: ego %s starts %d of %d\n", record.race,
              static_cast<unsigned long long>(args.options.seed), track_label.c_str(),
              solver::to_string(args.options.ego), record.ego + 1, args.options.agents);
  for (std::size_t i = 0; i < record.planners.size(); ++i) {
    const auto& x = record.initial_states[i];
    std::printf("  agent %zu%s %-9s v_max %.2f start s %.3f (x %.3f, y %.3f) finish %s\n", i,
                static_cast<int>(i) == record.ego ? "*" : " ",
                solver::to_string(record.planners[i]), record.v_max[i], record.initial_s[i], x(0),
                x(1), record.finish_time[i] ? std::to_string(*record.finish_time[i]).c_str() : "-");
  }
  std::printf("winner: %s, collision events %zu, steps %d%s\n",
              record.winner ? std::to_string(*record.winner).c_str() : "none",
              record.collisions.size(), record.steps, record.stalled ? " (stalled)" : "");
  int code = kExitOk;
  if (!args.race_json_path.empty()) {
    io::RaceJsonOptions o;
    o.track_label = track_label;
    if (!write_output(cmd, args.race_json_path, io::race_json(*sim, result, o))) {
      code = kExitRuntime;
    }
  }
  if (!args.svg_path.empty()) {
    if (!write_output(cmd, args.svg_path, io::race_svg(*sim, result))) code = kExitRuntime;
  }
  return code;
}

// Every race of the tournament `o` (of its shard): in this process, on one thread (jobs 1) or on
// `jobs` threads, or in `jobs` worker processes (sim::choose_parallelism decides).
int run_all(const std::shared_ptr<const solver::Track>& shared, const sim::TournamentOptions& o,
            const sim::Shard& shard, int jobs, sim::Parallelism how, sim::TournamentResult* out) {
  const char* cmd = "tournament";
  if (how != sim::Parallelism::processes) {
    const int threads = how == sim::Parallelism::threads ? jobs : 1;
    auto run = sim::run_tournament(shared, o, progress_printer(), threads, shard);
    if (!run) return report(cmd, {run.error()});
    *out = std::move(run).value();
    return kExitOk;
  }
  // Processes, not threads: MUMPS (under Debian's Ipopt 3.11) is not thread-safe. The daemon's
  // solver workers (`rapid worker`) run them.
  auto races = server::run_races_in_workers(shared, o, sim::shard_races(o.starts, shard), jobs,
                                            progress_printer());
  if (!races) {
    if (races.error().code == solver::ErrorCode::io_error) {
      std::cerr << "rapid tournament: error: " << races.error().message << "\n";
      return kExitRuntime;
    }
    return report(cmd, {races.error()});
  }
  *out = sim::summarize_tournament(sim::resolved(o), std::move(races).value());
  return kExitOk;
}

// Both tables and, with a baseline, the start-by-start comparison: what a run prints, and what
// a merge of its shards prints.
void print_report(const std::string& label, const sim::TournamentResult& result,
                  const sim::TournamentResult* baseline) {
  print_table(label, result);
  if (!baseline) return;
  std::printf("\nbaseline: the same starts with the ego's planner swapped\n");
  print_table(label, *baseline);
  const sim::StartPairs pairs = sim::pair_starts(result, *baseline);
  const char* ego = solver::to_string(result.options.ego);
  const char* other = solver::to_string(baseline->options.ego);
  std::printf(
      "\nsame starts, who finished first: %s ego and %s ego both %d, only %s %d, only %s %d, "
      "neither %d (of %d)\n",
      ego, other, pairs.both, ego, pairs.ego_only, other, pairs.baseline_only, pairs.neither,
      result.starts);
}

// "K/N" with 0 <= K < N.
std::optional<sim::Shard> parse_shard(const std::string& text) {
  const std::size_t slash = text.find('/');
  if (slash == std::string::npos) return std::nullopt;
  std::vector<int> parts;
  std::string message;
  if (!parse_int_list(text.substr(0, slash), &parts, &message) || parts.size() != 1) {
    return std::nullopt;
  }
  const int index = parts[0];
  parts.clear();
  if (!parse_int_list(text.substr(slash + 1), &parts, &message) || parts.size() != 1) {
    return std::nullopt;
  }
  sim::Shard shard{index, parts[0]};
  if (sim::validate(shard)) return std::nullopt;
  return shard;
}

int run_tournament_command(TournamentArgs args) {
  const char* cmd = "tournament";
  sim::TournamentOptions& o = args.options;
  if (!solver::parse_planner_kind(args.ego, &o.ego)) {
    return usage_error(cmd,
                       "--ego: unknown planner '" + args.ego + "' (known: rapid, reactive, seibr)");
  }
  if (!solver::parse_planner_kind(args.opponent, &o.opponent)) {
    return usage_error(
        cmd, "--opponent: unknown planner '" + args.opponent + "' (known: rapid, reactive, seibr)");
  }
  solver::PlannerKind baseline_kind = o.ego;
  if (!args.baseline_ego.empty()) {
    if (!solver::parse_planner_kind(args.baseline_ego, &baseline_kind)) {
      return usage_error(cmd, "--baseline-ego: unknown planner '" + args.baseline_ego +
                                  "' (known: rapid, reactive, seibr)");
    }
    if (baseline_kind == o.ego) {
      return usage_error(cmd, "--baseline-ego: must differ from --ego ('" + args.ego + "')");
    }
    if (args.race >= 0) return usage_error(cmd, "--baseline-ego and --race: one or the other");
  }
  if (!solver::parse_model_kind(args.model, &o.model)) {
    return usage_error(cmd,
                       "--model: unknown model '" + args.model + "' (known: dubins, quadrotor)");
  }
  if (o.agents != 2 && o.agents != 3) return usage_error(cmd, "--agents must be 2 or 3");
  if (args.vmax_middle != 0 && o.agents != 3) {
    return usage_error(cmd, "--vmax-middle applies to --agents 3 only");
  }
  for (double v : {args.vmax_leader, args.vmax_middle, args.vmax_follower}) {
    if (!std::isfinite(v) || v < 0) {
      return usage_error(cmd, "--vmax-leader/--vmax-middle/--vmax-follower must be positive [m/s]");
    }
  }
  o.v_max_by_position = sim::default_speeds(o.model, o.agents);
  if (args.vmax_leader > 0) o.v_max_by_position.front() = args.vmax_leader;
  if (args.vmax_follower > 0) o.v_max_by_position.back() = args.vmax_follower;
  if (args.vmax_middle > 0) o.v_max_by_position[1] = args.vmax_middle;
  if (args.race < -1) return usage_error(cmd, "--race must be >= 0");
  if (!args.race_json_path.empty() && args.race < 0) {
    return usage_error(cmd, "--race-json needs --race K");
  }
  if (!args.svg_path.empty() && args.race < 0) return usage_error(cmd, "--svg needs --race K");
  if (args.laps < 1) return usage_error(cmd, "--laps must be >= 1");
  sim::Shard shard;
  if (!args.shard.empty()) {
    const auto parsed = parse_shard(args.shard);
    if (!parsed) {
      return usage_error(cmd, "--shard: '" + args.shard + "' is not K/N with 0 <= K < N <= " +
                                  std::to_string(sim::kMaxShards) + " (K counts from 0)");
    }
    shard = *parsed;
    if (args.race >= 0) return usage_error(cmd, "--shard and --race: one or the other");
    if (args.json_path.empty()) {
      return usage_error(cmd, "--shard needs --json FILE (what `rapid tournament merge` reads)");
    }
    if (args.no_races) {
      return usage_error(cmd,
                         "--shard writes the per-race records the merge needs: --no-races "
                         "belongs on `rapid tournament merge`");
    }
  }

  const std::string label =
      args.track.empty() ? (o.agents == 3 ? "narrow" : "hairpin") : args.track;
  auto track = load_track(label, args.laps, args.closed);
  if (!track) return usage_error(cmd, "--track: " + track.error().message);
  if (auto errors = sim::validate(o); !errors.empty()) return report(cmd, errors);

  std::shared_ptr<const solver::Track> shared = std::move(track).value();
  if (args.race >= 0) return run_single_race(args, shared, label);

  if (args.jobs < 1 || args.jobs > 64) return usage_error(cmd, "--jobs must be in [1, 64]");
  // Bad planners (make_planner's Errors) are input errors: find them before any worker starts.
  {
    sim::RaceRecord probe;
    auto sim = sim::race_simulator(shared, o, 0, &probe);
    if (!sim) return report(cmd, {sim.error()});
  }
  const int shard_starts = static_cast<int>(sim::shard_races(o.starts, shard).size());
  const int jobs = std::max(1, std::min(args.jobs, shard_starts));
  // The same starts, opponents and seeds; only the ego's planner swapped.
  sim::TournamentOptions b = o;
  b.ego = baseline_kind;
  std::vector<sim::TournamentOptions> runs = {o};
  if (!args.baseline_ego.empty()) runs.push_back(b);
  // Threads when no planner of either run solves with Ipopt, else worker processes.
  const sim::Parallelism how = args.processes && jobs > 1 ? sim::Parallelism::processes
                                                          : sim::choose_parallelism(runs, jobs);
  sim::TournamentResult result;
  if (int bad = run_all(shared, o, shard, jobs, how, &result); bad != kExitOk) return bad;
  std::optional<sim::TournamentResult> baseline;
  if (!args.baseline_ego.empty()) {
    baseline.emplace();
    if (int bad = run_all(shared, b, shard, jobs, how, &*baseline); bad != kExitOk) return bad;
  }
  print_report(label, result, baseline ? &*baseline : nullptr);
  if (!args.json_path.empty()) {
    io::TournamentJsonOptions j;
    j.include_races = !args.no_races;
    j.jobs = jobs;
    j.parallelism = how;
    if (!args.shard.empty()) j.shard = shard;
    const std::string text = io::tournament_report_json(io::tournament_track(*shared, label),
                                                        result, baseline ? &*baseline : nullptr, j);
    if (!write_output(cmd, args.json_path, text)) return kExitRuntime;
  }
  return kExitOk;
}

int run_merge_command(const MergeArgs& args) {
  const char* cmd = "tournament merge";
  std::vector<io::TournamentShardText> shards;
  for (const std::string& path : args.shards) {
    std::ifstream in(path, std::ios::binary);
    if (!in) return usage_error(cmd, path + ": cannot open");
    std::stringstream text;
    text << in.rdbuf();
    shards.push_back({path, text.str()});
  }
  auto merged = io::merge_tournament_shards(shards);
  if (!merged) return usage_error(cmd, merged.error().message);
  const io::MergedTournament& m = *merged;
  const sim::TournamentResult* baseline = m.baseline ? &*m.baseline : nullptr;
  print_report(m.track.source, m.result, baseline);
  if (!args.json_path.empty()) {
    io::TournamentJsonOptions j;
    j.include_races = !args.no_races;
    nlohmann::json machine = io::machine_json(1, sim::Parallelism::none);
    machine.erase("jobs");
    machine.erase("parallelism");
    machine.update(m.machine);
    j.machine = std::move(machine);
    const std::string text = io::tournament_report_json(m.track, m.result, baseline, j);
    if (!write_output(cmd, args.json_path, text)) return kExitRuntime;
  }
  return kExitOk;
}

}  // namespace

void add_tournament_command(CLI::App& app, int* code) {
  auto args = std::make_shared<TournamentArgs>();
  CLI::App* t = app.add_subcommand(
      "tournament",
      "Many seeded races of an ego planner against opponents from random starts (the paper's "
      "Table I; --model quadrotor: Table III; --agents 3: Table IV)");
  t->add_option("--track", args->track,
                "Built-in track or track file (default: hairpin, or narrow with --agents 3)");
  add_closed_flags(*t, &args->closed);
  t->add_option("--ego", args->ego, "Ego planner: rapid, reactive, seibr")->capture_default_str();
  t->add_option("--baseline-ego", args->baseline_ego,
                "Run every start again with this ego planner (same starts, opponents, seeds): "
                "both tables, the per-start pairs, and a 'baseline' block in the JSON");
  t->add_option("--opponent", args->opponent, "Every other agent's planner")->capture_default_str();
  t->add_option("--model", args->model, "Agent model: dubins or quadrotor")->capture_default_str();
  sim::TournamentOptions& o = args->options;
  t->add_option("--agents", o.agents, "2 (Tables I, III) or 3 (Table IV)")->capture_default_str();
  t->add_option("--starts", o.starts, "Number of races (random starts)")->capture_default_str();
  t->add_option("--seed", o.seed, "Tournament seed; race k draws from (seed, k)")
      ->capture_default_str();
  t->add_option("--jobs", args->jobs,
                "Races run at once: on threads of this process, or in worker processes when a "
                "planner solves with Ipopt (not thread-safe); same result whatever the number")
      ->capture_default_str();
  t->add_flag("--processes", args->processes,
              "With --jobs: worker processes even when threads would do (to compare the two)");
  t->add_option("--vmax-leader", args->vmax_leader,
                "Speed bound of the agent starting in front [m/s] (default: 2.4 Dubins, 1.5 "
                "quadrotor or 3 agents)");
  t->add_option("--vmax-middle", args->vmax_middle,
                "Speed bound of the agent starting 2nd of 3 [m/s] (default 1.65)");
  t->add_option("--vmax-follower", args->vmax_follower,
                "Speed bound of the agent starting last [m/s] (default: 2.5 Dubins, 1.8 quadrotor "
                "or 3 agents)");
  t->add_option("--max-steps", o.max_steps,
                "Steps before a race still running ends as stalled (default per race: the steps "
                "to the finish at half the slowest v_max, at least 600)");
  t->add_option("--laps", args->laps, "Laps to the finish (closed tracks only)")
      ->capture_default_str();
  t->add_option("--start-speed", o.sampling.speed, "Initial speed (Dubins) [m/s]")
      ->capture_default_str();
  add_planner_flags(*t, o.planner);
  add_plant_flags(*t, o.plant);
  t->add_option("--json", args->json_path, "Write the totals and per-race records as JSON");
  t->add_flag("--no-races", args->no_races, "Leave the per-race records out of the JSON");
  t->add_option("--race", args->race, "Re-run race K alone (0-based) and print it");
  t->add_option("--race-json", args->race_json_path,
                "With --race: write that race's full JSON log (as rapid sim --json)");
  t->add_option("--svg", args->svg_path, "With --race: write that race as an SVG picture");
  t->add_option("--shard", args->shard,
                "Run shard K of N (K from 0): the races k with k % N == K, the same starts as in "
                "the whole run; needs --json (the per-race records for `tournament merge`)");

  auto merge = std::make_shared<MergeArgs>();
  CLI::App* m = t->add_subcommand(
      "merge",
      "Combine the --shard K/N JSON files of one tournament into the whole run's result (every "
      "total recomputed from the races; refuses shards that do not fit together)");
  m->add_option("shards", merge->shards, "The shards' JSON files (--shard ... --json FILE)")
      ->required();
  m->add_option("--json", merge->json_path,
                "Write the merged tournament as JSON (the whole run's document)");
  m->add_flag("--no-races", merge->no_races, "Leave the per-race records out of the JSON");
  m->callback([code, merge] { *code = run_merge_command(*merge); });
  t->callback([code, args, m] {
    if (m->parsed()) return;  // `tournament merge`: its own callback ran
    *code = run_tournament_command(*args);
  });
}

}  // namespace rapid::cli
