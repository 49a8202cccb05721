#pragma once
// JSON <-> the solver's plain values for races: race definitions, plan requests, plan results,
// tracks. Every reader is strict (unknown fields, wrong types, non-finite numbers, wrong sizes are
// errors naming the field); every writer produces the shapes documented in docs/api.md.
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "config.hpp"
#include "json_in.hpp"
#include "rapid/sim/simulator.hpp"
#include "rapid/solver/planner.hpp"

namespace rapid::server {

struct RaceAgent {
  solver::AgentSpec spec;
  solver::PlannerKind planner = solver::PlannerKind::rapid;
  std::optional<Eigen::VectorXd> initial_state;  // the simulation's start (default: the grid)
};

struct SimSettings {
  // parse_race_def fills it in when the definition has none: default_max_steps() below.
  int max_steps = sim::kMinBudgetSteps;
  std::uint64_t seed = 1;
  double grid_jitter = 0.0;  // [m]
};

struct RaceDef {
  std::string track;
  std::vector<RaceAgent> agents;
  solver::PlannerOptions options;
  SimSettings sim;

  int index_of(const std::string& id) const;  // -1 if unknown
  solver::RaceSetup setup(std::shared_ptr<const solver::Track> track) const;
  std::vector<sim::SimAgent> sim_agents() const;
};

using TrackLookup = std::function<std::shared_ptr<const solver::Track>(const std::string&)>;

// A race definition (POST /api/v1/races). Tracks are looked up by name (404 if unknown).
Expected<RaceDef> parse_race_def(const Json& body, const Limits& limits, const TrackLookup& tracks);
// The simulation's step budget when the definition gives none: sim::default_max_steps from
// the agents' initial states (or the grid), at most limits.max_sim_steps.
int default_max_steps(const RaceDef& def, const solver::Track& track, const Limits& limits);
// The definition with every default filled in: parse_race_def(race_def_json(d)) == d.
Json race_def_json(const RaceDef& def);

struct PlanCall {
  int ego = 0;
  solver::PlanRequest request;
};

// A plan request (POST .../plan, or a WebSocket "plan" message without its type and id keys,
// which the caller removes). States are checked for size and plausibility (docs/api.md).
Expected<PlanCall> parse_plan_request(const Json& body, const RaceDef& race,
                                      const solver::Track& track, const Limits& limits);
// The daemon <-> worker form of a parsed request (trusted: no checks on the way back).
Json plan_call_json(const PlanCall& call);
PlanCall plan_call_from_json(const Json& j, int agents);

// A plan result as the API's answer.
Json plan_result_json(const solver::PlanResult& result, const RaceDef& race, double stamp,
                      solver::PlannerKind planner);
Json trajectory_json(const solver::Trajectory& t);

// GET /api/v1/tracks/{name}.
Json track_json(const solver::Track& track, bool builtin);
Json track_summary_json(const solver::Track& track, bool builtin);

}  // namespace rapid::server
