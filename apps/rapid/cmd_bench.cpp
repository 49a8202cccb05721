// `rapid bench`: the paper's Table II protocol. For each agent count N and each ego planner, one
// closed-loop race of exactly --steps steps on a closed track: the ego (grid slot N / 2, the middle
// of the grid, so that it has opponents ahead and behind) runs the ego planner, every other agent
// reactive MPC. The track gets enough laps that nobody finishes. Reported: the ego's per-step solve
// time, its median iterations, its fallbacks, and the race's collision events.
//
// --solver a,b,...: the first solver drives the closed loop (every agent's planner runs it); each
// of the others solves every one of the ego's problems again, right after the first and from the
// same start (solver_comparison.hpp), so the per-solve figures of all of them are on the same
// problems under the same load.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "common.hpp"
#include "rapid/solver/solver_comparison.hpp"

namespace rapid::cli {

namespace {

using nlohmann::json;

struct BenchArgs {
  RaceFlags race;
  std::string agents = "2,5,10";
  std::string ego = "rapid";
  std::string solvers = solver::to_string(solver::PlannerOptions{}.solver);
  int steps = 200;
  double vmax = 0;  // 0: the model's default
  std::string json_path;
};

// One solver's figures over the ego's solves of one race (the same problems for every solver).
struct SolverEntry {
  std::string solver;
  bool closed_loop = false;  // drove the race (else: re-solved the same problems)
  sim::Summary solve_ms;     // per solve
  sim::Summary iterations;
  double per_iteration_ms = 0;  // median over solves of wall / iterations
  int solves = 0, converged = 0;
  // Both converged and the objectives agree to 1e-6 (1 + |f|) with the closed loop's solver.
  int same_objective = 0, both_converged = 0;
};

struct BenchEntry {
  std::string ego;
  int agents = 0;
  int ego_slot = 0;
  int steps = 0;
  sim::Summary solve_ms;
  double iterations_median = 0;
  int fallbacks = 0;
  int failed_plans = 0;
  int collisions = 0;      // every collision event of the race
  int ego_collisions = 0;  // the events the ego took part in
  int offtrack_steps = 0;  // of the ego
  bool anyone_finished = false;
  std::vector<SolverEntry> solvers;
};

json summary_json(const sim::Summary& s) {
  return json{{"count", s.count}, {"mean", s.mean}, {"std", s.std}, {"median", s.median},
              {"p90", s.p90},     {"p99", s.p99},   {"max", s.max}, {"min", s.min}};
}

std::vector<SolverEntry> solver_entries(const std::vector<solver::SolverKind>& kinds,
                                        const solver::SolverComparison& c) {
  std::vector<SolverEntry> out;
  for (std::size_t k = 0; k < kinds.size(); ++k) {
    SolverEntry e;
    e.solver = solver::to_string(kinds[k]);
    e.closed_loop = k == 0;
    std::vector<double> ms, its, per_it;
    for (const auto& s : c.solves) {
      if (k >= s.by_solver.size()) continue;
      const solver::SolveFigures& f = s.by_solver[k];
      const solver::SolveFigures& first = s.by_solver[0];
      ms.push_back(f.wall_ms);
      its.push_back(f.iterations);
      if (f.iterations > 0) per_it.push_back(f.wall_ms / f.iterations);
      ++e.solves;
      e.converged += f.ok;
      if (f.ok && first.ok) {
        ++e.both_converged;
        e.same_objective +=
            std::abs(f.objective - first.objective) <= 1e-6 * (1 + std::abs(first.objective));
      }
    }
    e.solve_ms = sim::summarize(ms);
    e.iterations = sim::summarize(its);
    e.per_iteration_ms = sim::summarize(per_it).median;
    out.push_back(e);
  }
  return out;
}

json solvers_json(const std::vector<SolverEntry>& entries) {
  json out = json::array();
  for (const SolverEntry& e : entries) {
    out.push_back(json{{"solver", e.solver},
                       {"closed_loop", e.closed_loop},
                       {"solves", e.solves},
                       {"converged", e.converged},
                       {"solve_ms", summary_json(e.solve_ms)},
                       {"iterations", summary_json(e.iterations)},
                       {"per_iteration_ms", e.per_iteration_ms},
                       {"both_converged", e.both_converged},
                       {"same_objective", e.same_objective}});
  }
  return out;
}

int run_one(const BenchArgs& args, int n, solver::PlannerKind ego_kind,
            const std::vector<solver::SolverKind>& solvers, BenchEntry* out) {
  const char* cmd = "bench";
  const int slot = n / 2;
  std::vector<solver::PlannerKind> planners(n, solver::PlannerKind::reactive);
  planners[slot] = ego_kind;
  std::vector<double> vmax;
  if (args.vmax > 0) vmax.assign(n, args.vmax);

  // First build with one lap to learn the track and the speeds, then with enough laps.
  RaceFlags flags = args.race;
  flags.sim.max_steps = args.steps;
  flags.options.solver = solvers.front();
  Race race;
  if (int bad = make_race(cmd, flags, planners, vmax, &race); bad != kExitOk) return bad;
  if (!race.track->closed()) {
    return usage_error(
        cmd, "--track: the benchmark needs a closed track; '" + flags.track + "' is open");
  }
  double v_top = 0;
  for (const auto& a : race.agents) v_top = std::max(v_top, a.spec.limits.v_max);
  const double distance = args.steps * flags.options.dt * v_top + n * flags.sim.grid.gap + 1.0;
  flags.laps = static_cast<int>(std::ceil(distance / race.track->length())) + 1;
  if (int bad = make_race(cmd, flags, planners, vmax, &race); bad != kExitOk) return bad;

  // Every solve of the ego's planner is recorded (and re-solved by the other solvers).
  auto comparison = std::make_shared<solver::SolverComparison>();
  const std::vector<solver::SolverKind> others(solvers.begin() + 1, solvers.end());
  auto factory = [&](solver::PlannerKind kind, const solver::RaceSetup& setup,
                     int ego) -> solver::Result<std::unique_ptr<solver::Planner>> {
    solver::RaceSetup s = setup;
    if (ego == slot)
      s.solve_observer = solver::make_solver_comparison(solvers[0], others, comparison);
    return solver::make_planner(kind, s, ego);
  };
  auto sim = sim::Simulator::create(race.track, race.agents, race.options, race.sim, factory);
  if (!sim) return report_errors(cmd, {sim.error()});
  const sim::SimResult r = sim->run();

  const sim::AgentReport& ego = r.agents[slot];
  std::vector<double> iterations;
  for (const auto& step : r.log) {
    if (slot < static_cast<int>(step.iterations.size()) && step.iterations[slot] >= 0) {
      iterations.push_back(step.iterations[slot]);
    }
  }
  out->ego = solver::to_string(ego_kind);
  out->agents = n;
  out->ego_slot = slot;
  out->steps = r.steps;
  out->solve_ms = ego.solve_ms;
  out->iterations_median = sim::summarize(iterations).median;
  out->fallbacks = ego.fallbacks;
  out->failed_plans = ego.failed_plans;
  out->collisions = static_cast<int>(r.collisions.size());
  out->ego_collisions = ego.collisions;
  out->offtrack_steps = ego.offtrack_steps;
  out->anyone_finished = false;
  for (const auto& a : r.agents) out->anyone_finished = out->anyone_finished || a.finished;
  out->solvers = solver_entries(solvers, *comparison);
  return kExitOk;
}

int run_bench(const BenchArgs& args) {
  const char* cmd = "bench";
  std::string message;
  std::vector<int> counts;
  if (!parse_int_list(args.agents, &counts, &message)) {
    return usage_error(cmd, "--agents: " + message);
  }
  for (int n : counts) {
    if (n < 1 || n > 50) return usage_error(cmd, "--agents: counts must be in [1, 50]");
  }
  std::vector<solver::PlannerKind> egos;
  if (!parse_planner_list(args.ego, &egos, &message)) return usage_error(cmd, "--ego: " + message);
  std::vector<solver::SolverKind> solvers;
  for (const std::string& item : split_list(args.solvers)) {
    solver::SolverKind kind;
    if (!solver::parse_solver_kind(item, &kind)) {
      return usage_error(cmd, "--solver: unknown solver '" + item +
                                  "' (known: " + solver::solver_kind_names() + ")");
    }
    if (std::find(solvers.begin(), solvers.end(), kind) != solvers.end()) {
      return usage_error(cmd, "--solver: '" + item + "' given twice");
    }
    solvers.push_back(kind);
  }
  if (solvers.empty()) return usage_error(cmd, "--solver: at least one solver is needed");
  if (args.steps < 1) return usage_error(cmd, "--steps must be >= 1");
  if (!std::isfinite(args.vmax) || args.vmax < 0) {
    return usage_error(cmd, "--vmax must be a positive speed [m/s] (0: model default)");
  }

  const double load_start = load_average();
  std::vector<BenchEntry> entries;
  std::printf("%-9s %6s %5s %6s %9s %9s %9s %9s %9s %6s %9s %10s\n", "ego", "agents", "slot",
              "steps", "mean[ms]", "std", "median", "p90", "max", "iters", "fallbacks",
              "collisions");
  for (int n : counts) {
    for (solver::PlannerKind ego : egos) {
      BenchEntry e;
      if (int bad = run_one(args, n, ego, solvers, &e); bad != kExitOk) return bad;
      std::printf("%-9s %6d %5d %6d %9.2f %9.2f %9.2f %9.2f %9.2f %6.1f %9d %10d\n", e.ego.c_str(),
                  e.agents, e.ego_slot, e.steps, e.solve_ms.mean, e.solve_ms.std, e.solve_ms.median,
                  e.solve_ms.p90, e.solve_ms.max, e.iterations_median, e.fallbacks, e.collisions);
      for (const SolverEntry& se : e.solvers) {
        std::printf(
            "  %-6s %-12s %5d solves: per solve [ms] median %.3f p90 %.3f p99 %.3f max %.3f; "
            "iterations median %.0f p90 %.0f; per iteration %.1f us; converged %d",
            se.solver.c_str(), se.closed_loop ? "(closed loop)" : "(same ones)", se.solves,
            se.solve_ms.median, se.solve_ms.p90, se.solve_ms.p99, se.solve_ms.max,
            se.iterations.median, se.iterations.p90, 1000 * se.per_iteration_ms, se.converged);
        if (!se.closed_loop) {
          std::printf("; same objective %d of %d", se.same_objective, se.both_converged);
        }
        std::printf("\n");
      }
      std::fflush(stdout);
      if (e.anyone_finished) {
        std::fprintf(stderr, "rapid bench: warning: an agent finished before %d steps\n",
                     args.steps);
      }
      entries.push_back(e);
    }
  }

  json ratios = json::array(), solver_ratios = json::array();
  if (egos.size() > 1) {
    std::printf("ratio of median solve times against %s:\n", solver::to_string(egos.front()));
    for (int n : counts) {
      const BenchEntry* base = nullptr;
      for (const auto& e : entries) {
        if (e.agents == n && e.ego == solver::to_string(egos.front())) base = &e;
      }
      for (const auto& e : entries) {
        if (e.agents != n || base == nullptr || &e == base) continue;
        const double ratio =
            base->solve_ms.median > 0 ? e.solve_ms.median / base->solve_ms.median : 0.0;
        std::printf("  N = %2d: %s / %s = %.2f\n", n, e.ego.c_str(), base->ego.c_str(), ratio);
        ratios.push_back(
            json{{"agents", n}, {"ego", e.ego}, {"baseline", base->ego}, {"median_ratio", ratio}});
      }
    }
  }

  if (solvers.size() > 1) {
    std::printf("ratio of median per-solve times against %s (same problems):\n",
                solver::to_string(solvers.front()));
    for (const auto& e : entries) {
      for (std::size_t k = 1; k < e.solvers.size(); ++k) {
        const double base = e.solvers[0].solve_ms.median;
        const double ratio = base > 0 ? e.solvers[k].solve_ms.median / base : 0.0;
        std::printf("  %s N = %2d: %s / %s = %.3f\n", e.ego.c_str(), e.agents,
                    e.solvers[k].solver.c_str(), e.solvers[0].solver.c_str(), ratio);
        solver_ratios.push_back(json{{"ego", e.ego},
                                     {"agents", e.agents},
                                     {"solver", e.solvers[k].solver},
                                     {"baseline", e.solvers[0].solver},
                                     {"median_ratio", ratio}});
      }
    }
  }

  if (!args.json_path.empty()) {
    json results = json::array();
    for (const auto& e : entries) {
      results.push_back(json{{"ego", e.ego},
                             {"agents", e.agents},
                             {"ego_slot", e.ego_slot},
                             {"steps", e.steps},
                             {"solve_ms", summary_json(e.solve_ms)},
                             {"iterations", e.iterations_median},
                             {"fallbacks", e.fallbacks},
                             {"failed_plans", e.failed_plans},
                             {"collisions", e.collisions},
                             {"ego_collisions", e.ego_collisions},
                             {"offtrack_steps", e.offtrack_steps},
                             {"solvers", solvers_json(e.solvers)}});
    }
    const solver::PlannerOptions& o = args.race.options;
    json doc{{"schema", "rapid.bench/1"},
             {"track", args.race.track},
             {"model", args.race.model},
             {"steps", args.steps},
             {"seed", args.race.sim.seed},
             {"options",
              {{"horizon", o.horizon},
               {"dt", o.dt},
               {"d_min", o.d_min},
               {"max_iterations", o.max_iterations},
               {"solvers", split_list(args.solvers)}}},
             {"results", results},
             {"median_ratios", ratios},
             {"solver_median_ratios", solver_ratios},
             {"machine",
              {{"nproc", hardware_threads()},
               {"load_start", load_start},
               {"load_end", load_average()},
               {"compiler", compiler_description()},
#ifdef NDEBUG
               {"build", "release"}
#else
               {"build", "debug"}
#endif
              }}};
    if (!write_output(cmd, args.json_path, doc.dump(2) + "\n")) return kExitRuntime;
  }
  return kExitOk;
}

}  // namespace

void add_bench_command(CLI::App& app, int* code) {
  auto args = std::make_shared<BenchArgs>();
  args->race.track = "oval";
  CLI::App* bench = app.add_subcommand(
      "bench",
      "Solve-time benchmark (the paper's Table II): per agent count, one ego planner in the middle "
      "of the grid against reactive MPC");
  bench->add_option("--agents", args->agents, "Comma list of agent counts")->capture_default_str();
  bench
      ->add_option("--ego", args->ego,
                   "Comma list of ego planners (rapid, reactive, seibr); ratios of medians are "
                   "against the first")
      ->capture_default_str();
  bench
      ->add_option("--solver", args->solvers,
                   "Comma list of solvers (" + solver::solver_kind_names() +
                       "): the first drives the closed loop, the others solve each of the ego's "
                       "problems again from the same start, interleaved")
      ->capture_default_str();
  bench->add_option("--steps", args->steps, "Closed-loop steps per race")->capture_default_str();
  bench->add_option("--vmax", args->vmax,
                    "Speed bound of every agent [m/s] (default: the model's)");
  bench->add_option("--json", args->json_path, "Write the results as JSON");
  add_race_flags(*bench, args->race, /*track_required=*/false, /*solver_flag=*/false);
  bench->callback([code, args] { *code = run_bench(*args); });
}

}  // namespace rapid::cli
