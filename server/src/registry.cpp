#include "registry.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "local_race.hpp"
#include "rapid/io/track_files.hpp"
#include "rapid/sim/builtin_tracks.hpp"
#include "worker_race.hpp"

namespace rapid::server {

namespace {

// A stored track's format: "csv" or "json", with ";closed=true" or ";closed=false" when the
// upload forced it (the source stays the file as uploaded). Upload and reload read tracks
// through this one function.
std::string stored_format(bool csv, std::optional<bool> closed) {
  std::string f = csv ? "csv" : "json";
  if (closed) f += *closed ? ";closed=true" : ";closed=false";
  return f;
}

solver::Result<solver::TrackSpec> read_stored_track(const std::string& format,
                                                    const std::string& source,
                                                    const std::string& name,
                                                    io::TrackReading* reading) {
  const auto semi = format.find(';');
  const std::string base = format.substr(0, semi);
  io::TrackFileOptions options;
  options.name = name;
  if (semi != std::string::npos) options.closed = format.substr(semi) == ";closed=true";
  auto spec = io::parse_track_text(
      source, base == "csv" ? io::TrackFormat::tum_csv : io::TrackFormat::json, options, reading);
  if (spec) spec->name = name;
  return spec;
}

std::int64_t now_ms() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

std::string new_race_id() {
  static std::mutex mutex;
  static std::mt19937_64 rng{std::random_device{}()};
  std::lock_guard lock(mutex);
  char buf[16];
  std::snprintf(buf, sizeof buf, "r%012llx",
                static_cast<unsigned long long>(rng() & 0xffffffffffffULL));
  return buf;
}

std::string media_type(const std::string& content_type) {
  std::string t = content_type.substr(0, content_type.find(';'));
  t.erase(std::remove_if(t.begin(), t.end(), [](unsigned char c) { return std::isspace(c); }),
          t.end());
  std::transform(t.begin(), t.end(), t.begin(), [](unsigned char c) { return std::tolower(c); });
  return t;
}

}  // namespace

struct Registry::Race {
  Race(std::string race_id, store::Store* store) : id(race_id), log(store, std::move(race_id)) {}
  const std::string id;
  RaceDef def;
  Json def_json;
  std::int64_t created_ms = 0;
  std::atomic<int> in_flight{0};
  std::atomic<std::int64_t> plans_served{0};
  RaceLog log;
  mutable std::mutex state_mutex;
  std::string sim_state = "idle";  // the simulation's last known state (its sim_state events)
  // Last, so destroyed first: its simulation's thread logs into `log`.
  std::unique_ptr<RaceHost> host;

