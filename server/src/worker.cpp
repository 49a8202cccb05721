#include "worker.hpp"

#include <poll.h>
#include <time.h>

#include <chrono>
#include <cmath>
#include <map>
#include <memory>
#include <optional>

#include "frame.hpp"
#include "race_json.hpp"
#include "rapid/io/race_log.hpp"
#include "rapid/io/track_files.hpp"
#include "sim_json.hpp"

namespace rapid::server {

namespace {

std::int64_t monotonic_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
}

enum class SimState { idle, running, paused, finished, stopped };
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

struct Race {
  RaceDef def;
  std::shared_ptr<const solver::Track> track;
  std::map<int, std::unique_ptr<solver::Planner>> planners;  // by ego
  std::optional<sim::SimSession> sim;
  SimState sim_state = SimState::idle;
  bool realtime = true;
  std::int64_t next_step_ns = 0;
};

class Worker {
 public:
  explicit Worker(int fd) : fd_(fd) {}

  int run() {
    for (;;) {
      const int timeout = poll_timeout_ms();
      pollfd p{fd_, POLLIN, 0};
      const int n = ::poll(&p, 1, timeout);
      if (n < 0 && errno != EINTR) return 1;
      if (n > 0) {
        if (p.revents & (POLLIN | POLLHUP | POLLERR)) {
          Frame frame;
          if (!read_frame(fd_, &frame)) return 0;  // the daemon closed the channel
          handle(frame);
        }
      }
      run_due_steps();
    }
  }

 private:
  void reply(const Json& header, std::string_view body = {}) {
    write_frame(fd_, header.dump(), body);
  }
  void reply_error(const Json& id, const ApiError& e) {
    reply(Json{{"id", id},
               {"ok", false},
               {"error",
                {{"status", e.status},
                 {"code", e.code},
                 {"message", e.message},
                 {"field", e.field},
                 {"retry_after_ms", e.retry_after_ms}}}});
  }

  void handle(const Frame& frame) {
    Json header = Json::parse(frame.header, nullptr, false);
    if (header.is_discarded() || !header.is_object())
      return;  // cannot happen: the daemon writes it
    const Json id = header.value("id", Json(nullptr));
    const std::string op = header.value("op", "");
    try {
      if (op == "open_race") {
        open_race(id, header);
      } else if (op == "close_race") {
        races_.erase(header.at("race").get<std::string>());
        reply(Json{{"id", id}, {"ok", true}});
      } else if (op == "plan") {
        plan(id, header);
      } else if (op == "simulate") {
        simulate(id, header);
      } else if (op == "sim_state") {
        Race* race = find(id, header);
        if (race)
          reply(Json{{"id", id}, {"ok", true}}, sim_state_json(header.at("race"), *race).dump());
      } else if (op == "ping") {
        reply(Json{{"id", id}, {"ok", true}});
      } else {
        reply_error(id, api_error(500, "internal", "unknown worker op '" + op + "'"));
      }
    } catch (const std::exception& e) {
      reply_error(id, api_error(500, "internal", std::string("worker: ") + e.what()));
    }
  }

  Race* find(const Json& id, const Json& header) {
    const auto it = races_.find(header.at("race").get<std::string>());
    if (it == races_.end()) {
      // Internal: the daemon reopens the race and asks again (Registry::call_race).
      reply_error(id, api_error(503, "race_not_open", "race not open in this worker"));
      return nullptr;
    }
    return &it->second;
  }

  void open_race(const Json& id, const Json& header) {
    const std::string name = header.at("definition").at("track").get<std::string>();
    auto track_it = tracks_.find(name);
    if (track_it == tracks_.end()) {
      auto spec = io::parse_track_json(header.at("track").get<std::string>());
      if (!spec) return reply_error(id, from_solver(spec.error()));
      auto track = solver::Track::build(std::move(*spec));
      if (!track) return reply_error(id, from_solver(track.error()));
      track_it =
          tracks_.emplace(name, std::make_shared<const solver::Track>(std::move(*track))).first;
    }
    const Limits wide = unlimited_definitions();  // the daemon checked its own limits already
    const auto track = track_it->second;
    auto def =
        parse_race_def(header.at("definition"), wide, [&](const std::string&) { return track; });
    if (!def) return reply_error(id, def.error());
    Race race;
    race.def = std::move(*def);
    race.track = track;
    races_[header.at("race").get<std::string>()] = std::move(race);
    reply(Json{{"id", id}, {"ok", true}});
  }

  void plan(const Json& id, const Json& header) {
    Race* race = find(id, header);
    if (!race) return;
    if (header.contains("start_by_ns") &&
        monotonic_ns() > header.value("start_by_ns", std::int64_t{0})) {
      // Unsolved, so the planner's warm start stays where its last answered plan left it.
      return reply(Json{{"id", id},
                        {"ok", false},
                        {"skipped", true},
                        {"error",
                         {{"status", 503},
                          {"code", "overloaded"},
                          {"message",
                           "the solver worker had not started this plan by its deadline; retry "
                           "later"},
                          {"field", ""}}}});
    }
    PlanCall call =
        plan_call_from_json(header.at("call"), static_cast<int>(race->def.agents.size()));
    // Time already spent waiting comes off the deadline, so an answer is never later than asked.
    const double deadline = call.request.deadline_ms.value_or(race->def.options.deadline_ms);
    if (deadline > 0) {
      const double waited_ms = (monotonic_ns() - header.value("queued_ns", monotonic_ns())) * 1e-6;
      call.request.deadline_ms = std::max(0.05, deadline - waited_ms);
    }
    auto& planner = race->planners[call.ego];
    const auto kind = race->def.agents[static_cast<std::size_t>(call.ego)].planner;
    if (!planner) {
      auto made = solver::make_planner(kind, race->def.setup(race->track), call.ego);
      if (!made) return reply_error(id, from_solver(made.error()));
      planner = std::move(*made);
    }
    auto result = planner->plan(call.request);
    if (!result) return reply_error(id, from_solver(result.error()));
    const Json body = plan_result_json(*result, race->def, call.request.stamp, kind);
    reply(Json{{"id", id},
               {"ok", true},
               {"status", solver::to_string(result->status)},
               {"reason", solver::to_string(result->reason)},
               {"fallback", result->fallback},
               {"solve_ms", result->solve_ms},
               {"planner", solver::to_string(kind)}},
          body.dump(-1, ' ', false, Json::error_handler_t::replace));
  }

