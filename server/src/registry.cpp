#include "registry.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "rapid/io/track_files.hpp"
#include "rapid/sim/builtin_tracks.hpp"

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

// The worker reads the same clock (CLOCK_MONOTONIC).
std::int64_t monotonic_ns(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(t.time_since_epoch()).count();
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

// `{"a":1}` with `"seq":N,` (and more) inserted after the brace.
std::string with_prefix(const std::string& prefix, const std::string& body) {
  if (body.size() <= 2) return "{" + prefix + "}";
  return "{" + prefix + "," + body.substr(1);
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
  std::string id;
  RaceDef def;
  Json def_json;
  std::int64_t created_ms = 0;
  int worker = 0;
  std::atomic<int> in_flight{0};
  std::atomic<std::int64_t> plans_served{0};
  std::mutex mutex;  // log order, watchers, sim state
  std::string sim_state = "idle";
  std::vector<std::shared_ptr<Watcher>> watchers;
  bool deleted = false;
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
  if (workers <= 0) workers = std::max(1u, std::thread::hardware_concurrency());
  Registry* self = r.get();
  r->pool_ = std::make_unique<WorkerPool>(
      workers, std::move(exe), config.limits.queue_per_worker,
      [self](int w, const Json& h, std::string&& b) { self->on_event(w, h, std::move(b)); },
      [self](int w) { self->on_restart(w); });
  r->reload();
  return r;
}

Registry::~Registry() {
  shutdown();
}

void Registry::shutdown() {
  if (pool_) pool_->shutdown();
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
    auto race = std::make_shared<Race>();
    race->id = rec.id;
    race->def = std::move(*def);
    race->def_json = race_def_json(race->def);
    race->created_ms = rec.created_ms;
    race->worker = static_cast<int>(order_.size()) % pool_->size();
    if (auto ok = open_in_worker(*race); !ok) {
      spdlog::error("stored race {} cannot be opened: {}", rec.id, ok.error().message);
      continue;
    }
    {
      // The workers' reader threads (a worker restart) may look races up meanwhile.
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

Expected<bool> Registry::open_in_worker(Race& race) {
  std::string track_json;
  {
    std::lock_guard lock(mutex_);  // an upload may be inserting into tracks_
    const auto it = tracks_.find(race.def.track);
    if (it == tracks_.end()) return api_error(500, "internal", "track vanished");
    track_json = it->second.worker_json;
  }
  Json request = {
      {"op", "open_race"}, {"race", race.id}, {"definition", race.def_json}, {"track", track_json}};
  auto reply = pool_->call(race.worker, std::move(request),
                           std::chrono::milliseconds(config_.limits.request_timeout_ms));
  if (!reply) return reply.error();
  return true;
}

Expected<WorkerReply> Registry::call_race(
    Race& race, Json request, std::optional<std::chrono::steady_clock::time_point> start_by) {
  const auto timeout = std::chrono::milliseconds(config_.limits.request_timeout_ms);
  auto reply = pool_->call(race.worker, request, timeout, start_by);
  if (reply || reply.error().code != "race_not_open") return reply;
  // The worker was restarted and has not reopened this race yet: open it now and ask again.
  if (auto ok = open_in_worker(race); !ok) {
    return api_error(503, "worker_restarted", "the solver worker is restarting; retry");
  }
  reply = pool_->call(race.worker, std::move(request), timeout, start_by);
  if (!reply && reply.error().code == "race_not_open") {
    return api_error(503, "worker_restarted", "the solver worker is restarting; retry");
  }
  return reply;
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

Expected<Json> Registry::create_race(const Json& body, std::optional<std::string> fixed_id) {
  auto def = parse_race_def(body, config_.limits, [this](const std::string& n) {
    std::lock_guard lock(mutex_);
    return track_of(n);
  });
  if (!def) return def.error();
  auto race = std::make_shared<Race>();
  race->def = std::move(*def);
  race->def_json = race_def_json(race->def);
  race->created_ms = now_ms();
  {
    std::lock_guard lock(mutex_);
    if (static_cast<int>(races_.size()) >= config_.limits.max_races) {
      return api_error(422, "out_of_range",
                       "the daemon holds " + std::to_string(config_.limits.max_races) +
                           " races already: delete some",
                       "");
    }
    do {
      race->id = fixed_id ? *fixed_id : new_race_id();
    } while (!fixed_id && races_.count(race->id) != 0);
    if (races_.count(race->id) != 0) return api_error(409, "race_exists", "race exists");
    // The worker with the fewest races.
    std::vector<int> load(static_cast<std::size_t>(pool_->size()), 0);
    for (const auto& [id, r] : races_) ++load[static_cast<std::size_t>(r->worker)];
    race->worker = static_cast<int>(std::min_element(load.begin(), load.end()) - load.begin());
    races_[race->id] = race;  // reserved; removed again below on failure
  }
  auto fail = [&](ApiError e) -> Expected<Json> {
    std::lock_guard lock(mutex_);
    races_.erase(race->id);
    return e;
  };
  std::string error;
  if (!store_->put_race(store::RaceRecord{race->id, race->def_json.dump(), race->created_ms},
                        &error)) {
    return fail(api_error(500, "internal", "cannot store the race: " + error));
  }
  if (auto ok = open_in_worker(*race); !ok) {
    store_->delete_race(race->id);
    return fail(ok.error());
  }
  {
    std::lock_guard lock(mutex_);
    order_.push_back(race->id);
    if (metrics_) metrics_->set_races(static_cast<int>(races_.size()));
  }
  spdlog::info("race {} created (track {}, {} agents, solver {}, worker {})", race->id,
               race->def.track, race->def.agents.size(),
               solver::to_string(race->def.options.solver), race->worker);
  return Json{{"race_id", race->id}};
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
    std::string state;
    {
      std::lock_guard lock(r->mutex);
      state = r->sim_state;
    }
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
  std::string state;
  {
    std::lock_guard lock(r->mutex);
    state = r->sim_state;
  }
  return Json{{"race_id", r->id},
              {"track", r->def.track},
              {"agents", std::move(ids)},
              {"created", r->created_ms},
              {"plans_served", r->plans_served.load()},
              {"simulation", state},
              {"log_records", store_->log_size(r->id)},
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
  std::vector<std::shared_ptr<Watcher>> watchers;
  {
    std::lock_guard lock(r->mutex);
    r->deleted = true;
    watchers.swap(r->watchers);
  }
  store_->delete_race(id);
  pool_->call(r->worker, Json{{"op", "close_race"}, {"race", id}},
              std::chrono::milliseconds(config_.limits.request_timeout_ms));
  for (auto& w : watchers) w->send(R"({"type":"race_deleted"})");
  update_sim_gauge();
  spdlog::info("race {} deleted", id);
  return Json{{"deleted", id}};
}

void Registry::record(Race& race, const std::string& kind, const std::string& body) {
  std::lock_guard lock(race.mutex);
  if (race.deleted) return;
  std::string error;
  const std::int64_t seq = store_->append_log(race.id, kind, body, &error);
  if (seq <= 0) {
    spdlog::error("race {}: log append failed ({}): the {} record is not kept", race.id, error,
                  kind);
    return;
  }
  if (race.watchers.empty()) return;
  const std::string type = kind == "plan" ? "plan_served" : kind;
  const std::string message =
      with_prefix("\"type\":\"" + type + "\",\"seq\":" + std::to_string(seq), body);
  auto& ws = race.watchers;
  ws.erase(std::remove_if(ws.begin(), ws.end(),
                          [&](const std::shared_ptr<Watcher>& w) { return !w->send(message); }),
           ws.end());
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
  {
    std::lock_guard lock(r->mutex);
    if (r->sim_state == "running" || r->sim_state == "paused") {
      return api_error(409, "race_busy",
                       "the race is being simulated by the daemon: stop or reset it first");
    }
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
        pool_->drain_ms(r->worker));
  }
  // Admission, for a plan with a deadline: one that its busy worker is expected to answer only
  // after the deadline (its queue times the recent time per plan) is refused now: queued, it
  // would be a fallback at best, and the solves that can still be on time would wait behind it
  // (an idle worker starts it at once, and the solver keeps to the deadline). One that the
  // worker has not started by deadline + limits.deadline_margin_ms is answered 503 then (the
  // worker's answer, when it comes, is dropped). A started plan is waited for: the solver keeps
  // to what is left of the deadline.
  const double deadline_ms = call->request.deadline_ms.value_or(r->def.options.deadline_ms);
  std::optional<std::chrono::steady_clock::time_point> start_by;
  if (deadline_ms > 0) {
    const double expected_ms = pool_->expected_answer_ms(r->worker);
    if (expected_ms > deadline_ms) {
      --r->in_flight;
      // Retry when the worker's queue has shrunk enough for a plan to be on time.
      return with_retry_after(
          api_error(503, "overloaded",
                    "the solver worker would answer in ~" +
                        std::to_string(static_cast<long>(expected_ms)) +
                        " ms, after this plan's deadline of " +
                        std::to_string(static_cast<long>(deadline_ms)) + " ms; retry later"),
          std::max(1.0, expected_ms - deadline_ms));
    }
    start_by = started + std::chrono::microseconds(static_cast<long>(deadline_ms * 1000)) +
               std::chrono::milliseconds(config_.limits.deadline_margin_ms);
  }
  // The deadline counts from the request's arrival (its headers read): the worker subtracts the
  // time since then from the solver's budget.
  Json request = {{"op", "plan"},
                  {"race", r->id},
                  {"call", plan_call_json(*call)},
                  {"queued_ns", monotonic_ns(started)}};
  // The worker skips a plan it would only start after start_by (this call has answered 503 by
  // then): under overload its time goes to plans that can still be on time.
  if (start_by) request["start_by_ns"] = monotonic_ns(*start_by);
  auto reply = call_race(*r, std::move(request), start_by);
  --r->in_flight;
  if (!reply) return reply.error();
  ++r->plans_served;
  // The request as received (it parsed as one JSON object, so it embeds as one) unless it spans
  // lines (the log is JSON lines); the answer as the worker wrote it.
  std::string entry = "{\"request\":";
  if (raw.empty() || raw.find_first_of("\r\n") != std::string_view::npos) {
    entry += body.dump(-1, ' ', false, Json::error_handler_t::replace);
  } else {
    entry += raw;
  }
  entry += ",\"response\":";
  entry += reply->body;
  entry += '}';
  record(*r, "plan", entry);
  if (metrics_) {
    const double latency =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    metrics_->plan_served(reply->header.value("planner", ""), latency,
                          reply->header.value("solve_ms", 0.0) * 1e-3,
                          reply->header.value("status", ""), reply->header.value("reason", ""));
  }
  return std::move(reply->body);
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
  Json request = {{"op", "simulate"}, {"race", r->id}, {"action", *action}};
  if (realtime) request["realtime"] = *realtime;
  auto reply = call_race(*r, std::move(request));
  if (!reply) return reply.error();
  if (*action == "reset") record(*r, "sim_reset", "{}");
  auto state = parse_json_body(reply->body);
  if (!state) return api_error(500, "internal", "worker answered no state");
  {
    std::lock_guard lock(r->mutex);
    r->sim_state = state->value("state", "idle");
  }
  update_sim_gauge();
  return *state;
}

Expected<Json> Registry::simulation(const std::string& id) {
  auto r = find(id);
  if (!r) return api_error(404, "not_found", "no race '" + id + "'");
  auto reply = call_race(*r, Json{{"op", "sim_state"}, {"race", r->id}});
  if (!reply) return reply.error();
  auto state = parse_json_body(reply->body);
  if (!state) return api_error(500, "internal", "worker answered no state");
  return *state;
}

Expected<bool> Registry::read_log(const std::string& id, std::int64_t from, std::int64_t limit,
                                  const std::function<bool(const std::string&)>& visit) {
  auto r = find(id);
  if (!r) return api_error(404, "not_found", "no race '" + id + "'");
  std::string error;
  const bool ok = store_->read_log(
      id, std::max<std::int64_t>(from, 1), limit,
      [&](std::int64_t seq, std::string_view kind, std::string_view body) {
        return visit(with_prefix(
            "\"seq\":" + std::to_string(seq) + ",\"kind\":\"" + std::string(kind) + "\"",
            std::string(body)));
      },
      &error);
  if (!ok) return api_error(500, "internal", "cannot read the log: " + error);
  return true;
}

Expected<std::int64_t> Registry::watch(const std::string& id, std::shared_ptr<Watcher> w) {
  auto r = find(id);
  if (!r) return api_error(404, "not_found", "no race '" + id + "'");
  // Under the race's lock no record is appended: every later record reaches the watcher live.
  std::lock_guard lock(r->mutex);
  const std::int64_t last = store_->log_size(id);
  r->watchers.push_back(std::move(w));
  return last;
}

Expected<std::int64_t> Registry::replay(const std::string& id, std::int64_t from, std::int64_t to,
                                        std::int64_t limit,
                                        const std::function<void(std::string)>& visit) {
  auto r = find(id);
  if (!r) return api_error(404, "not_found", "no race '" + id + "'");
  std::int64_t last = from - 1;
  std::string error;
  const bool ok = store_->read_log(
      id, from, std::min(limit, to - from + 1),
      [&](std::int64_t seq, std::string_view kind, std::string_view body) {
        if (seq > to) return false;
        const std::string type = kind == "plan" ? "plan_served" : std::string(kind);
        visit(with_prefix(
            "\"type\":\"" + type + "\",\"seq\":" + std::to_string(seq) + ",\"replay\":true",
            std::string(body)));
        last = seq;
        return true;
      },
      &error);
  if (!ok) return api_error(500, "internal", "cannot read the log: " + error);
  return last;
}

void Registry::unwatch(const std::string& id, const Watcher* w) {
  auto r = find(id);
  if (!r) return;
  std::lock_guard lock(r->mutex);
  auto& ws = r->watchers;
  ws.erase(std::remove_if(ws.begin(), ws.end(),
                          [&](const std::shared_ptr<Watcher>& x) { return x.get() == w; }),
           ws.end());
}

void Registry::on_event(int /*worker*/, const Json& header, std::string&& body) {
  auto r = find(header.value("race", ""));
  if (!r) return;
  const std::string event = header.value("event", "");
  if (event == "sim_state") {
    auto state = parse_json_body(body);
    if (state) {
      std::lock_guard lock(r->mutex);
      r->sim_state = state->value("state", "idle");
    }
    update_sim_gauge();
  }
  if (event == "sim_step" || event == "sim_state") record(*r, event, body);
}

void Registry::on_restart(int worker) {
  std::vector<std::shared_ptr<Race>> races;
  {
    std::lock_guard lock(mutex_);
    for (const auto& [id, r] : races_) {
      if (r->worker == worker) races.push_back(r);
    }
  }
  spdlog::error("solver worker {} died and was restarted; reopening its {} races (cold)", worker,
                races.size());
  for (const auto& r : races) {
    if (auto ok = open_in_worker(*r); !ok) {
      spdlog::error("race {} could not be reopened: {}", r->id, ok.error().message);
    }
    bool was_simulating;
    {
      std::lock_guard lock(r->mutex);
      was_simulating = r->sim_state != "idle";
      r->sim_state = "idle";
    }
    if (was_simulating) {
      record(
          *r, "sim_state",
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
  for (const auto& r : races) {
    std::lock_guard lock(r->mutex);
    running += r->sim_state == "running";
  }
  metrics_->set_simulations_running(running);
}

}  // namespace rapid::server
