#include "worker_pool.hpp"

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstring>
#include <future>

#include "frame.hpp"

extern char** environ;

namespace rapid::server {

std::string self_exe() {
  char buf[4096];
  const ssize_t n = ::readlink("/proc/self/exe", buf, sizeof buf - 1);
  if (n <= 0) return {};
  buf[n] = '\0';
  return buf;
}

struct WorkerPool::Pending {
  std::promise<Expected<wire::Reply>> promise;
  std::chrono::steady_clock::time_point sent;
  bool plan = false;  // a plan request: its time feeds the worker's time per request
};

struct WorkerPool::Worker {
  int index = 0;
  pid_t pid = -1;
  int fd = -1;
  std::mutex write_mutex;
  std::mutex pending_mutex;
  std::map<std::uint64_t, std::shared_ptr<Pending>> pending;
  std::atomic<int> in_flight{0};
  // The worker's time per request, a moving average (the reader's); 0 before the first answer.
  std::atomic<double> service_ms{0};
  std::chrono::steady_clock::time_point last_reply;  // the reader's only
  std::thread reader;
  std::mutex spawn_mutex;
  std::condition_variable spawned;
  bool alive = false;
};

WorkerPool::WorkerPool(int workers, std::string exe, int queue_limit, EventHandler on_event,
                       RestartHandler on_restart, RaceDoneHandler on_race_done)
    : exe_(std::move(exe)),
      queue_limit_(queue_limit),
      on_event_(std::move(on_event)),
      on_restart_(std::move(on_restart)),
      on_race_done_(std::move(on_race_done)) {
  for (int k = 0; k < workers; ++k) {
    auto w = std::make_unique<Worker>();
    w->index = k;
    spawn(*w);
    workers_.push_back(std::move(w));
  }
  for (int k = 0; k < workers; ++k) {
    workers_[static_cast<std::size_t>(k)]->reader = std::thread([this, k] { reader(k); });
  }
}

WorkerPool::~WorkerPool() {
  shutdown();
}

void WorkerPool::spawn(Worker& w) {
  int fds[2];
  if (::socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, fds) != 0) {
    std::lock_guard lock(w.spawn_mutex);
    w.alive = false;
    return;
  }
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_adddup2(&actions, fds[1], 3);  // dup2 clears CLOEXEC on fd 3
  const std::string fd_arg = "3";
  std::vector<char*> argv = {const_cast<char*>(exe_.c_str()), const_cast<char*>("worker"),
                             const_cast<char*>("--fd"), const_cast<char*>(fd_arg.c_str()), nullptr};
  pid_t pid = -1;
  const int rc = posix_spawn(&pid, exe_.c_str(), &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  ::close(fds[1]);
  std::lock_guard lock(w.spawn_mutex);
  if (rc != 0) {
    ::close(fds[0]);
    w.alive = false;
    return;
  }
  w.pid = pid;
  if (stopping_) {
    // shutdown() ran while this worker was spawned (a respawn): it would never close this
    // channel. The child reads EOF and exits; the reader reaps it.
    ::close(fds[0]);
    w.alive = false;
    return;
  }
  w.fd = fds[0];
  w.alive = true;
}

int WorkerPool::pid(int worker) const {
  Worker& w = *workers_[static_cast<std::size_t>(worker)];
  std::lock_guard lock(w.spawn_mutex);
  return w.alive ? static_cast<int>(w.pid) : -1;
}

int WorkerPool::in_flight(int worker) const {
  return workers_[static_cast<std::size_t>(worker)]->in_flight.load();
}

double WorkerPool::expected_answer_ms(int worker) const {
  const Worker& w = *workers_[static_cast<std::size_t>(worker)];
  const int ahead = w.in_flight.load();
  return ahead <= 0 ? 0.0 : (ahead + 1) * w.service_ms.load();
}

double WorkerPool::drain_ms(int worker) const {
  const Worker& w = *workers_[static_cast<std::size_t>(worker)];
  return std::max(1.0, w.in_flight.load() * w.service_ms.load());
}

Expected<wire::Reply> WorkerPool::call(
    int worker, const wire::Request& request, std::chrono::milliseconds timeout,
    std::optional<std::chrono::steady_clock::time_point> start_by) {
  if (stopping_) return api_error(503, "overloaded", "the daemon is shutting down");
  Worker& w = *workers_[static_cast<std::size_t>(worker)];
  if (w.in_flight.load() >= queue_limit_) {
    return with_retry_after(
        api_error(503, "overloaded", "the solver worker's queue is full; retry later"),
        drain_ms(worker));
  }
  auto pending = std::make_shared<Pending>();
  pending->plan = std::holds_alternative<wire::Plan>(request);
  auto future = pending->promise.get_future();
  std::uint64_t id = 0;
  bool written = false;
  {
    // Ids are taken in write order, so a worker's oldest pending request is the one it is on.
    std::lock_guard lock(w.write_mutex);
    id = next_id_++;
    const Frame frame = wire::encode(id, request);
    {
      std::lock_guard pending_lock(w.pending_mutex);
      w.pending[id] = pending;
    }
    ++w.in_flight;
    int fd;
    {
      std::lock_guard spawn_lock(w.spawn_mutex);
      fd = w.alive ? w.fd : -1;
    }
    pending->sent = std::chrono::steady_clock::now();
    written = fd >= 0 && write_frame(fd, frame.header, frame.body);
  }
  if (!written) {
    std::lock_guard lock(w.pending_mutex);
    if (w.pending.erase(id) != 0) --w.in_flight;
    return api_error(503, "worker_restarted", "the solver worker is restarting; retry");
  }
  // A request given up on stays pending (and counted) until the worker answers it, so
  // expected_answer_ms and the queue limit see the worker's real queue; its answer is dropped.
  if (start_by && future.wait_until(*start_by) != std::future_status::ready) {
    bool started;
    {
      std::lock_guard lock(w.pending_mutex);
      started = w.pending.count(id) == 0 || w.pending.begin()->first == id;
    }
    if (!started) {
      return with_retry_after(
          api_error(503, "overloaded",
                    "the solver worker had not started this plan by its deadline; retry later"),
          drain_ms(worker));
    }
  }
  if (future.wait_for(timeout) != std::future_status::ready) {
    return with_retry_after(api_error(503, "overloaded",
                                      "no answer from the solver worker within " +
                                          std::to_string(timeout.count()) + " ms"),
                            drain_ms(worker));
  }
  auto reply = future.get();
  if (!reply || !reply->error) return reply;
  if (reply->skipped) return with_retry_after(*reply->error, drain_ms(worker));
  if (reply->not_open) return api_error(503, kRaceNotOpen, reply->error->message);
  return *reply->error;
}

void WorkerPool::reader(int index) {
  Worker& w = *workers_[static_cast<std::size_t>(index)];
  for (;;) {
    int fd;
    {
      std::lock_guard lock(w.spawn_mutex);
      fd = w.alive ? w.fd : -1;
    }
    Frame frame;
    while (fd >= 0 && read_frame(fd, &frame)) {
      auto message = wire::decode_from_worker(frame);
      if (!message) continue;  // cannot happen: the worker is this executable
      if (auto* event = std::get_if<wire::Event>(&*message)) {
        if (on_event_) on_event_(index, std::move(*event));
        continue;
      }
      if (auto* done = std::get_if<wire::RaceDone>(&*message)) {
        if (on_race_done_) on_race_done_(index, *done);
        continue;
      }
      auto& reply = std::get<wire::Reply>(*message);
      const std::uint64_t id = reply.id;
      std::shared_ptr<Pending> p;
      {
        std::lock_guard lock(w.pending_mutex);
        auto it = w.pending.find(id);
        if (it != w.pending.end()) {
          p = it->second;
          w.pending.erase(it);
          --w.in_flight;
        }
      }
      const bool skipped = reply.skipped;
      if (skipped) ++skipped_;
      if (!p) continue;
      // The worker answers in order: this request kept it busy from when it was sent or the
      // previous answer came, whichever is later. Only solved plans are averaged (opening a race
      // builds its track, once; a skipped plan took no solve and would make the worker look
      // faster than it is to admission).
      const auto now = std::chrono::steady_clock::now();
      const double busy_ms =
          std::chrono::duration<double, std::milli>(now - std::max(p->sent, w.last_reply)).count();
      w.last_reply = now;
      if (p->plan && !skipped) {
        const double average = w.service_ms.load();
        w.service_ms = average == 0 ? busy_ms : 0.9 * average + 0.1 * busy_ms;
      }
      p->promise.set_value(std::move(reply));
    }
    // The channel is closed: the worker died, or we are stopping.
    {
      std::lock_guard lock(w.pending_mutex);
      for (auto& [id, p] : w.pending) {
        p->promise.set_value(api_error(
            503, "worker_restarted",
            "the solver worker died while answering; it is restarted (planners cold): retry"));
      }
      w.in_flight -= static_cast<int>(w.pending.size());
      w.pending.clear();
    }
    {
      std::lock_guard lock(w.write_mutex);
      std::lock_guard spawn_lock(w.spawn_mutex);
      if (w.fd >= 0) ::close(w.fd);
      w.fd = -1;
      w.alive = false;
    }
    pid_t pid;
    {
      std::lock_guard spawn_lock(w.spawn_mutex);
      pid = w.pid;
    }
    if (pid > 0) {
      int status = 0;
      ::waitpid(pid, &status, 0);
      std::lock_guard spawn_lock(w.spawn_mutex);
      w.pid = -1;
    }
    if (stopping_) return;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));  // no respawn storm
    {
      std::lock_guard lock(w.write_mutex);
      spawn(w);
    }
    ++restarts_;
    if (on_restart_) std::thread([this, index] { on_restart_(index); }).detach();
  }
}

void WorkerPool::shutdown(bool kill) {
  if (stopping_.exchange(true)) return;
  for (auto& w : workers_) {
    std::lock_guard lock(w->spawn_mutex);
    if (kill && w->pid > 0) ::kill(w->pid, SIGKILL);  // not reaped yet: still our child
    if (w->fd >= 0) ::shutdown(w->fd, SHUT_RDWR);
  }
  for (auto& w : workers_) {
    if (w->reader.joinable()) w->reader.join();
  }
}

}  // namespace rapid::server
