#include "rapid/io/race_log.hpp"

#include <algorithm>
#include <cmath>
#include <memory>
#include <nlohmann/json.hpp>

#include "json_util.hpp"

#include "rapid/io/options_json.hpp"
#include "rapid/io/svg.hpp"

namespace rapid::io {

namespace {

using nlohmann::json;
using sim::SimResult;
using sim::Simulator;

using detail::number_or_null;
using detail::summary_json;
using detail::vector_json;

json trajectory_json(const solver::Trajectory& t) {
  json states = json::array(), controls = json::array();
  for (const auto& x : t.states) states.push_back(vector_json(x));
  for (const auto& u : t.controls) controls.push_back(vector_json(u));
  return json{{"states", states}, {"controls", controls}};
}

json track_json(const solver::Track& track, const std::string& label) {
  return json{{"name", track.name()},       {"source", label.empty() ? track.name() : label},
              {"closed", track.closed()},   {"length", track.length()},
              {"start_s", track.start_s()}, {"finish_s", track.finish_s()},
              {"laps", track.laps()}};
}

json grid_json(const sim::SimOptions& s) {
  const sim::GridOptions& g = s.grid;
  return json{{"explicit_states", s.initial_states.has_value()},
              {"gap", g.gap},
              {"lateral", g.lateral},
              {"speed", g.speed},
              {"front_s", g.front_s ? json(*g.front_s) : json(nullptr)},
              {"jitter", g.jitter}};
}

json step_json(int index, const sim::SimStep& step) {
  json states = json::array(), controls = json::array(), solve_ms = json::array(),
       status = json::array(), iterations = json::array();
  for (const auto& x : step.states) states.push_back(vector_json(x));
  for (const auto& u : step.controls) controls.push_back(u ? vector_json(*u) : json(nullptr));
  for (double ms : step.solve_ms) solve_ms.push_back(number_or_null(ms));
  for (const auto& s : step.plan_status) status.push_back(s);
  for (int it : step.iterations) iterations.push_back(it >= 0 ? json(it) : json(nullptr));
  json out{{"step", index},           {"time", step.time},    {"states", states},
           {"controls", controls},    {"solve_ms", solve_ms}, {"status", status},
           {"iterations", iterations}};
  bool any_plan = false;
  json plans = json::array();
  for (const auto& p : step.ego_plans) {
    any_plan = any_plan || p.has_value();
    plans.push_back(p ? trajectory_json(*p) : json(nullptr));
  }
  if (any_plan) out["plans"] = plans;
  if (!step.observed.empty()) {  // the realistic plant: what the planners saw
    json observed = json::array();
    for (const auto& x : step.observed) observed.push_back(vector_json(x));
    out["observed"] = observed;
  }
  return out;
}

// Simulator and SimSession describe their race with the same accessors.
template <typename Race>
std::string race_json_of(const Race& sim, const SimResult& result, const RaceJsonOptions& options) {
  const int n = static_cast<int>(result.agents.size());
  json agents = json::array(), finished = json::array(), finish_time = json::array(),
       offtrack = json::array(), fallbacks = json::array(), solve_ms = json::array(),
       progress = json::array();
  for (int i = 0; i < n; ++i) {
    const sim::AgentReport& r = result.agents[i];
    const solver::AgentSpec& spec = sim.agents()[i].spec;
    const json ft = r.finish_time ? json(*r.finish_time) : json(nullptr);
    agents.push_back(json{{"index", i},
                          {"id", r.id},
                          {"planner", r.planner},
                          {"model", solver::to_string(spec.model)},
                          {"v_max", spec.limits.v_max},
                          {"radius", spec.limits.radius},
                          {"initial_state", vector_json(sim.initial_states()[i])},
                          {"finished", r.finished},
                          {"finish_time", ft},
                          {"collisions", r.collisions},
                          {"collided_with", r.collided_with},
                          {"offtrack_steps", r.offtrack_steps},
                          {"fallbacks", r.fallbacks},
                          {"failed_plans", r.failed_plans},
                          {"clamped_controls", r.clamped_controls},
                          {"solve_ms", summary_json(r.solve_ms)},
                          {"final_progress", r.final_progress}});
    finished.push_back(r.finished);
    finish_time.push_back(ft);
    offtrack.push_back(r.offtrack_steps);
    fallbacks.push_back(r.fallbacks);
    solve_ms.push_back(summary_json(r.solve_ms));
    progress.push_back(r.final_progress);
  }
  json events = json::array();
  for (const auto& c : result.collisions) {
    events.push_back(json{{"step", c.step},
                          {"time", c.time},
                          {"a", c.a},
                          {"b", c.b},
                          {"distance", c.distance},
                          {"x", c.where.x()},
                          {"y", c.where.y()}});
  }

  json out{{"schema", kRaceLogSchema},
           {"track", track_json(sim.track(), options.track_label)},
           {"seed", sim.sim_options().seed},
           {"max_steps", sim.sim_options().max_steps.value_or(0)},
           {"options", planner_options_json(sim.options())},
           {"grid", grid_json(sim.sim_options())},
           {"plant", plant_options_json(sim.sim_options().plant)},
           {"agents", agents},
           {"winner", result.winner ? json(*result.winner) : json(nullptr)},
           {"order", result.order},
           {"finished", finished},
           {"finish_time", finish_time},
           {"collisions", static_cast<int>(result.collisions.size())},
           {"collision_events", events},
           {"offtrack_steps", offtrack},
           {"fallbacks", fallbacks},
           {"solve_ms", solve_ms},
           {"final_progress", progress},
           {"steps", result.steps},
           {"stalled", result.stalled}};
  if (options.include_log) {
    json log = json::array();
    for (std::size_t k = 0; k < result.log.size(); ++k) {
      log.push_back(step_json(static_cast<int>(k), result.log[k]));
    }
    out["log"] = std::move(log);
  }
  return out.dump(options.indent) + "\n";
}

}  // namespace

std::string race_json(const Simulator& sim, const SimResult& result,
                      const RaceJsonOptions& options) {
  return race_json_of(sim, result, options);
}

std::string race_json(const sim::SimSession& session, const SimResult& result,
                      const RaceJsonOptions& options) {
  return race_json_of(session, result, options);
}

std::string race_svg(const Simulator& sim, const SimResult& result) {
  SvgScene scene;
  scene.track = std::make_shared<const solver::Track>(sim.track());
  const int every = std::max(1, static_cast<int>(std::lround(1.0 / sim.options().dt)));
  for (std::size_t i = 0; i < result.agents.size(); ++i) {
    SvgAgentPath path;
    path.label =
        std::to_string(i) + ": " + result.agents[i].id + " (" + result.agents[i].planner + ")";
    for (const auto& step : result.log) path.points.push_back(step.states[i].head<2>());
    path.marker_every = every;
    scene.agents.push_back(std::move(path));
  }
  for (const auto& c : result.collisions) scene.collisions.push_back(c.where);
  scene.title = sim.track().name() + ", seed " + std::to_string(sim.sim_options().seed) +
                ", winner " +
                (result.winner ? std::to_string(*result.winner) : std::string("none")) + ", " +
                std::to_string(result.collisions.size()) + " collision events";
  return render_svg(scene);
}

std::string track_svg(const solver::Track& track) {
  SvgScene scene;
  scene.track = std::make_shared<const solver::Track>(track);
  return render_svg(scene);
}

}  // namespace rapid::io