  Json sim_state_json(const Json& race_id, const Race& race) {
    Json out = {{"state", to_string(race.sim_state)},
                {"step", race.sim ? race.sim->steps() : 0},
                {"time", race.sim ? race.sim->time() : 0.0},
                {"realtime", race.realtime}};
    if (race.sim && (race.sim_state == SimState::finished || race.sim_state == SimState::stopped)) {
      out["result"] = sim_result_json(*race.sim, race.def.track);
    }
    return out;
  }

  // A fresh session from the race's definition (its initial states or the grid).
  std::optional<ApiError> make_session(Race& race) {
    sim::SimOptions opts;
    opts.max_steps = race.def.sim.max_steps;
    opts.seed = race.def.sim.seed;
    opts.grid.jitter = race.def.sim.grid_jitter;
    if (!race.def.agents.empty() && race.def.agents.front().initial_state) {
      std::vector<Eigen::VectorXd> x0;
      for (const auto& a : race.def.agents) x0.push_back(*a.initial_state);
      opts.initial_states = std::move(x0);
    }
    auto session = sim::SimSession::create(race.track, race.def.sim_agents(), race.def.options,
                                           std::move(opts));
    if (!session) return from_solver(session.error());
    race.sim.emplace(std::move(*session));
    return std::nullopt;
  }

  void simulate(const Json& id, const Json& header) {
    Race* race = find(id, header);
    if (!race) return;
    const std::string action = header.at("action").get<std::string>();
    if (header.contains("realtime")) race->realtime = header["realtime"].get<bool>();
    const Json& race_id = header.at("race");
    auto fresh = [&]() -> bool {
      if (auto e = make_session(*race)) {
        reply_error(id, *e);
        return false;
      }
      return true;
    };
    if (action == "start") {
      if (race->sim_state == SimState::running) {
        // idempotent
      } else {
        if (!race->sim || race->sim_state == SimState::finished ||
            race->sim_state == SimState::stopped) {
          if (!fresh()) return;
        }
        race->sim_state = SimState::running;
        race->next_step_ns = monotonic_ns();
      }
    } else if (action == "pause") {
      if (race->sim_state == SimState::running) race->sim_state = SimState::paused;
    } else if (action == "step") {
      if (race->sim_state == SimState::finished || race->sim_state == SimState::stopped) {
        return reply_error(
            id, api_error(409, "race_busy", "the simulation is over: reset or start it again",
                          "action"));
      }
      if (!race->sim && !fresh()) return;
      race->sim_state = SimState::paused;
      do_step(race_id, *race);
    } else if (action == "reset") {
      race->sim.reset();
      race->sim_state = SimState::idle;
    } else if (action == "stop") {
      if (race->sim && race->sim_state != SimState::finished) race->sim_state = SimState::stopped;
    } else {
      return reply_error(id, api_error(400, "invalid_argument", "unknown action", "action"));
    }
    const Json state = sim_state_json(race_id, *race);
    reply(Json{{"id", id}, {"ok", true}}, state.dump());
    emit("sim_state", race_id, state);
  }

  void emit(const char* event, const Json& race_id, const Json& body) {
    write_frame(fd_, Json{{"event", event}, {"race", race_id}}.dump(),
                body.dump(-1, ' ', false, Json::error_handler_t::replace));
  }

  void do_step(const Json& race_id, Race& race) {
    auto report = race.sim->step();
    if (!report) {
      race.sim_state = SimState::finished;
      return;
    }
    emit("sim_step", race_id, sim_step_json(*report, race.def));
    if (report->done) {
      race.sim_state = SimState::finished;
      emit("sim_state", race_id, sim_state_json(race_id, race));
    }
  }

  int poll_timeout_ms() const {
    std::int64_t best = -1;
    const std::int64_t now = monotonic_ns();
    for (const auto& [id, race] : races_) {
      if (race.sim_state != SimState::running) continue;
      const std::int64_t wait =
          race.realtime ? std::max<std::int64_t>(0, race.next_step_ns - now) : 0;
      if (best < 0 || wait < best) best = wait;
    }
    if (best < 0) return -1;
    return static_cast<int>((best + 999999) / 1000000);
  }

  // One step of every simulation that is due (requests are read between steps).
  void run_due_steps() {
    const std::int64_t now = monotonic_ns();
    for (auto& [id, race] : races_) {
      if (race.sim_state != SimState::running) continue;
      if (race.realtime && race.next_step_ns > now) continue;
      const auto dt_ns = static_cast<std::int64_t>(race.def.options.dt * 1e9);
      // A realtime race that fell behind does not try to catch up in a burst.
      race.next_step_ns = std::max(race.next_step_ns + dt_ns, now);
      do_step(Json(id), race);
    }
  }

  int fd_;
  std::map<std::string, std::shared_ptr<const solver::Track>> tracks_;
  std::map<std::string, Race> races_;
};

}  // namespace

int run_worker(int fd) {
  Worker worker(fd);
  return worker.run();
}

}  // namespace rapid::server
