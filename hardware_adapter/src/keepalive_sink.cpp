#include "rapid/adapter/keepalive_sink.hpp"

#include <algorithm>

#include <spdlog/spdlog.h>

namespace rapid::adapter {

KeepaliveSink::KeepaliveSink(WaypointSink* inner, double keepalive_s)
    : inner_(inner),
      keepalive_(std::chrono::duration_cast<std::chrono::nanoseconds>(
          std::chrono::duration<double>(keepalive_s))) {
  thread_ = std::thread([this] { run(); });
}

KeepaliveSink::~KeepaliveSink() {
  {
    std::lock_guard lock(mutex_);
    stopping_ = true;
  }
  wake_.notify_all();
  thread_.join();
}

bool KeepaliveSink::takeoff(const std::vector<std::string>& frames, double height,
                            double duration) {
  std::lock_guard lock(mutex_);
  return inner_->takeoff(frames, height, duration);
}

void KeepaliveSink::send(const std::string& frame, const Waypoint& waypoint) {
  std::lock_guard lock(mutex_);
  auto [it, fresh] = streams_.try_emplace(frame);
  Stream& s = it->second;
  if (!s.active) return;  // landed or stopped: nothing is streamed to it any more
  const auto now = Clock::now();
  if (!fresh) {
    longest_gap_ = std::max(longest_gap_, std::chrono::duration<double>(now - s.loop_sent).count());
  }
  if (s.repeating) {
    spdlog::info("{}: the control loop is back after {:.0f} ms", frame,
                 std::chrono::duration<double, std::milli>(now - s.loop_sent).count());
  }
  inner_->send(frame, waypoint);
  s.last = waypoint;
  s.sent = s.loop_sent = now;
  s.repeating = false;
}

bool KeepaliveSink::land(const std::vector<std::string>& frames, double duration) {
  std::lock_guard lock(mutex_);
  for (const auto& f : frames) streams_[f].active = false;  // before notify_setpoints_stop
  return inner_->land(frames, duration);
}

void KeepaliveSink::emergency() {
  std::lock_guard lock(mutex_);
  for (auto& [f, s] : streams_) s.active = false;
  inner_->emergency();
}

double KeepaliveSink::longest_gap_s() const {
  std::lock_guard lock(mutex_);
  return longest_gap_;
}

void KeepaliveSink::run() {
  std::unique_lock lock(mutex_);
  // Checked at a third of the keep-alive: a stream's gap stays under ~4/3 keepalive_s.
  const auto tick = keepalive_ / 3;
  while (!stopping_) {
    wake_.wait_for(lock, tick, [&] { return stopping_; });
    if (stopping_) return;
    const auto now = Clock::now();
    for (auto& [frame, s] : streams_) {
      if (!s.active || now - s.sent < keepalive_) continue;
      if (!s.repeating) {
        spdlog::warn(
            "{}: no setpoint from the control loop for {:.0f} ms: repeating its last "
            "waypoint (hold) until it is back",
            frame, std::chrono::duration<double, std::milli>(now - s.loop_sent).count());
        s.repeating = true;
      }
      inner_->send(frame, s.last);
      s.sent = now;
      ++repeats_;
    }
  }
}

}  // namespace rapid::adapter
