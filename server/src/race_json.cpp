#include "race_json.hpp"

#include <cmath>
#include <set>

#include "rapid/io/options_json.hpp"
#include "rapid/solver/dynamics.hpp"

namespace rapid::server {

namespace {

constexpr double kPi = 3.14159265358979323846;

ApiError first_error(const std::vector<solver::Error>& errors) {
  return from_solver(errors.front());
}

// Reading is rapid_io's (the one reader of planner options, also the tournament workers'); the
// daemon adds its limits and the options' own validation.
std::optional<ApiError> read_planner_options(const Json& planner, const Limits& limits,
                                             solver::PlannerOptions* o) {
  if (auto e = io::read_planner_options(planner, "planner", o)) {
    switch (e->fault) {
      case io::JsonFault::invalid_type:
        return api_error(400, "invalid_type", e->message, e->field);
      case io::JsonFault::unknown_field:
        return api_error(400, "unknown_field", e->message, e->field);
      case io::JsonFault::not_finite:
        return api_error(400, "not_finite", e->message, e->field);
      case io::JsonFault::out_of_range:
        break;
    }
    return api_error(422, "out_of_range", e->message, e->field);
  }
  if (o->horizon < 1 || o->horizon > limits.max_horizon) {
    return api_error(422, "out_of_range",
                     "horizon must be in [1, " + std::to_string(limits.max_horizon) + "]",
                     "planner.horizon");
  }
  if (o->dt < limits.min_dt || o->dt > limits.max_dt) {
    return api_error(422, "out_of_range", "dt outside the daemon's limits [min_dt, max_dt]",
                     "planner.dt");
  }
  if (o->max_iterations > 10000) {
    return api_error(422, "out_of_range", "max_iterations above 10000", "planner.max_iterations");
  }
  if (auto errors = o->validate(); !errors.empty()) {
    ApiError e = first_error(errors);
    e.status = 422;
    e.code = "out_of_range";
    e.field = "planner." + errors.front().field;
    return e;
  }
  return std::nullopt;
}

}  // namespace

int RaceDef::index_of(const std::string& id) const {
  for (std::size_t k = 0; k < agents.size(); ++k) {
    if (agents[k].spec.id == id) return static_cast<int>(k);
  }
  return -1;
}

solver::RaceSetup RaceDef::setup(std::shared_ptr<const solver::Track> t) const {
  solver::RaceSetup s;
  s.track = std::move(t);
  for (const auto& a : agents) s.agents.push_back(a.spec);
  s.options = options;
  return s;
}

std::vector<sim::SimAgent> RaceDef::sim_agents() const {
  std::vector<sim::SimAgent> out;
  for (const auto& a : agents) out.push_back(sim::SimAgent{a.spec, a.planner});
  return out;
}

Expected<RaceDef> parse_race_def(const Json& body, const Limits& limits,
                                 const TrackLookup& tracks) {
  RaceDef def;
  ObjectReader top(body, "");
  const auto track_name = top.string("track", true);
  const Json* agents = top.array("agents", true);
  const Json* planner = top.object("planner");
  const Json* sim = top.object("simulation");
  top.finish();
  if (!top.ok()) return top.error();
  if (!is_plain_identifier(*track_name)) {
    return api_error(400, "invalid_name", "track names are [A-Za-z0-9_-]{1,64}", "track");
  }
  const auto track = tracks(*track_name);
  if (!track) return api_error(404, "not_found", "no track named '" + *track_name + "'", "track");
  def.track = *track_name;

  if (planner) {
    if (auto e = read_planner_options(*planner, limits, &def.options)) return *e;
  }
  bool steps_given = false;
  if (sim) {
    ObjectReader r(*sim, "simulation");
    if (auto v = r.integer("max_steps")) {
      def.sim.max_steps = *v;
      steps_given = true;
    }
    if (auto v = r.integer("seed")) {
      if (*v < 0) r.fail(api_error(422, "out_of_range", "seed >= 0", r.field("seed")));
      def.sim.seed = static_cast<std::uint64_t>(*v);
    }
    if (auto v = r.number("grid_jitter")) def.sim.grid_jitter = *v;
    r.finish();
    if (!r.ok()) return r.error();
    if (def.sim.max_steps < 1 || def.sim.max_steps > limits.max_sim_steps) {
      return api_error(422, "out_of_range",
                       "max_steps must be in [1, " + std::to_string(limits.max_sim_steps) + "]",
                       "simulation.max_steps");
    }
    if (def.sim.grid_jitter < 0 || def.sim.grid_jitter > 1.0) {
      return api_error(422, "out_of_range", "grid_jitter in [0, 1] m", "simulation.grid_jitter");
    }
  }

  if (agents->empty()) return api_error(422, "out_of_range", "a race needs agents", "agents");
  if (static_cast<int>(agents->size()) > limits.max_agents) {
    return api_error(422, "out_of_range",
                     "at most " + std::to_string(limits.max_agents) + " agents", "agents");
  }
  std::set<std::string> ids;
  int with_initial = 0;
  for (std::size_t k = 0; k < agents->size(); ++k) {
    const std::string path = "agents[" + std::to_string(k) + "]";
    ObjectReader r((*agents)[k], path);
    RaceAgent agent;
    const auto id = r.string("id", true);
    const auto model = r.string("model", true);
    const auto planner_kind = r.string("planner");
    const auto v_max = r.number("v_max");
    const auto v_min = r.number("v_min");
    const auto a_min = r.number("a_min");
    const auto a_max = r.number("a_max");
    const auto omega_max = r.number("omega_max");
    const auto radius = r.number("radius");
    const auto initial = r.vector("initial_state");
    r.finish();
    if (!r.ok()) return r.error();
    if (!is_plain_identifier(*id)) {
      return api_error(400, "invalid_name", "agent ids are [A-Za-z0-9_-]{1,64}", path + ".id");
    }
    if (!ids.insert(*id).second) {
      return api_error(400, "duplicate_agent", "agent id '" + *id + "' given twice", path + ".id");
    }
    agent.spec.id = *id;
    if (!solver::parse_model_kind(*model, &agent.spec.model)) {
      return api_error(422, "out_of_range", "unknown model '" + *model + "' (dubins, quadrotor)",
                       path + ".model");
    }
    if (planner_kind && !solver::parse_planner_kind(*planner_kind, &agent.planner)) {
      return api_error(422, "out_of_range",
                       "unknown planner '" + *planner_kind + "' (rapid, reactive, seibr)",
                       path + ".planner");
    }
    agent.spec.limits = solver::default_limits(agent.spec.model);
    auto& l = agent.spec.limits;
    if (v_max) l.v_max = *v_max;
    if (v_min) l.v_min = *v_min;
    if (a_min) l.a_min = *a_min;
    if (a_max) l.a_max = *a_max;
    if (omega_max) l.omega_max = *omega_max;
    if (radius) l.radius = *radius;
    if (l.v_max > limits.max_speed) {
      return api_error(422, "out_of_range", "v_max above the daemon's max_speed", path + ".v_max");
    }
    if (auto errors = solver::validate(agent.spec, path + "."); !errors.empty()) {
      ApiError e = from_solver(errors.front());
      e.status = 422;
      e.code = "out_of_range";
      return e;
    }
    if (initial) {
      const int nx = solver::make_dynamics(agent.spec.model)->nx();
      if (initial->size() != nx) {
        return api_error(400, "wrong_size",
                         "a " + std::string(solver::to_string(agent.spec.model)) + " state has " +
                             std::to_string(nx) + " entries",
                         path + ".initial_state");
      }
      agent.initial_state = *initial;
      ++with_initial;
    }
    def.agents.push_back(std::move(agent));
  }
  if (with_initial != 0 && with_initial != static_cast<int>(def.agents.size())) {
    return api_error(422, "out_of_range", "give every agent an initial_state, or none",
                     "agents[].initial_state");
  }
  if (auto errors = def.setup(track).validate(); !errors.empty()) {
    ApiError e = from_solver(errors.front());
    if (e.status == 400) {
      e.status = 422;
      e.code = "out_of_range";
    }
    return e;
  }
  if (!steps_given) def.sim.max_steps = default_max_steps(def, *track, limits);
  return def;
}

int default_max_steps(const RaceDef& def, const solver::Track& track, const Limits& limits) {
  std::vector<solver::AgentSpec> specs;
  std::vector<Eigen::VectorXd> x0;
  for (const auto& a : def.agents) {
    specs.push_back(a.spec);
    if (a.initial_state) x0.push_back(*a.initial_state);
  }
  if (x0.size() != specs.size()) {  // the grid, as the simulation places it
    sim::GridOptions grid;
    grid.jitter = def.sim.grid_jitter;
    x0 = sim::grid_states(track, specs, grid, def.sim.seed);
  }
  return std::min(sim::default_max_steps(track, specs, x0, def.options.dt), limits.max_sim_steps);
}

Json race_def_json(const RaceDef& def) {
  Json agents = Json::array();
  for (const auto& a : def.agents) {
    const auto& l = a.spec.limits;
    Json j = {{"id", a.spec.id},
              {"model", solver::to_string(a.spec.model)},
              {"planner", solver::to_string(a.planner)},
              {"v_max", l.v_max},
              {"v_min", l.v_min},
              {"a_min", l.a_min},
              {"a_max", l.a_max},
              {"omega_max", l.omega_max},
              {"radius", l.radius}};
    if (a.initial_state) j["initial_state"] = vector_json(*a.initial_state);
    agents.push_back(std::move(j));
  }
  return Json{{"track", def.track},
              {"agents", std::move(agents)},
              {"planner", io::planner_options_json(def.options)},
              {"simulation",
               {{"max_steps", def.sim.max_steps},
                {"seed", def.sim.seed},
                {"grid_jitter", def.sim.grid_jitter}}}};
}

Expected<PlanCall> parse_plan_request(const Json& body, const RaceDef& race,
                                      const solver::Track& track, const Limits& limits) {
  PlanCall call;
  ObjectReader r(body, "");
  const auto stamp = r.number("stamp");
  const Json* states = r.object("states", true);
  const auto ego = r.string("ego");
  const auto certify = r.boolean("certify");
  const auto deadline = r.number("deadline_ms");
  const auto max_iterations = r.integer("max_iterations");
  r.finish();
  if (!r.ok()) return r.error();
  call.request.stamp = stamp.value_or(0.0);
  call.request.certify = certify.value_or(false);
  if (deadline) {
    if (*deadline < 0) return api_error(422, "out_of_range", "deadline_ms >= 0", "deadline_ms");
    call.request.deadline_ms = *deadline;
  }
  if (max_iterations) {
    if (*max_iterations < 1 || *max_iterations > 10000) {
      return api_error(422, "out_of_range", "max_iterations in [1, 10000]", "max_iterations");
    }
    call.request.max_iterations = *max_iterations;
  }
  call.ego = 0;
  if (ego) {
    call.ego = race.index_of(*ego);
    if (call.ego < 0) return api_error(400, "unknown_agent", "no agent '" + *ego + "'", "ego");
  }
  call.request.states.assign(race.agents.size(), std::nullopt);
  const solver::BoundingBox box = track.bounds();
  const double m = limits.state_margin_m;
  for (auto it = states->begin(); it != states->end(); ++it) {
    const std::string path = "states." + it.key();
    const int k = race.index_of(it.key());
    if (k < 0) return api_error(400, "unknown_agent", "no agent '" + it.key() + "'", path);
    auto x = read_vector(*it, path);
    if (!x) return x.error();
    const auto& spec = race.agents[static_cast<std::size_t>(k)].spec;
    const int nx = solver::make_dynamics(spec.model)->nx();
    if (x->size() != nx) {
      return api_error(400, "wrong_size",
                       "a " + std::string(solver::to_string(spec.model)) + " state has " +
                           std::to_string(nx) + " entries, got " + std::to_string(x->size()),
                       path);
    }
    const double px = (*x)(0), py = (*x)(1);
    if (px < box.x_min - m || px > box.x_max + m || py < box.y_min - m || py > box.y_max + m) {
      return api_error(
          422, "implausible_state",
          "position more than " + std::to_string(m) + " m outside the track's bounding box", path);
    }
    if (spec.model == solver::ModelKind::dubins) {
      if (std::abs((*x)(2)) > limits.max_speed) {
        return api_error(422, "implausible_state", "speed beyond the daemon's max_speed",
                         path + "[2]");
      }
    } else if (std::abs((*x)(3)) > 0.5 * kPi || std::abs((*x)(4)) > 0.5 * kPi) {
      return api_error(422, "implausible_state", "roll or pitch beyond 90 degrees", path);
    }
    call.request.states[static_cast<std::size_t>(k)] = std::move(*x);
  }
  if (!call.request.states[static_cast<std::size_t>(call.ego)]) {
    return api_error(400, "missing_field", "the ego needs a state",
                     "states." + race.agents[static_cast<std::size_t>(call.ego)].spec.id);
  }
  return call;
}

Json plan_call_json(const PlanCall& call) {
  Json states = Json::array();
  for (const auto& x : call.request.states) {
    states.push_back(x ? vector_json(*x) : Json(nullptr));
  }
  Json j = {{"ego", call.ego},
            {"stamp", call.request.stamp},
            {"certify", call.request.certify},
            {"states", std::move(states)}};
  if (call.request.deadline_ms) j["deadline_ms"] = *call.request.deadline_ms;
  if (call.request.max_iterations) j["max_iterations"] = *call.request.max_iterations;
  return j;
}

PlanCall plan_call_from_json(const Json& j, int agents) {
  PlanCall call;
  call.ego = j.at("ego").get<int>();
  call.request.stamp = j.at("stamp").get<double>();
  call.request.certify = j.at("certify").get<bool>();
  if (j.contains("deadline_ms")) call.request.deadline_ms = j["deadline_ms"].get<double>();
  if (j.contains("max_iterations")) call.request.max_iterations = j["max_iterations"].get<int>();
  call.request.states.assign(static_cast<std::size_t>(agents), std::nullopt);
  const Json& states = j.at("states");
  for (int k = 0; k < agents && k < static_cast<int>(states.size()); ++k) {
    const Json& x = states[static_cast<std::size_t>(k)];
    if (x.is_null()) continue;
    Eigen::VectorXd v(static_cast<Eigen::Index>(x.size()));
    for (std::size_t i = 0; i < x.size(); ++i) v(static_cast<Eigen::Index>(i)) = x[i].get<double>();
    call.request.states[static_cast<std::size_t>(k)] = std::move(v);
  }
  return call;
}

Json trajectory_json(const solver::Trajectory& t) {
  Json states = Json::array(), controls = Json::array();
  for (const auto& x : t.states) states.push_back(vector_json(x));
  for (const auto& u : t.controls) controls.push_back(vector_json(u));
  return Json{{"states", std::move(states)}, {"controls", std::move(controls)}};
}

Json plan_result_json(const solver::PlanResult& result, const RaceDef& race, double stamp,
                      solver::PlannerKind planner) {
  Json progress = Json::object(), plans = Json::object();
  for (std::size_t k = 0; k < race.agents.size(); ++k) {
    const std::string& id = race.agents[k].spec.id;
    if (k < result.progress.size() && result.progress[k]) {
      const auto& p = *result.progress[k];
      progress[id] = {{"s", p.s}, {"lap", p.lap}, {"e", p.e}};
    }
    if (k < result.plans.size() && result.plans[k]) plans[id] = trajectory_json(*result.plans[k]);
  }
  Json out = {{"stamp", stamp},
              {"ego", race.agents[static_cast<std::size_t>(result.ego)].spec.id},
              {"planner", solver::to_string(planner)},
              {"status", solver::to_string(result.status)},
              {"fallback", result.fallback},
              {"reason", solver::to_string(result.reason)},
              {"solver", solver::to_string(result.solver)},
              {"solver_status", result.solver_status},
              {"retried", result.retried},
              {"alpha", result.alpha},
              {"solve_ms", result.solve_ms},
              {"iterations", result.iterations},
              {"rounds", result.rounds},
              {"converged_rounds", result.converged_rounds},
              {"constraint_violation", number_or_null(result.constraint_violation)},
              {"plan_violation", number_or_null(result.plan_violation)},
              {"progress", std::move(progress)},
              {"plans", std::move(plans)}};
  if (result.equilibrium) {
    const auto& e = *result.equilibrium;
    Json candidates = Json::array();
    for (const auto& c : e.candidates) {
      candidates.push_back({{"start", solver::to_string(c.start)},
                            {"converged", c.converged},
                            {"certified", c.certified},
                            {"kept", c.kept},
                            {"potential", number_or_null(c.potential)},
                            {"ego_cost", number_or_null(c.ego_cost)},
                            {"nash_gap_warm", number_or_null(c.nash_gap_warm)}});
    }
    out["equilibrium"] = {{"chosen", solver::to_string(e.chosen)},
                          {"kept", e.kept},
                          {"selection_ms", e.ms},
                          {"candidates", std::move(candidates)}};
  }
  if (result.certificate) {
    const auto& c = *result.certificate;
    Json per_agent = Json::object(), details = Json::array();
    bool all_warm_converged = true;  // a best response that did not converge proves nothing
    for (const auto& a : c.agents) {
      all_warm_converged = all_warm_converged && a.warm_converged;
      const std::string& id = race.agents[static_cast<std::size_t>(a.agent)].spec.id;
      per_agent[id] = number_or_null(std::max(0.0, a.warm_gain));
      details.push_back({{"agent", id},
                         {"joint_cost", number_or_null(a.joint_cost)},
                         {"warm_cost", number_or_null(a.warm_cost)},
                         {"cold_cost", number_or_null(a.cold_cost)},
                         {"warm_gain", number_or_null(a.warm_gain)},
                         {"cold_gain", number_or_null(a.cold_gain)},
                         {"warm_status", a.warm_status},
                         {"cold_status", a.cold_status},
                         {"warm_converged", a.warm_converged},
                         {"cold_converged", a.cold_converged},
                         {"warm_kkt", number_or_null(a.warm_kkt)},
                         {"cold_kkt", number_or_null(a.cold_kkt)}});
    }
    out["nash_gap"] = {
        {"max", number_or_null(c.nash_gap_warm)},
        {"cold_max", number_or_null(c.nash_gap_cold)},
        {"tolerance", solver::kNashGapTolerance},
        {"certified", all_warm_converged && c.nash_gap_warm < solver::kNashGapTolerance},
        {"per_agent", std::move(per_agent)},
        {"best_responses", std::move(details)}};
  }
  return out;
}

Json track_summary_json(const solver::Track& track, bool builtin) {
  return Json{{"name", track.name()},
              {"builtin", builtin},
              {"closed", track.closed()},
              {"length", track.length()}};
}

Json track_json(const solver::Track& track, bool builtin) {
  Json out = track_summary_json(track, builtin);
  out["start_s"] = track.start_s();
  out["finish_s"] = track.finish_s();
  out["laps"] = track.laps();
  const auto box = track.bounds();
  out["bbox"] = {box.x_min, box.y_min, box.x_max, box.y_max};
  Json s = Json::array(), c = Json::array(), wl = Json::array(), wr = Json::array();
  const int n = std::max(8, static_cast<int>(std::ceil(track.length() / 0.1)));
  for (int k = 0; k <= n; ++k) {
    if (k == n && track.closed()) break;
    const double sk = track.length() * k / n;
    const Eigen::Vector2d p = track.position(sk);
    s.push_back(sk);
    c.push_back({p.x(), p.y()});
    wl.push_back(track.width_left(sk));
    wr.push_back(track.width_right(sk));
  }
  out["s"] = std::move(s);
  out["centerline"] = std::move(c);
  out["w_left"] = std::move(wl);
  out["w_right"] = std::move(wr);
  auto line = [&](double at) {
    const Eigen::Vector2d p = track.position(at), nrm = track.normal(at);
    const Eigen::Vector2d l = p + track.width_left(at) * nrm, r = p - track.width_right(at) * nrm;
    return Json{{"s", at}, {"left", {l.x(), l.y()}}, {"right", {r.x(), r.y()}}};
  };
  out["start"] = line(track.start_s());
  out["finish"] = line(track.finish_s());
  return out;
}

}  // namespace rapid::server
