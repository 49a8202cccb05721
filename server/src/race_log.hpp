#pragma once
// One race's log (records in the store, rapid::store) and its watchers (WebSocket sessions in
// watch mode): every record is appended, then sent to the watchers, in seq order. Thread-safe.
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "api_error.hpp"
#include "rapid/store/store.hpp"

namespace rapid::server {

// A watch-mode subscriber. send() must not block: it queues the message, and returns false when
// the watcher cannot keep up (it is then dropped).
class Watcher {
 public:
  virtual ~Watcher() = default;
  virtual bool send(std::string message) = 0;
};

class RaceLog {
 public:
  RaceLog(store::Store* store, std::string race) : store_(store), race_(std::move(race)) {}

  // Appends (committed before it returns) and sends the watch message ("plan" records as
  // "plan_served") to the watchers. A record that cannot be appended is reported in the daemon's
  // log, never sent.
  void record(const std::string& kind, const std::string& body);
  // Subscribes `w` to every record from now on; returns the log's last seq at that moment (live
  // records have larger seqs), so the watcher can replay up to it without a gap or an overlap.
  std::int64_t watch(std::shared_ptr<Watcher> w);
  void unwatch(const Watcher* w);
  // The race was deleted: no more records; the watchers are told (race_deleted) and dropped.
  void close();
  std::int64_t size() const { return store_->log_size(race_); }

  // The records as JSON lines ({"seq", "kind", ...}); visit returns false to stop.
  Expected<bool> read(std::int64_t from, std::int64_t limit,
                      const std::function<bool(const std::string& line)>& visit) const;
  // Watch-mode messages ("replay": true) of the records from..to (inclusive), at most `limit`;
  // returns the last seq visited (from - 1 if none).
  Expected<std::int64_t> replay(std::int64_t from, std::int64_t to, std::int64_t limit,
                                const std::function<void(std::string message)>& visit) const;

 private:
  store::Store* store_;
  const std::string race_;
  std::mutex mutex_;  // record order, watchers_, closed_
  std::vector<std::shared_ptr<Watcher>> watchers_;
  bool closed_ = false;
};

}  // namespace rapid::server
