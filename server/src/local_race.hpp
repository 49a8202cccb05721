#pragma once
// A race planned on the daemon's own threads (its solver may share a process: ipm). The calling
// thread (an HTTP or WebSocket connection's) solves: the request waits for its race's turn
// (arrival order) and a solve slot (admission.hpp), then runs the race's RaceEngine, and the
// answer goes back as the engine wrote it. No hand-off, no copy of the request: the parsed call
// goes to the planner as a value. A running simulation steps on a thread of its own, which takes
// the race's turn and a slot for each step like any request.
#include <atomic>
#include <condition_variable>
#include <mutex>

#include "admission.hpp"
#include "race_host.hpp"

namespace rapid::server {

class LocalRace final : public RaceHost {
 public:
  // `skipped`: counts plans given up on unsolved (not started by their start-by time).
  LocalRace(RaceDef def, std::shared_ptr<const solver::Track> track, Admission* admission,
            int deadline_margin_ms, SimEventSink sink, std::atomic<std::uint64_t>* skipped);
  ~LocalRace() override;  // stops the simulation's thread

  Expected<PlanAnswer> plan(PlanCall call, Clock::time_point started, double deadline_ms) override;
  double drain_ms() const override;
  Expected<Json> simulate(const std::string& action, std::optional<bool> realtime) override;
  Expected<Json> sim_state() override;

 private:
  // The race's turn, held for one request or one simulation step.
  class Turn {
   public:
    explicit Turn(Turnstile& t) : t_(t) { t_.wait(t_.take()); }
    ~Turn() { t_.done(); }
    Turn(const Turn&) = delete;
    Turn& operator=(const Turn&) = delete;

   private:
    Turnstile& t_;
  };
  // With the turn held: starts the simulation's thread if it runs and has none.
  void ensure_sim_thread();
  void sim_loop();
  void emit(std::vector<SimEvent>& events);

  RaceEngine engine_;  // only with the turn held
  Turnstile turn_;
  Admission* admission_;
  const int deadline_margin_ms_;
  SimEventSink sink_;
  std::atomic<std::uint64_t>* skipped_;

  std::mutex sim_mutex_;  // the fields below
  std::condition_variable sim_wake_;
  bool sim_thread_ = false;  // a simulation thread is alive (changed with the turn held)
  bool stopping_ = false;
  int threads_ = 0;  // simulation threads not yet returned (the destructor waits for 0)
};

}  // namespace rapid::server
