#include "worker.hpp"

#include <poll.h>

#include <cerrno>
#include <map>
#include <memory>

#include "clock.hpp"
#include "race_engine.hpp"
#include "rapid/io/track_files.hpp"
#include "rapid/sim/tournament.hpp"
#include "worker_protocol.hpp"

namespace rapid::server {

namespace {

class Worker {
 public:
  explicit Worker(int fd) : fd_(fd) {}

  int run() {
    for (;;) {
      pollfd p{fd_, POLLIN, 0};
      const int n = ::poll(&p, 1, poll_timeout_ms());
      if (n < 0 && errno != EINTR) return 1;
      if (n > 0 && (p.revents & (POLLIN | POLLHUP | POLLERR))) {
        Frame frame;
        if (!read_frame(fd_, &frame)) return 0;  // the daemon closed the channel
        handle(frame);
      }
      run_due_steps();
    }
  }

 private:
  void send(const Frame& f) { write_frame(fd_, f.header, f.body); }
  void send_events(const std::string& race, std::vector<SimEvent>& events) {
    for (auto& e : events) send(wire::encode(wire::Event{race, std::move(e)}));
  }

  void handle(const Frame& frame) {
    auto decoded = wire::decode_request(frame);
    wire::Reply reply;
    if (!decoded) {
      reply.id = wire::request_id(frame);
      reply.error = decoded.error();
      return send(wire::encode(reply));
    }
    reply.id = decoded->first;
    try {
      std::visit([&](auto& m) { answer(m, &reply); }, decoded->second);
    } catch (const std::exception& e) {
      reply = wire::Reply{};
      reply.id = decoded->first;
      reply.error = api_error(500, "internal", std::string("worker: ") + e.what());
    }
    send(wire::encode(reply));
    if (!pending_events_.empty()) send_events(pending_race_, pending_events_);
    pending_events_.clear();
  }

  RaceEngine* find(const std::string& race, wire::Reply* reply) {
    const auto it = races_.find(race);
    if (it != races_.end()) return it->second.get();
    // The daemon reopens the race and asks again (it was restarted and has not seen it yet).
    reply->not_open = true;
    reply->error = api_error(503, "worker_restarted", "the solver worker is restarting; retry");
    return nullptr;
  }

  void answer(const wire::OpenRace& m, wire::Reply* reply) {
    const std::string name = m.definition.at("track").get<std::string>();
    auto track_it = tracks_.find(name);
    if (track_it == tracks_.end()) {
      auto spec = io::parse_track_json(m.track_json);
      if (!spec) return void(reply->error = from_solver(spec.error()));
      auto track = solver::Track::build(std::move(*spec));
      if (!track) return void(reply->error = from_solver(track.error()));
      track_it =
          tracks_.emplace(name, std::make_shared<const solver::Track>(std::move(*track))).first;
    }
    const auto track = track_it->second;
    const Limits wide = unlimited_definitions();  // the daemon checked its own limits already
    auto def = parse_race_def(m.definition, wide, [&](const std::string&) { return track; });
    if (!def) return void(reply->error = def.error());
    races_[m.race] = std::make_unique<RaceEngine>(std::move(*def), track);
  }

  void answer(const wire::CloseRace& m, wire::Reply*) { races_.erase(m.race); }

  void answer(const wire::Plan& m, wire::Reply* reply) {
    RaceEngine* race = find(m.race, reply);
    if (!race) return;
    if (m.start_by_ns && monotonic_ns() > *m.start_by_ns) {
      // Unsolved, so the planner's warm start stays where its last answered plan left it.
      reply->skipped = true;
      reply->error = api_error(503, "overloaded",
                               "the solver worker had not started this plan by its deadline; "
                               "retry later");
      return;
    }
    PlanCall call = m.call;
    call.request.deadline_ms = remaining_deadline_ms(call.request.deadline_ms,
                                                     race->def().options.deadline_ms, m.queued_ns);
    auto out = race->plan(call);
    if (!out) return void(reply->error = out.error());
    reply->plan = std::move(*out);
  }

  void answer(const wire::Simulate& m, wire::Reply* reply) {
    RaceEngine* race = find(m.race, reply);
    if (!race) return;
    auto out = race->simulate(m.action, m.realtime, monotonic_ns());
    if (!out) return void(reply->error = out.error());
    reply->state = std::move(out->state);
    pending_race_ = m.race;
    pending_events_ = std::move(out->events);
  }

  void answer(const wire::SimStateQuery& m, wire::Reply* reply) {
    RaceEngine* race = find(m.race, reply);
    if (race) reply->state = race->sim_state_json();
  }

  // Blocks the loop until the races are done: a tournament's worker holds no live races.
  void answer(const wire::RunRaces& m, wire::Reply* reply) {
    auto spec = io::parse_track_json(m.track_json);
    if (!spec) return void(reply->error = from_solver(spec.error()));
    auto track = solver::Track::build(std::move(*spec));
    if (!track) return void(reply->error = from_solver(track.error()));
    auto records = sim::run_races(
        std::make_shared<const solver::Track>(std::move(*track)), m.options, m.races,
        [&](int done, int) { send(wire::encode(wire::RaceDone{m.races[done - 1]})); });
    if (!records) return void(reply->error = from_solver(records.error()));
    reply->records = std::move(*records);
  }

  int poll_timeout_ms() const {
    std::int64_t best = -1;
    const std::int64_t now = monotonic_ns();
    for (const auto& [id, race] : races_) {
      const auto due = race->next_step_ns();
      if (!due) continue;
      const std::int64_t wait = std::max<std::int64_t>(0, *due - now);
      if (best < 0 || wait < best) best = wait;
    }
    if (best < 0) return -1;
    return static_cast<int>((best + 999999) / 1000000);
  }

  // One step of every simulation that is due (requests are read between steps).
  void run_due_steps() {
    for (auto& [id, race] : races_) {
      auto events = race->step_if_due(monotonic_ns());
      send_events(id, events);
    }
  }

  int fd_;
  std::map<std::string, std::shared_ptr<const solver::Track>> tracks_;
  std::map<std::string, std::unique_ptr<RaceEngine>> races_;
  // A Simulate's events, sent after its reply.
  std::string pending_race_;
  std::vector<SimEvent> pending_events_;
};

}  // namespace

int run_worker(int fd) {
  Worker worker(fd);
  return worker.run();
}

}  // namespace rapid::server
