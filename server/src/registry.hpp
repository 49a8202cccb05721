#pragma once
// The daemon's state: tracks (built-in and uploaded), races and their assignment to solver
// workers, each race's log and watchers. Every mutation is persisted (rapid::store) before it is
// answered. JSON in, JSON text out; HTTP knows nothing of this beyond the calls below.
#include <atomic>
#include <chrono>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "config.hpp"
#include "json_in.hpp"
#include "metrics.hpp"
#include "race_json.hpp"
#include "rapid/store/store.hpp"
#include "worker_pool.hpp"

namespace rapid::server {

// A watch-mode subscriber (a WebSocket session). send() must not block: it queues the message,
// and returns false when the watcher cannot keep up (it is then dropped).
class Watcher {
 public:
  virtual ~Watcher() = default;
  virtual bool send(std::string message) = 0;
};

class Registry {
 public:
  // Opens the store in config.state_dir, starts the workers, reloads tracks and races.
  static Expected<std::unique_ptr<Registry>> open(const ServerConfig& config, std::string exe,
                                                  Metrics* metrics);
  ~Registry();
  void shutdown();  // waits for in-flight work; stops the workers

  const ServerConfig& config() const { return config_; }
  int workers() const { return pool_->size(); }
  int worker_restarts() const { return pool_->restarts(); }
  std::uint64_t plans_skipped() const { return pool_->skipped(); }
  int race_count() const;

  // Tracks.
  Json list_tracks() const;
  Expected<Json> get_track(const std::string& name) const;
  // closed: the upload's ?closed=true|false (unset: the reader decides, docs/tracks.md).
  Expected<Json> upload_track(const std::string& name, const std::string& content_type,
                              const std::string& body, std::optional<bool> closed = {});
  // Races.
  Expected<Json> create_race(const Json& body, std::optional<std::string> fixed_id = {});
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
  Expected<std::string> plan_unmetered(const std::string& id, const Json& body,
                                       std::chrono::steady_clock::time_point started,
                                       std::string_view raw);
  struct Race;
  struct TrackEntry {
    std::shared_ptr<const solver::Track> track;
    bool builtin = false;
    std::string worker_json;  // the track as our JSON format, for the workers
  };
  Registry() = default;
  std::shared_ptr<Race> find(const std::string& id) const;
  std::shared_ptr<const solver::Track> track_of(const std::string& name) const;
  Expected<bool> open_in_worker(Race& race);
  // A request about `race` to its worker (given up on if not started by `start_by`, see
  // WorkerPool::call); reopens the race there once if the worker (restarted) does not know it.
  Expected<WorkerReply> call_race(
      Race& race, Json request, std::optional<std::chrono::steady_clock::time_point> start_by = {});
  // Appends to the race's log and sends `type`'s message to its watchers, in seq order.
  void record(Race& race, const std::string& kind, const std::string& body);
  void on_event(int worker, const Json& header, std::string&& body);
  void on_restart(int worker);
  void reload();
  void update_sim_gauge();

  ServerConfig config_;
  Metrics* metrics_ = nullptr;
  std::unique_ptr<store::Store> store_;
  std::unique_ptr<WorkerPool> pool_;
  mutable std::mutex mutex_;  // tracks_, races_, order_
  std::map<std::string, TrackEntry> tracks_;
  std::map<std::string, std::shared_ptr<Race>> races_;
  std::vector<std::string> order_;  // race ids in creation order
};

}  // namespace rapid::server
