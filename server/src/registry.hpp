#pragma once
// The daemon's state: tracks (built-in and uploaded) and races, each race with its log and
// watchers (race_log.hpp) and its host, where its planners and simulation run (race_host.hpp: the
// daemon's own threads for ipm, a solver worker process for Ipopt). Every mutation is persisted
// (rapid::store) before it is answered. JSON in, JSON text out; HTTP knows nothing of this beyond
// the calls below.
#include <atomic>
#include <chrono>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "admission.hpp"
#include "config.hpp"
#include "json_in.hpp"
#include "metrics.hpp"
#include "race_host.hpp"
#include "race_json.hpp"
#include "race_log.hpp"
#include "rapid/store/store.hpp"
#include "worker_pool.hpp"

namespace rapid::server {

class Registry {
 public:
  // Opens the store in config.state_dir and reloads tracks and races. `exe` is this binary: the
  // solver worker processes (for Ipopt races) run `exe worker`, started when the first such race
  // is opened.
  static Expected<std::unique_ptr<Registry>> open(const ServerConfig& config, std::string exe,
                                                  Metrics* metrics);
  ~Registry();
  void shutdown();  // stops the simulations and the workers

  const ServerConfig& config() const { return config_; }
  // Concurrent solves on the daemon's threads, and the number of worker processes for Ipopt.
  int workers() const { return admission_->slots(); }
  int worker_restarts() const;
  std::uint64_t plans_skipped() const;
  int race_count() const;
  // Tracks.
  Json list_tracks() const;
  Expected<Json> get_track(const std::string& name) const;
  // closed: the upload's ?closed=true|false (unset: the reader decides, docs/tracks.md).
  Expected<Json> upload_track(const std::string& name, const std::string& content_type,
                              const std::string& body, std::optional<bool> closed = {});
  // Races. `id`: the caller's (PUT /api/v1/races/{id}: a plain identifier, else a 400
  // invalid_id naming `id`); none: the daemon makes one. An id that holds a race already is
  // `created` false when the definition is the same (defaults filled in, as GET writes it back),
  // else a 409 race_exists.
  struct Created {
    std::string id;
    bool created = true;
  };
  Expected<Created> create_race(const Json& body, std::optional<std::string> id = {});
  Json list_races() const;
  Expected<Json> get_race(const std::string& id) const;
  Expected<Json> delete_race(const std::string& id);
  // Plans: the answer's JSON text. `started` is when the request arrived (latency metric).
  // `raw`: the body's text as received, logged as is (empty: `body` is dumped instead).
  Expected<std::string> plan(const std::string& id, const Json& body,
                             std::chrono::steady_clock::time_point started,
                             std::string_view raw = {});
  Expected<Json> simulate(const std::string& id, const Json& body);
  Expected<Json> simulation(const std::string& id);
  // The log as JSON lines ({"seq", "kind", ...} each); visit returns false to stop.
  Expected<bool> read_log(const std::string& id, std::int64_t from, std::int64_t limit,
                          const std::function<bool(const std::string& line)>& visit);
  // Watch mode: subscribes `w` to every event from now on and returns the log's last seq at that
  // moment (live events have larger seqs), so the watcher can replay up to it without a gap or an
  // overlap.
  Expected<std::int64_t> watch(const std::string& id, std::shared_ptr<Watcher> w);
  // Watch-mode messages (`"replay": true`) of the log records from..to (inclusive), at most
  // `limit`; returns the last seq visited (from - 1 if none).
  Expected<std::int64_t> replay(const std::string& id, std::int64_t from, std::int64_t to,
                                std::int64_t limit,
                                const std::function<void(std::string message)>& visit);
  void unwatch(const std::string& id, const Watcher* w);

 private:
  struct Race;
  struct TrackEntry {
    std::shared_ptr<const solver::Track> track;
    bool builtin = false;
    std::string worker_json;  // the track as our JSON format, for the workers
  };
  Registry() = default;
  Expected<std::string> plan_unmetered(const std::string& id, const Json& body,
                                       std::chrono::steady_clock::time_point started,
                                       std::string_view raw);
  std::shared_ptr<Race> find(const std::string& id) const;
  std::shared_ptr<const solver::Track> track_of(const std::string& name) const;
  // Makes the race's host: on the daemon's threads, or in the worker with the fewest races.
  Expected<bool> open_host(Race& race);
  WorkerPool* pool();  // started on first use
  void on_sim_event(Race& race, SimEvent&& event);
  void on_restart(int worker);
  void reload();
  void update_sim_gauge();

  ServerConfig config_;
  Metrics* metrics_ = nullptr;
  std::unique_ptr<store::Store> store_;
  std::unique_ptr<Admission> admission_;
  std::atomic<std::uint64_t> skipped_{0};  // plans given up on by the daemon's threads
  std::string exe_;
  mutable std::mutex pool_mutex_;  // pool_'s creation
  std::unique_ptr<WorkerPool> pool_;
  mutable std::mutex mutex_;  // tracks_, races_, order_
  std::map<std::string, TrackEntry> tracks_;
  std::map<std::string, std::shared_ptr<Race>> races_;  // each with its host
  std::set<std::string> creating_;                      // ids of races being created
  std::vector<std::string> order_;                      // race ids in creation order
};

}  // namespace rapid::server
