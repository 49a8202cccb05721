#pragma once
// The daemon's side of its solver worker processes (worker.hpp; for races solved with Ipopt),
// and `rapid tournament --jobs`'s (tournament_workers.hpp): spawns them (this executable,
// `rapid worker`), sends worker_protocol.hpp requests, matches replies, delivers events, and
// respawns a worker that died (its races' planners restart cold). Thread-safe.
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "api_error.hpp"
#include "worker_protocol.hpp"

namespace rapid::server {

inline constexpr const char* kRaceNotOpen = "race_not_open";

// This executable's path (/proc/self/exe; empty if unknown): the `exe` of the workers.
std::string self_exe();

class WorkerPool {
 public:
  // Events: (worker, event). Restarts: (worker) after a respawn, from a thread of its own.
  using EventHandler = std::function<void(int, wire::Event&&)>;
  using RestartHandler = std::function<void(int)>;
  // A RunRaces's progress: (worker, race finished).
  using RaceDoneHandler = std::function<void(int, const wire::RaceDone&)>;

  // `exe`: the rapid binary; each worker runs `exe worker --fd 3`. Handlers run on the pool's
  // reader threads (one per worker), except on_restart.
  WorkerPool(int workers, std::string exe, int queue_limit, EventHandler on_event,
             RestartHandler on_restart, RaceDoneHandler on_race_done = {});
  ~WorkerPool();
  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;

  int size() const { return static_cast<int>(workers_.size()); }
  // The worker's process id now (-1 while it is dead or could not be started).
  int pid(int worker) const;
  // Requests sent to the worker and not answered yet, including those whose caller stopped
  // waiting (the worker still has them queued).
  int in_flight(int worker) const;
  int restarts() const { return restarts_.load(); }
  // Plans the workers skipped: given up on by the daemon (not started by their start_by_ns).
  std::uint64_t skipped() const { return skipped_.load(); }
  // How long a plan sent now would take to be answered [ms]: it and the requests ahead of it
  // times the worker's recent time per plan (a moving average over about the last 10 plans). 0
  // when the worker is idle (the plan starts at once) or has answered no plan yet.
  double expected_answer_ms(int worker) const;
  // How long until the worker has answered what it has now [ms] (the Retry-After of its
  // refusals): the requests in it times its time per plan; at least 1 ms.
  double drain_ms(int worker) const;

  // Sends `request` and waits for the reply (ok: reply.error is empty). Errors: 503 overloaded (the
  // worker's queue is full, no reply within `timeout`, or the worker had not started the request
  // by `start_by`: the request then stays counted in flight until the worker answers it, and the
  // answer is dropped), 503 worker_restarted (the worker died while answering: it is respawned),
  // or the worker's own error reply; kRaceNotOpen when the worker does not hold the race (it
  // was restarted: the caller opens the race again).
  Expected<wire::Reply> call(int worker, const wire::Request& request,
                             std::chrono::milliseconds timeout,
                             std::optional<std::chrono::steady_clock::time_point> start_by = {});

  // Stops accepting calls, closes the channels, waits for the workers to exit. kill: SIGKILL
  // them first (a tournament that failed does not wait for the others' races).
  void shutdown(bool kill = false);

 private:
  struct Pending;
  struct Worker;
  void spawn(Worker& w);
  void reader(int index);

  std::string exe_;
  int queue_limit_;
  EventHandler on_event_;
  RestartHandler on_restart_;
  RaceDoneHandler on_race_done_;
  std::vector<std::unique_ptr<Worker>> workers_;
  std::atomic<std::uint64_t> next_id_{1};
  std::atomic<int> restarts_{0};
  std::atomic<std::uint64_t> skipped_{0};
  std::atomic<bool> stopping_{false};
};

}  // namespace rapid::server
