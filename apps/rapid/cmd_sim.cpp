// `rapid sim`: one closed-loop race, a human summary on stdout, optional JSON and SVG files.
#include <cmath>
#include <cstdio>
#include <iostream>
#include <memory>
#include <string>

#include "common.hpp"
#include "rapid/io/race_log.hpp"

namespace rapid::cli {

namespace {

struct SimArgs {
  RaceFlags race;
  std::string planners = "rapid,reactive";
  std::string vmax;  // empty: the model's default
  std::string json_path;
  std::string svg_path;
  bool no_log = false;
  bool record_plans = false;
};

std::string format_time(const std::optional<double>& t) {
  if (!t) return "-";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3f", *t);
  return buf;
}

void print_summary(const std::string& track_label, const sim::Simulator& sim,
                   const sim::SimResult& r) {
  const solver::Track& track = sim.track();
  std::printf("race on %s (%s, %.1f m to the finish), %zu agents, seed %llu, dt %.3g s\n",
              track_label.c_str(), track.closed() ? "closed" : "open",
              track.finish_s() - track.start_s(), r.agents.size(),
              static_cast<unsigned long long>(sim.sim_options().seed), sim.options().dt);
  if (r.winner) {
    const auto& w = r.agents[*r.winner];
    std::printf("winner: agent %d (%s, %s) in %.3f s\n", *r.winner, w.id.c_str(), w.planner.c_str(),
                *w.finish_time);
  } else {
    std::printf("winner: none\n");
  }
  std::printf("%-5s %-9s %6s %9s %10s %8s %9s  %s\n", "agent", "planner", "v_max", "finish[s]",
              "collisions", "offtrack", "fallbacks", "solve ms mean/median/p90/max");
  for (std::size_t i = 0; i < r.agents.size(); ++i) {
    const auto& a = r.agents[i];
    std::printf("%-5zu %-9s %6.2f %9s %10d %8d %9d  %.2f / %.2f / %.2f / %.2f\n", i,
                a.planner.c_str(), sim.agents()[i].spec.limits.v_max,
                format_time(a.finish_time).c_str(), a.collisions, a.offtrack_steps, a.fallbacks,
                a.solve_ms.mean, a.solve_ms.median, a.solve_ms.p90, a.solve_ms.max);
  }
  std::printf("order:");
  for (int k : r.order) std::printf(" %d", k);
  std::printf("\nsteps %d%s, collision events %zu\n", r.steps,
              r.stalled ? " (stalled: max steps reached with agents still racing)" : "",
              r.collisions.size());
  int failed = 0, clamped = 0;
  for (const auto& a : r.agents) {
    failed += a.failed_plans;
    clamped += a.clamped_controls;
  }
  if (failed > 0) std::printf("warning: %d plan() calls failed (braked instead)\n", failed);
  if (clamped > 0) std::printf("warning: %d applied controls had to be clamped\n", clamped);
}

int run_sim(const SimArgs& args) {
  const char* cmd = "sim";
  std::string message;
  std::vector<solver::PlannerKind> planners;
  if (!parse_planner_list(args.planners, &planners, &message)) {
    return usage_error(cmd, "--planners: " + message);
  }
  std::vector<double> vmax;
  if (!args.vmax.empty()) {
    if (!parse_number_list(args.vmax, &vmax, &message)) {
      return usage_error(cmd, "--vmax: " + message);
    }
    if (vmax.size() != planners.size()) {
      return usage_error(cmd, "--vmax lists " + std::to_string(vmax.size()) +
                                  " speeds but --planners lists " +
                                  std::to_string(planners.size()) + " agents");
    }
  }
  Race race;
  if (int bad = make_race(cmd, args.race, planners, vmax, &race); bad != kExitOk) return bad;

  race.sim.record_plans = args.record_plans;
  auto sim = sim::Simulator::create(race.track, race.agents, race.options, race.sim);
  if (!sim) return report_errors(cmd, {sim.error()});
  const sim::SimResult result = sim->run();

  print_summary(args.race.track, *sim, result);
  int code = kExitOk;
  if (!args.json_path.empty()) {
    io::RaceJsonOptions o;
    o.track_label = args.race.track;
    o.include_log = !args.no_log;
    if (!write_output(cmd, args.json_path, io::race_json(*sim, result, o))) code = kExitRuntime;
  }
  if (!args.svg_path.empty()) {
    if (!write_output(cmd, args.svg_path, io::race_svg(*sim, result))) code = kExitRuntime;
  }
  return code;
}

}  // namespace

void add_sim_command(CLI::App& app, int* code) {
  auto args = std::make_shared<SimArgs>();
  CLI::App* sim = app.add_subcommand(
      "sim", "Simulate one closed-loop race: one planner and one v_max per agent, in grid order");
  sim->add_option("--planners", args->planners,
                  "Comma list, one planner per agent in grid order (agent 0 in front): rapid, "
                  "reactive, seibr")
      ->capture_default_str();
  sim->add_option("--vmax", args->vmax,
                  "Comma list of speed bounds [m/s], one per agent (default: the model's, Dubins "
                  "2.5, quadrotor 1.8)");
  add_race_flags(*sim, args->race, /*track_required=*/true);
  sim->add_option("--max-steps", args->race.sim.max_steps,
                  "Steps before a race still running ends as stalled (default: the steps to the "
                  "finish at half the slowest v_max, at least 600)");
  sim->add_option("--laps", args->race.laps, "Laps to the finish (closed tracks only)")
      ->capture_default_str();
  sim->add_option("--json", args->json_path, "Write the race summary and per-step log as JSON");
  sim->add_option("--svg", args->svg_path, "Write the race as an SVG picture");
  sim->add_flag("--no-log", args->no_log, "Leave the per-step log out of the JSON");
  sim->add_flag("--record-plans", args->record_plans,
                "Keep every agent's planned trajectory in the JSON log (large)");
  sim->callback([code, args] { *code = run_sim(*args); });
}

}  // namespace rapid::cli