  std::string state() const {
    std::lock_guard lock(state_mutex);
    return sim_state;
  }
};

Expected<std::unique_ptr<Registry>> Registry::open(const ServerConfig& config, std::string exe,
                                                   Metrics* metrics) {
  std::unique_ptr<Registry> r(new Registry());
  r->config_ = config;
  r->metrics_ = metrics;
  std::string error;
  store::StoreOptions store_options;
  store_options.max_log_records_per_race = config.limits.max_log_records;
  r->store_ = store::Store::open(config.state_dir, &error, store_options);
  if (!r->store_) return api_error(500, "internal", "cannot open the state store: " + error);
  for (const auto& name : sim::builtin_track_names()) {
    auto track = sim::builtin_track(name);
    if (!track) continue;
    TrackEntry e;
    e.builtin = true;
    e.worker_json = io::track_to_json(*track);
    e.track = std::make_shared<const solver::Track>(std::move(*track));
    r->tracks_[name] = std::move(e);
  }
  int workers = config.workers;
  if (workers <= 0) workers = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  r->config_.workers = workers;
  r->admission_ = std::make_unique<Admission>(workers, workers * config.limits.queue_per_worker);
  r->exe_ = std::move(exe);
  r->reload();
  return r;
}

Registry::~Registry() {
  shutdown();
}

void Registry::shutdown() {
  {
    std::lock_guard lock(pool_mutex_);
    if (pool_) pool_->shutdown();
  }
  // The hosts go first: a simulation's thread ends with its LocalRace.
  std::vector<std::shared_ptr<Race>> races;
  {
    std::lock_guard lock(mutex_);
    for (auto& [id, r] : races_) races.push_back(r);
  }
  for (auto& r : races) r->host.reset();
}

WorkerPool* Registry::pool() {
  std::lock_guard lock(pool_mutex_);
  if (!pool_) {
    pool_ = std::make_unique<WorkerPool>(
        config_.workers, exe_, config_.limits.queue_per_worker,
        [this](int, wire::Event&& e) {
          if (auto r = find(e.race)) on_sim_event(*r, std::move(e.event));
        },
        [this](int w) { on_restart(w); });
  }
  return pool_.get();
}

int Registry::worker_restarts() const {
  std::lock_guard lock(pool_mutex_);
  return pool_ ? pool_->restarts() : 0;
}

std::uint64_t Registry::plans_skipped() const {
  std::lock_guard lock(pool_mutex_);
  return skipped_.load() + (pool_ ? pool_->skipped() : 0);
}

int Registry::race_count() const {
  std::lock_guard lock(mutex_);
  return static_cast<int>(races_.size());
}

void Registry::reload() {
  std::string error;
  for (const auto& t : store_->tracks(&error)) {
    io::TrackReading reading;
    auto spec = read_stored_track(t.format, t.source, t.name, &reading);
    if (!spec) {
      spdlog::error("stored track '{}' cannot be parsed any more: {}", t.name,
                    spec.error().message);
      continue;
    }
    auto track = io::build_read_track(std::move(*spec), reading);
    if (!track) {
      spdlog::error("stored track '{}' cannot be built: {}", t.name, track.error().message);
      continue;
    }
    TrackEntry e;
    e.worker_json = io::track_to_json(*track);
    e.track = std::make_shared<const solver::Track>(std::move(*track));
    std::lock_guard lock(mutex_);
    tracks_[t.name] = std::move(e);
  }
  const Limits wide = unlimited_definitions();
  for (const auto& rec : store_->races(&error)) {
    auto body = parse_json_body(rec.definition);
    if (!body) {
      spdlog::error("stored race {} has a broken definition", rec.id);
      continue;
    }
    auto def = parse_race_def(*body, wide, [this](const std::string& n) {
      std::lock_guard lock(mutex_);
      return track_of(n);
    });
    if (!def) {
      spdlog::error("stored race {} cannot be rebuilt: {} ({})", rec.id, def.error().message,
                    def.error().field);
      continue;
    }
    auto race = std::make_shared<Race>(rec.id, store_.get());
    race->def = std::move(*def);
    race->def_json = race_def_json(race->def);
    race->created_ms = rec.created_ms;
    if (auto ok = open_host(*race); !ok) {
      spdlog::error("stored race {} cannot be opened: {}", rec.id, ok.error().message);
      continue;
    }
    {
      // A worker's reader thread (its restart) may look races up meanwhile.
      std::lock_guard lock(mutex_);
      races_[rec.id] = race;
      order_.push_back(rec.id);
    }
    spdlog::info("race {} restored (track {}, {} agents, log {} records; planners start cold)",
                 rec.id, race->def.track, race->def.agents.size(), store_->log_size(rec.id));
  }
  if (metrics_) metrics_->set_races(race_count());
}

std::shared_ptr<const solver::Track> Registry::track_of(const std::string& name) const {
  const auto it = tracks_.find(name);
  return it == tracks_.end() ? nullptr : it->second.track;
}

std::shared_ptr<Registry::Race> Registry::find(const std::string& id) const {
  std::lock_guard lock(mutex_);
  const auto it = races_.find(id);
  return it == races_.end() ? nullptr : it->second;
}

Expected<bool> Registry::open_host(Race& race) {
  std::shared_ptr<const solver::Track> track;
  std::string track_json;
  {
    std::lock_guard lock(mutex_);  // an upload may be inserting into tracks_
    const auto it = tracks_.find(race.def.track);
    if (it == tracks_.end()) return api_error(500, "internal", "track vanished");
    track = it->second.track;
    if (!solver::thread_safe(race.def.options.solver)) track_json = it->second.worker_json;
  }
  Race* r = &race;
  if (solver::thread_safe(race.def.options.solver)) {
    race.host = std::make_unique<LocalRace>(
        race.def, std::move(track), admission_.get(), config_.limits.deadline_margin_ms,
        [this, r](SimEvent&& e) { on_sim_event(*r, std::move(e)); }, &skipped_);
    return true;
  }
  // Not thread-safe (Ipopt's MUMPS): the race goes to the worker process with the fewest races.
  WorkerPool* workers = pool();
  std::vector<int> load(static_cast<std::size_t>(workers->size()), 0);
  {
    std::lock_guard lock(mutex_);
    for (const auto& [id, other] : races_) {
      if (other->host->worker() >= 0) {
        ++load[static_cast<std::size_t>(other->host->worker())];
      }
    }
  }
  const int worker = static_cast<int>(std::min_element(load.begin(), load.end()) - load.begin());
  auto host = WorkerRace::open(race.id, race.def_json, std::move(track_json), workers, worker,
                               config_.limits);
  if (!host) return host.error();
  race.host = std::move(*host);
  return true;
}

Json Registry::list_tracks() const {
  std::lock_guard lock(mutex_);
  Json out = Json::array();
  for (const auto& [name, e] : tracks_) out.push_back(track_summary_json(*e.track, e.builtin));
  return Json{{"tracks", std::move(out)}};
}

Expected<Json> Registry::get_track(const std::string& name) const {
  if (!is_plain_identifier(name)) {
    return api_error(400, "invalid_name", "track names are [A-Za-z0-9_-]{1,64}", "name");
  }
  std::lock_guard lock(mutex_);
  const auto it = tracks_.find(name);
  if (it == tracks_.end()) return api_error(404, "not_found", "no track named '" + name + "'");
  return track_json(*it->second.track, it->second.builtin);
}

Expected<Json> Registry::upload_track(const std::string& name, const std::string& content_type,
                                      const std::string& body, std::optional<bool> closed) {
  if (!is_plain_identifier(name)) {
    return api_error(400, "invalid_name", "track names are [A-Za-z0-9_-]{1,64}", "name");
  }
  const std::string type = media_type(content_type);
  if (type != "text/csv" && type != "application/json") {
    return api_error(415, "unsupported_media_type",
                     "a track is text/csv (TUM racetrack format) or application/json");
  }
  const std::string format = stored_format(type == "text/csv", closed);
  io::TrackReading reading;
  auto spec = read_stored_track(format, body, name, &reading);
  if (!spec) return api_error(400, "invalid_track", spec.error().message, spec.error().field);
  if (static_cast<int>(spec->points.size()) > config_.limits.max_track_points) {
    return api_error(422, "out_of_range",
                     "more than " + std::to_string(config_.limits.max_track_points) + " points",
                     "points");
  }
  double length = 0;
  for (std::size_t k = 1; k < spec->points.size(); ++k) {
    length += std::hypot(spec->points[k].x - spec->points[k - 1].x,
                         spec->points[k].y - spec->points[k - 1].y);
  }
  if (!(length <= config_.limits.max_track_length_m)) {
    return api_error(422, "out_of_range",
                     "the centerline is " + Json(std::round(length)).dump() +
                         " m long, more than the daemon's max_track_length_m of " +
                         Json(config_.limits.max_track_length_m).dump() + " m",
                     "points");
  }
  auto track = io::build_read_track(std::move(*spec), reading);
  if (!track) return api_error(400, "invalid_track", track.error().message, track.error().field);
  std::lock_guard lock(mutex_);
  if (tracks_.count(name) != 0) {
    return api_error(409, "track_exists", "a track named '" + name + "' exists", "name");
  }
  std::string error;
  if (!store_->put_track(store::TrackRecord{name, format, body, now_ms()}, &error)) {
    return api_error(500, "internal", "cannot store the track: " + error);
  }
  TrackEntry e;
  e.worker_json = io::track_to_json(*track);
  e.track = std::make_shared<const solver::Track>(std::move(*track));
  tracks_[name] = std::move(e);
  spdlog::info("track '{}' uploaded ({}, {} bytes)", name, format, body.size());
  return Json{{"name", name}};
}

Expected<Registry::Created> Registry::create_race(const Json& body, std::optional<std::string> id) {
  if (id && !is_plain_identifier(*id)) {
    return api_error(400, "invalid_id", "race ids are [A-Za-z0-9_-]{1,64}", "id");
  }
  auto def = parse_race_def(body, config_.limits, [this](const std::string& n) {
    std::lock_guard lock(mutex_);
    return track_of(n);
  });
  if (!def) return def.error();
  std::shared_ptr<Race> race;
  {
    std::lock_guard lock(mutex_);
    if (id) {
      // Before the count: a client that repeats its PUT (it lost the answer) on a full daemon
      // still learns that its race exists.
      if (creating_.count(*id) != 0) {
        return api_error(409, "race_exists", "race '" + *id + "' is being created", "id");
      }
      if (const auto it = races_.find(*id); it != races_.end()) {
        if (it->second->def_json == race_def_json(*def)) return Created{*id, false};
        return api_error(409, "race_exists",
                         "race '" + *id +
                             "' exists with another definition (GET it to see which; DELETE it "
                             "first to replace it)",
                         "id");
      }
    }
    if (static_cast<int>(races_.size() + creating_.size()) >= config_.limits.max_races) {
      return api_error(422, "out_of_range",
                       "the daemon holds " + std::to_string(config_.limits.max_races) +
                           " races already: delete some",
                       "");
    }
    std::string new_id = id ? *id : new_race_id();
    while (!id && (races_.count(new_id) != 0 || creating_.count(new_id) != 0)) {
      new_id = new_race_id();
    }
    creating_.insert(new_id);  // the race is listed once its host is ready
    race = std::make_shared<Race>(new_id, store_.get());
    race->def = std::move(*def);
    race->def_json = race_def_json(race->def);
    race->created_ms = now_ms();
  }
  auto fail = [&](ApiError e) -> Expected<Created> {
    std::lock_guard lock(mutex_);
    creating_.erase(race->id);
    return e;
  };
  std::string error;
  if (!store_->put_race(store::RaceRecord{race->id, race->def_json.dump(), race->created_ms},
                        &error)) {
    return fail(api_error(500, "internal", "cannot store the race: " + error));
  }
  if (auto ok = open_host(*race); !ok) {
    store_->delete_race(race->id);
    return fail(ok.error());
  }
  {
    std::lock_guard lock(mutex_);
    creating_.erase(race->id);
    races_[race->id] = race;
    order_.push_back(race->id);
    if (metrics_) metrics_->set_races(static_cast<int>(races_.size()));
  }
  const int worker = race->host->worker();
  spdlog::info("race {} created (track {}, {} agents, solver {}, {})", race->id, race->def.track,
               race->def.agents.size(), solver::to_string(race->def.options.solver),
               worker < 0 ? std::string("planned on the daemon's threads")
                          : "worker " + std::to_string(worker));
  return Created{race->id, true};
}

Json Registry::list_races() const {
  std::vector<std::shared_ptr<Race>> races;
  {
    std::lock_guard lock(mutex_);
    for (const auto& id : order_) {
      if (auto it = races_.find(id); it != races_.end()) races.push_back(it->second);
    }
  }
  Json out = Json::array();
  for (const auto& r : races) {
    Json ids = Json::array();
    for (const auto& a : r->def.agents) ids.push_back(a.spec.id);
    const std::string state = r->state();
    out.push_back({{"race_id", r->id},
                   {"track", r->def.track},
                   {"agents", std::move(ids)},
                   {"created", r->created_ms},
                   {"plans_served", r->plans_served.load()},
                   {"simulation", state}});
  }
  return Json{{"races", std::move(out)}};
}

Expected<Json> Registry::get_race(const std::string& id) const {
  auto r = find(id);
  if (!r) return api_error(404, "not_found", "no race '" + id + "'");
  Json ids = Json::array();
  for (const auto& a : r->def.agents) ids.push_back(a.spec.id);
  const std::string state = r->state();
  return Json{{"race_id", r->id},
              {"track", r->def.track},
              {"agents", std::move(ids)},
              {"created", r->created_ms},
              {"plans_served", r->plans_served.load()},
              {"simulation", state},
              {"log_records", r->log.size()},
              {"definition", r->def_json}};
}

Expected<Json> Registry::delete_race(const std::string& id) {
  std::shared_ptr<Race> r;
  {
    std::lock_guard lock(mutex_);
    auto it = races_.find(id);
    if (it == races_.end()) return api_error(404, "not_found", "no race '" + id + "'");
    r = it->second;
    races_.erase(it);
    order_.erase(std::remove(order_.begin(), order_.end(), id), order_.end());
    if (metrics_) metrics_->set_races(static_cast<int>(races_.size()));
  }
  r->log.close();
  store_->delete_race(id);
  // Its host (planners, simulation thread, the race in its worker) goes with the last request
  // that still holds the race.
  update_sim_gauge();
  spdlog::info("race {} deleted", id);
  return Json{{"deleted", id}};
}

Expected<std::string> Registry::plan(const std::string& id, const Json& body,
                                     std::chrono::steady_clock::time_point started,
                                     std::string_view raw) {
  auto out = plan_unmetered(id, body, started, raw);
  if (!out && metrics_) metrics_->plan_error(out.error().status, out.error().code);
  return out;
}

Expected<std::string> Registry::plan_unmetered(const std::string& id, const Json& body,
                                               std::chrono::steady_clock::time_point started,
                                               std::string_view raw) {
  auto r = find(id);
  if (!r) return api_error(404, "not_found", "no race '" + id + "'");
  if (const std::string state = r->state(); state == "running" || state == "paused") {
    return api_error(409, "race_busy",
                     "the race is being simulated by the daemon: stop or reset it first");
  }
  std::shared_ptr<const solver::Track> track;
  {
    std::lock_guard lock(mutex_);
    track = track_of(r->def.track);
  }
  auto call = parse_plan_request(body, r->def, *track, config_.limits);
  if (!call) return call.error();
  if (r->in_flight.fetch_add(1) >= config_.limits.queue_per_race) {
    --r->in_flight;
    return with_retry_after(
        api_error(429, "too_many_requests",
                  "this race has " + std::to_string(config_.limits.queue_per_race) +
                      " plan requests waiting already"),
        r->host->drain_ms());
  }
  const double deadline_ms = call->request.deadline_ms.value_or(r->def.options.deadline_ms);
  auto answer = r->host->plan(std::move(*call), started, deadline_ms);
  --r->in_flight;
  if (!answer) return answer.error();
  ++r->plans_served;
  // The request as received (it parsed as one JSON object, so it embeds as one) unless it spans
  // lines (the log is JSON lines); the answer as the planner's host wrote it.
  std::string entry;
  entry.reserve(raw.size() + answer->body.size() + 32);
  entry += "{\"request\":";
  if (raw.empty() || raw.find_first_of("\r\n") != std::string_view::npos) {
    entry += body.dump(-1, ' ', false, Json::error_handler_t::replace);
  } else {
    entry += raw;
  }
  entry += ",\"response\":";
  entry += answer->body;
  entry += '}';
  r->log.record("plan", entry);
  if (metrics_) {
    const double latency =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    metrics_->plan_served(answer->planner, latency, answer->solve_ms * 1e-3, answer->status,
                          answer->reason);
  }
  return std::move(answer->body);
}

Expected<Json> Registry::simulate(const std::string& id, const Json& body) {
  auto r = find(id);
  if (!r) return api_error(404, "not_found", "no race '" + id + "'");
  ObjectReader reader(body, "");
  const auto action = reader.string("action", true);
  const auto realtime = reader.boolean("realtime");
  reader.finish();
  if (!reader.ok()) return reader.error();
  static const std::vector<std::string> actions = {"start", "pause", "step", "reset", "stop"};
  if (std::find(actions.begin(), actions.end(), *action) == actions.end()) {
    return api_error(422, "out_of_range", "action is one of start, pause, step, reset, stop",
                     "action");
  }
  if ((*action == "start" || *action == "step") && r->in_flight.load() > 0) {
    return api_error(409, "race_busy", "plan requests are in flight for this race", "action");
  }
  auto state = r->host->simulate(*action, realtime);
  if (!state) return state.error();
  if (*action == "reset") r->log.record("sim_reset", "{}");
  {
    std::lock_guard lock(r->state_mutex);
    r->sim_state = state->value("state", "idle");
  }
  update_sim_gauge();
  return state;
}

Expected<Json> Registry::simulation(const std::string& id) {
  auto r = find(id);
  if (!r) return api_error(404, "not_found", "no race '" + id + "'");
  return r->host->sim_state();
}

Expected<bool> Registry::read_log(const std::string& id, std::int64_t from, std::int64_t limit,
                                  const std::function<bool(const std::string&)>& visit) {
  auto r = find(id);
  if (!r) return api_error(404, "not_found", "no race '" + id + "'");
  return r->log.read(from, limit, visit);
}

Expected<std::int64_t> Registry::watch(const std::string& id, std::shared_ptr<Watcher> w) {
  auto r = find(id);
  if (!r) return api_error(404, "not_found", "no race '" + id + "'");
  return r->log.watch(std::move(w));
}

Expected<std::int64_t> Registry::replay(const std::string& id, std::int64_t from, std::int64_t to,
                                        std::int64_t limit,
                                        const std::function<void(std::string)>& visit) {
  auto r = find(id);
  if (!r) return api_error(404, "not_found", "no race '" + id + "'");
  return r->log.replay(from, to, limit, visit);
}

void Registry::unwatch(const std::string& id, const Watcher* w) {
  if (auto r = find(id)) r->log.unwatch(w);
}

void Registry::on_sim_event(Race& race, SimEvent&& event) {
  if (event.kind == "sim_state") {
    if (auto state = parse_json_body(event.body)) {
      std::lock_guard lock(race.state_mutex);
      race.sim_state = state->value("state", "idle");
    }
    update_sim_gauge();
  }
  race.log.record(event.kind, event.body);
}

void Registry::on_restart(int worker) {
  std::vector<std::shared_ptr<Race>> races;
  {
    std::lock_guard lock(mutex_);
    for (const auto& [id, r] : races_) {
      if (r->host && r->host->worker() == worker) races.push_back(r);
    }
  }
  spdlog::error("solver worker {} died and was restarted; reopening its {} races (cold)", worker,
                races.size());
  for (const auto& r : races) {
    if (auto* host = dynamic_cast<WorkerRace*>(r->host.get())) {
      if (auto ok = host->reopen(); !ok) {
        spdlog::error("race {} could not be reopened: {}", r->id, ok.error().message);
      }
    }
    bool was_simulating;
    {
      std::lock_guard lock(r->state_mutex);
      was_simulating = r->sim_state != "idle";
      r->sim_state = "idle";
    }
    if (was_simulating) {
      r->log.record(
          "sim_state",
          R"({"state":"idle","step":0,"time":0,"realtime":true,"note":"the solver worker restarted; the simulation was lost"})");
    }
  }
  update_sim_gauge();
}

void Registry::update_sim_gauge() {
  if (!metrics_) return;
  std::vector<std::shared_ptr<Race>> races;
  {
    std::lock_guard lock(mutex_);
    for (const auto& [id, r] : races_) races.push_back(r);
  }
  int running = 0;
  for (const auto& r : races) running += r->state() == "running";
  metrics_->set_simulations_running(running);
}

}  // namespace rapid::server
