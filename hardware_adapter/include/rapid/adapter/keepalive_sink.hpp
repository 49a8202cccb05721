#pragma once
// A setpoint keep-alive around a waypoint sink: the Crazyflie firmware levels after 500 ms
// without a streamed setpoint and cuts the motors after 2 s, so the stream must not depend on the
// control loop being on time. The control loop sends each period as before (passed through at
// once); a thread of this sink re-sends a drone's last waypoint whenever none went out for
// `keepalive_s`, i.e. while the loop is stalled (a late daemon answer, a starved process) the
// drone holds at its last commanded point: it never continues along a stale plan, and the stream
// has no gap much longer than keepalive_s.
//
// A drone's keep-alive starts with its first send and stops for good before its land (so no
// setpoint follows notify_setpoints_stop) and before an emergency stop. Calls into the wrapped
// sink are serialized: the wrapped sink needs no thread safety of its own.
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "rapid/adapter/sink.hpp"

namespace rapid::adapter {

class KeepaliveSink : public WaypointSink {
 public:
  // `inner` outlives this sink. keepalive_s > 0.
  KeepaliveSink(WaypointSink* inner, double keepalive_s);
  ~KeepaliveSink() override;
  KeepaliveSink(const KeepaliveSink&) = delete;
  KeepaliveSink& operator=(const KeepaliveSink&) = delete;

  const char* kind() const override { return inner_->kind(); }
  bool takeoff(const std::vector<std::string>& frames, double height, double duration) override;
  void send(const std::string& frame, const Waypoint& waypoint) override;
  bool land(const std::vector<std::string>& frames, double duration) override;
  void emergency() override;

  long repeats() const { return repeats_.load(); }  // waypoints re-sent by the keep-alive
  double longest_gap_s() const;                     // the longest time the loop sent nothing

 private:
  using Clock = std::chrono::steady_clock;
  struct Stream {
    Waypoint last;
    Clock::time_point sent;       // the last send, ours or the loop's
    Clock::time_point loop_sent;  // the loop's last send
    bool active = true;
    bool repeating = false;  // in a stall (logged once per stall)
  };
  void run();

  WaypointSink* inner_;
  const std::chrono::nanoseconds keepalive_;
  mutable std::mutex mutex_;  // guards streams_, stopping_, longest_gap_ and every inner_ call
  std::condition_variable wake_;
  std::map<std::string, Stream> streams_;
  double longest_gap_ = 0;
  bool stopping_ = false;
  std::atomic<long> repeats_{0};
  std::thread thread_;
};

}  // namespace rapid::adapter
