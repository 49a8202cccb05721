#include "codec.hpp"

#include <sstream>

namespace rapid::client {

std::string Error::to_string() const {
  std::ostringstream out;
  if (status != 0) out << status << ' ';
  out << code;
  if (!message.empty()) out << ": " << message;
  if (!field.empty()) out << " (field " << field << ")";
  return out.str();
}

namespace codec {
namespace {

template <class T>
void put(json& j, const char* key, const std::optional<T>& value) {
  if (value) j[key] = *value;
}

template <class T>
void get(const json& j, const char* key, std::optional<T>* out) {
  if (auto it = j.find(key); it != j.end() && !it->is_null()) *out = it->get<T>();
}

template <class T>
T value_or(const json& j, const char* key, T fallback) {
  auto it = j.find(key);
  return it == j.end() || it->is_null() ? fallback : it->get<T>();
}

std::map<std::string, double> number_map(const json& j) {
  std::map<std::string, double> out;
  if (!j.is_object()) return out;
  for (auto& [k, v] : j.items()) {
    if (v.is_boolean())
      out[k] = v.get<bool>() ? 1.0 : 0.0;
    else if (v.is_number())
      out[k] = v.get<double>();
  }
  return out;
}

std::vector<State> rows(const json& j) {
  std::vector<State> out;
  for (const auto& r : j) out.push_back(r.get<State>());
  return out;
}

TrackSummary track_summary_from(const json& j) {
  return {j.at("name").get<std::string>(), value_or(j, "builtin", false),
          value_or(j, "closed", false), value_or(j, "length", 0.0)};
}

TrackLine line_from(const json& j) {
  TrackLine l;
  l.s = value_or(j, "s", 0.0);
  l.left = j.at("left").get<std::array<double, 2>>();
  l.right = j.at("right").get<std::array<double, 2>>();
  return l;
}

}  // namespace

json to_json(const RaceDefinition& d) {
  json j;
  j["track"] = d.track;
  json agents = json::array();
  for (const auto& a : d.agents) {
    json ja{{"id", a.id}, {"model", a.model}};
    put(ja, "planner", a.planner);
    put(ja, "v_max", a.v_max);
    put(ja, "v_min", a.v_min);
    put(ja, "a_min", a.a_min);
    put(ja, "a_max", a.a_max);
    put(ja, "omega_max", a.omega_max);
    put(ja, "radius", a.radius);
    put(ja, "initial_state", a.initial_state);
    agents.push_back(std::move(ja));
  }
  j["agents"] = std::move(agents);
  json p = json::object();
  const PlannerOptions& o = d.planner;
  put(p, "horizon", o.horizon);
  put(p, "max_iterations", o.max_iterations);
  put(p, "seibr_max_rounds", o.seibr_max_rounds);
  put(p, "dt", o.dt);
  put(p, "d_min", o.d_min);
  put(p, "safety_margin", o.safety_margin);
  put(p, "track_margin", o.track_margin);
  put(p, "alpha_active", o.alpha_active);
  put(p, "alpha_inactive", o.alpha_inactive);
  put(p, "active_threshold_m2", o.active_threshold_m2);
  put(p, "deadline_ms", o.deadline_ms);
  put(p, "tolerance", o.tolerance);
  put(p, "collision_prune_margin", o.collision_prune_margin);
  put(p, "seibr_alpha_s", o.seibr_alpha_s);
  put(p, "seibr_neighbourhood", o.seibr_neighbourhood);
  put(p, "seibr_tolerance", o.seibr_tolerance);
  put(p, "warm_start", o.warm_start);
  put(p, "equilibrium", o.equilibrium);
  put(p, "equilibrium_starts", o.equilibrium_starts);
  if (!p.empty()) j["planner"] = std::move(p);
  json s = json::object();
  put(s, "max_steps", d.simulation.max_steps);
  put(s, "seed", d.simulation.seed);
  put(s, "grid_jitter", d.simulation.grid_jitter);
  if (!s.empty()) j["simulation"] = std::move(s);
  return j;
}

json to_json(const PlanRequest& r) {
  json j{{"stamp", r.stamp}, {"states", r.states}};
  put(j, "ego", r.ego);
  if (r.certify) j["certify"] = true;
  put(j, "deadline_ms", r.deadline_ms);
  return j;
}

json to_json(const SimulateRequest& r) {
  json j{{"action", r.action}};
  put(j, "realtime", r.realtime);
  return j;
}

Health health_from(const json& j) {
  return {j.at("status").get<std::string>(), value_or(j, "workers", 0), value_or(j, "races", 0)};
}

Info info_from(const json& j) {
  Info info;
  info.name = value_or<std::string>(j, "name", "");
  info.version = value_or<std::string>(j, "version", "");
  info.api = value_or<std::string>(j, "api", "");
  for (auto& [name, m] : j.at("models").items()) {
    ModelInfo mi;
    mi.nx = m.at("nx").get<int>();
    mi.nu = m.at("nu").get<int>();
    mi.state = m.at("state").get<std::vector<std::string>>();
    mi.control = m.at("control").get<std::vector<std::string>>();
    if (m.contains("defaults")) mi.defaults = number_map(m["defaults"]);
    info.models[name] = std::move(mi);
  }
  info.planners = j.at("planners").get<std::vector<std::string>>();
  if (j.contains("limits")) info.limits = number_map(j["limits"]);
  if (j.contains("planner_defaults")) info.planner_defaults = number_map(j["planner_defaults"]);
  if (j.contains("simulation_defaults"))
    info.simulation_defaults = number_map(j["simulation_defaults"]);
  return info;
}

std::vector<TrackSummary> tracks_from(const json& j) {
  std::vector<TrackSummary> out;
  for (const auto& t : j.at("tracks")) out.push_back(track_summary_from(t));
  return out;
}

Track track_from(const json& j) {
  Track t;
  t.summary = track_summary_from(j);
  t.start_s = value_or(j, "start_s", 0.0);
  t.finish_s = value_or(j, "finish_s", 0.0);
  t.laps = value_or(j, "laps", 1);
  t.bbox = j.at("bbox").get<std::array<double, 4>>();
  t.s = j.at("s").get<std::vector<double>>();
  t.centerline = j.at("centerline").get<std::vector<std::array<double, 2>>>();
  t.w_left = j.at("w_left").get<std::vector<double>>();
  t.w_right = j.at("w_right").get<std::vector<double>>();
  t.start = line_from(j.at("start"));
  t.finish = line_from(j.at("finish"));
  return t;
}

RaceDefinition definition_from(const json& j) {
  RaceDefinition d;
  d.track = j.at("track").get<std::string>();
  for (const auto& a : j.at("agents")) {
    AgentSpec s;
    s.id = a.at("id").get<std::string>();
    s.model = a.at("model").get<std::string>();
    get(a, "planner", &s.planner);
    get(a, "v_max", &s.v_max);
    get(a, "v_min", &s.v_min);
    get(a, "a_min", &s.a_min);
    get(a, "a_max", &s.a_max);
    get(a, "omega_max", &s.omega_max);
    get(a, "radius", &s.radius);
    get(a, "initial_state", &s.initial_state);
    d.agents.push_back(std::move(s));
  }
  if (auto it = j.find("planner"); it != j.end()) {
    const json& p = *it;
    PlannerOptions& o = d.planner;
    get(p, "horizon", &o.horizon);
    get(p, "max_iterations", &o.max_iterations);
    get(p, "seibr_max_rounds", &o.seibr_max_rounds);
    get(p, "dt", &o.dt);
    get(p, "d_min", &o.d_min);
    get(p, "safety_margin", &o.safety_margin);
    get(p, "track_margin", &o.track_margin);
    get(p, "alpha_active", &o.alpha_active);
    get(p, "alpha_inactive", &o.alpha_inactive);
    get(p, "active_threshold_m2", &o.active_threshold_m2);
    get(p, "deadline_ms", &o.deadline_ms);
    get(p, "tolerance", &o.tolerance);
    get(p, "collision_prune_margin", &o.collision_prune_margin);
    get(p, "seibr_alpha_s", &o.seibr_alpha_s);
    get(p, "seibr_neighbourhood", &o.seibr_neighbourhood);
    get(p, "seibr_tolerance", &o.seibr_tolerance);
    get(p, "warm_start", &o.warm_start);
    get(p, "equilibrium", &o.equilibrium);
    get(p, "equilibrium_starts", &o.equilibrium_starts);
  }
  if (auto it = j.find("simulation"); it != j.end()) {
    get(*it, "max_steps", &d.simulation.max_steps);
    get(*it, "seed", &d.simulation.seed);
    get(*it, "grid_jitter", &d.simulation.grid_jitter);
  }
  return d;
}

RaceSummary race_summary_from(const json& j) {
  RaceSummary s;
  s.race_id = j.at("race_id").get<std::string>();
  s.track = value_or<std::string>(j, "track", "");
  s.agents = value_or(j, "agents", std::vector<std::string>{});
  s.created = value_or<std::int64_t>(j, "created", 0);
  s.plans_served = value_or<std::int64_t>(j, "plans_served", 0);
  s.simulation = value_or<std::string>(j, "simulation", "");
  return s;
}

Race race_from(const json& j) {
  return {race_summary_from(j), definition_from(j.at("definition"))};
}

PlanResponse plan_from(const json& j) {
  PlanResponse r;
  r.stamp = value_or(j, "stamp", 0.0);
  r.ego = j.at("ego").get<std::string>();
  r.planner = value_or<std::string>(j, "planner", "");
  r.status = j.at("status").get<std::string>();
  r.fallback = value_or(j, "fallback", false);
  r.reason = value_or<std::string>(j, "reason", "");
  r.solver = value_or<std::string>(j, "solver", "");
  r.solver_status = value_or<std::string>(j, "solver_status", "");
  r.alpha = value_or(j, "alpha", 0.0);
  r.solve_ms = value_or(j, "solve_ms", 0.0);
  r.iterations = value_or(j, "iterations", 0);
  r.constraint_violation = value_or(j, "constraint_violation", 0.0);
  r.plan_violation = value_or(j, "plan_violation", 0.0);
  if (auto it = j.find("progress"); it != j.end())
    for (auto& [id, p] : it->items())
      r.progress[id] = {value_or(p, "s", 0.0), value_or(p, "lap", 0), value_or(p, "e", 0.0)};
  for (auto& [id, p] : j.at("plans").items())
    r.plans[id] = {rows(p.at("states")),
                   p.contains("controls") ? rows(p["controls"]) : std::vector<State>{}};
  if (auto it = j.find("nash_gap"); it != j.end() && it->is_object()) {
    NashGap g;
    g.max = value_or(*it, "max", 0.0);
    g.certified = value_or(*it, "certified", false);
    if (it->contains("per_agent")) g.per_agent = number_map((*it)["per_agent"]);
    r.nash_gap = std::move(g);
  }
  if (auto it = j.find("equilibrium"); it != j.end() && it->is_object()) {
    EquilibriumChoice e;
    e.chosen = value_or<std::string>(*it, "chosen", "");
    e.kept = value_or(*it, "kept", 0);
    e.selection_ms = value_or(*it, "selection_ms", 0.0);
    r.equilibrium = std::move(e);
  }
  return r;
}

SimulationState simulation_from(const json& j) {
  SimulationState s;
  s.state = j.at("state").get<std::string>();
  s.step = value_or<std::int64_t>(j, "step", 0);
  s.time = value_or(j, "time", 0.0);
  s.realtime = value_or(j, "realtime", false);
  if (auto it = j.find("result"); it != j.end() && !it->is_null()) s.result_json = it->dump();
  return s;
}

Error bad_response(const std::string& what, const std::string& body) {
  Error e;
  e.code = Error::bad_response;
  e.message = what;
  e.body = body;
  return e;
}

Error error_from_json(int status, const json& j, const std::string& body) {
  Error e;
  e.status = status;
  e.body = body;
  auto it = j.find("error");
  if (it == j.end() || !it->is_object()) {
    e.code = Error::bad_response;
    e.message = "an error answer without an error object";
    return e;
  }
  e.code = value_or<std::string>(*it, "code", "");
  e.message = value_or<std::string>(*it, "message", "");
  e.field = value_or<std::string>(*it, "field", "");
  if (auto r = it->find("retry_after_ms"); r != it->end() && r->is_number()) {
    e.retry_after_ms = r->get<double>();
  }
  if (e.code.empty()) e.code = Error::bad_response;
  return e;
}

Error error_from(int status, const std::string& body) {
  json j = json::parse(body, nullptr, false);
  if (j.is_discarded() || !j.is_object()) {
    Error e = bad_response("HTTP " + std::to_string(status) + " without a JSON error", body);
    e.status = status;
    return e;
  }
  return error_from_json(status, j, body);
}

bool parse_object(const std::string& body, json* out, Error* error) {
  *out = json::parse(body, nullptr, false);
  if (out->is_discarded() || !out->is_object()) {
    *error = bad_response("the answer is not a JSON object", body);
    return false;
  }
  return true;
}

}  // namespace codec
}  // namespace rapid::client
