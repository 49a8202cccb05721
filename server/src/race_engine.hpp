#pragma once
// A race's planning state: its planners (one per ego that has asked, each keeping its warm start)
// and its live simulation (a sim::SimSession with its state). Plain values in and out, no
// threads, no clock of its own (times are passed in): the owner serialises the calls. The same
// class runs in the daemon (races whose solver may share a process, planned on the daemon's own
// threads) and in a worker process (races solved with Ipopt, worker.hpp).
#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "api_error.hpp"
#include "race_json.hpp"

namespace rapid::server {

enum class SimState { idle, running, paused, finished, stopped };
const char* to_string(SimState s);

// One plan's answer: the API's JSON text, written once, and what the daemon's metrics read.
struct PlanAnswer {
  std::string body;
  std::string status;   // solver::to_string(PlanStatus)
  std::string reason;   // solver::to_string(FallbackReason)
  std::string planner;  // solver::to_string(PlannerKind)
  bool fallback = false;
  double solve_ms = 0;
};

// A simulation event for the race's log and watchers: kind "sim_step" or "sim_state", the body
// the watch message's JSON text.
struct SimEvent {
  std::string kind;
  std::string body;
};

struct SimAnswer {
  Json state;                    // the simulation's state (GET .../simulation's shape)
  std::vector<SimEvent> events;  // in order
};

class RaceEngine {
 public:
  RaceEngine(RaceDef def, std::shared_ptr<const solver::Track> track);

  const RaceDef& def() const { return def_; }
  // Plans for call.ego (its planner is made on its first request). The caller has taken the
  // time already waited off call.request.deadline_ms.
  Expected<PlanAnswer> plan(const PlanCall& call);

  // start | pause | step | reset | stop (checked by the caller); `now_ns` is CLOCK_MONOTONIC.
  Expected<SimAnswer> simulate(const std::string& action, std::optional<bool> realtime,
                               std::int64_t now_ns);
  Json sim_state_json() const;
  SimState sim_state() const { return sim_state_; }
  // When the running simulation's next step is due (CLOCK_MONOTONIC ns; now for a race that is
  // not real time); nullopt when it is not running.
  std::optional<std::int64_t> next_step_ns() const;
  // One step of a running simulation that is due at `now_ns` (nothing otherwise): its events.
  std::vector<SimEvent> step_if_due(std::int64_t now_ns);

 private:
  std::optional<ApiError> make_session();
  void do_step(std::vector<SimEvent>* events);

  RaceDef def_;
  std::shared_ptr<const solver::Track> track_;
  std::map<int, std::unique_ptr<solver::Planner>> planners_;  // by ego
  std::optional<sim::SimSession> sim_;
  SimState sim_state_ = SimState::idle;
  bool realtime_ = true;
  std::int64_t next_step_ns_ = 0;
};

}  // namespace rapid::server
