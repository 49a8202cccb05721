#include "race_engine.hpp"

#include <algorithm>

#include "sim_json.hpp"

namespace rapid::server {

namespace {

std::string text(const Json& j) {
  return j.dump(-1, ' ', false, Json::error_handler_t::replace);
}

}  // namespace

const char* to_string(SimState s) {
  switch (s) {
    case SimState::idle:
      return "idle";
    case SimState::running:
      return "running";
    case SimState::paused:
      return "paused";
    case SimState::finished:
      return "finished";
    case SimState::stopped:
      return "stopped";
  }
  return "?";
}

RaceEngine::RaceEngine(RaceDef def, std::shared_ptr<const solver::Track> track)
    : def_(std::move(def)), track_(std::move(track)) {}

Expected<PlanAnswer> RaceEngine::plan(const PlanCall& call) {
  auto& planner = planners_[call.ego];
  const auto kind = def_.agents[static_cast<std::size_t>(call.ego)].planner;
  if (!planner) {
    auto made = solver::make_planner(kind, def_.setup(track_), call.ego);
    if (!made) {
      planners_.erase(call.ego);
      return from_solver(made.error());
    }
    planner = std::move(*made);
  }
  auto result = planner->plan(call.request);
  if (!result) return from_solver(result.error());
  PlanAnswer answer;
  answer.body = text(plan_result_json(*result, def_, call.request.stamp, kind));
  answer.status = solver::to_string(result->status);
  answer.reason = solver::to_string(result->reason);
  answer.planner = solver::to_string(kind);
  answer.fallback = result->fallback;
  answer.solve_ms = result->solve_ms;
  return answer;
}

Json RaceEngine::sim_state_json() const {
  Json out = {{"state", to_string(sim_state_)},
              {"step", sim_ ? sim_->steps() : 0},
              {"time", sim_ ? sim_->time() : 0.0},
              {"realtime", realtime_}};
  if (sim_ && (sim_state_ == SimState::finished || sim_state_ == SimState::stopped)) {
    out["result"] = sim_result_json(*sim_, def_.track);
  }
  return out;
}

std::optional<ApiError> RaceEngine::make_session() {
  sim::SimOptions opts;
  opts.max_steps = def_.sim.max_steps;
  opts.seed = def_.sim.seed;
  opts.grid.jitter = def_.sim.grid_jitter;
  if (!def_.agents.empty() && def_.agents.front().initial_state) {
    std::vector<Eigen::VectorXd> x0;
    for (const auto& a : def_.agents) x0.push_back(*a.initial_state);
    opts.initial_states = std::move(x0);
  }
  auto session = sim::SimSession::create(track_, def_.sim_agents(), def_.options, std::move(opts));
  if (!session) return from_solver(session.error());
  sim_.emplace(std::move(*session));
  return std::nullopt;
}

Expected<SimAnswer> RaceEngine::simulate(const std::string& action, std::optional<bool> realtime,
                                         std::int64_t now_ns) {
  if (realtime) realtime_ = *realtime;
  SimAnswer answer;
  const bool over = sim_state_ == SimState::finished || sim_state_ == SimState::stopped;
  if (action == "start") {
    if (sim_state_ != SimState::running) {  // starting a running simulation changes nothing
      if (!sim_ || over) {
        if (auto e = make_session()) return *e;
      }
      sim_state_ = SimState::running;
      next_step_ns_ = now_ns;
    }
  } else if (action == "pause") {
    if (sim_state_ == SimState::running) sim_state_ = SimState::paused;
  } else if (action == "step") {
    if (over) {
      return api_error(409, "race_busy", "the simulation is over: reset or start it again",
                       "action");
    }
    if (!sim_) {
      if (auto e = make_session()) return *e;
    }
    sim_state_ = SimState::paused;
    do_step(&answer.events);
  } else if (action == "reset") {
    sim_.reset();
    sim_state_ = SimState::idle;
  } else if (action == "stop") {
    if (sim_ && sim_state_ != SimState::finished) sim_state_ = SimState::stopped;
  } else {
    return api_error(400, "invalid_argument", "unknown action", "action");
  }
  answer.state = sim_state_json();
  answer.events.push_back(SimEvent{"sim_state", text(answer.state)});
  return answer;
}

std::optional<std::int64_t> RaceEngine::next_step_ns() const {
  if (sim_state_ != SimState::running) return std::nullopt;
  return realtime_ ? next_step_ns_ : 0;
}

std::vector<SimEvent> RaceEngine::step_if_due(std::int64_t now_ns) {
  std::vector<SimEvent> events;
  if (sim_state_ != SimState::running) return events;
  if (realtime_ && next_step_ns_ > now_ns) return events;
  const auto dt_ns = static_cast<std::int64_t>(def_.options.dt * 1e9);
  // A real-time race that fell behind does not try to catch up in a burst.
  next_step_ns_ = std::max(next_step_ns_ + dt_ns, now_ns);
  do_step(&events);
  return events;
}

void RaceEngine::do_step(std::vector<SimEvent>* events) {
  auto report = sim_->step();
  if (!report) {
    sim_state_ = SimState::finished;
    return;
  }
  events->push_back(SimEvent{"sim_step", text(sim_step_json(*report, def_))});
  if (report->done) {
    sim_state_ = SimState::finished;
    events->push_back(SimEvent{"sim_state", text(sim_state_json())});
  }
}

}  // namespace rapid::server
