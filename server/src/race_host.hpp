#pragma once
// Where a race's planners and live simulation run, behind one interface: on the daemon's own
// threads (LocalRace, local_race.hpp: solvers that may share a process, ipm) or in a solver
// worker process (WorkerRace, worker_race.hpp: Ipopt, whose MUMPS is not thread-safe). The
// registry parses and checks requests, logs and meters them; a host answers them.
#include <chrono>
#include <functional>
#include <optional>
#include <string>

#include "api_error.hpp"
#include "clock.hpp"
#include "json_in.hpp"
#include "race_engine.hpp"
#include "race_json.hpp"

namespace rapid::server {

// A simulation's events (in order, from any thread): the registry logs them.
using SimEventSink = std::function<void(SimEvent&&)>;

class RaceHost {
 public:
  virtual ~RaceHost() = default;

  // Plans `call` (parsed and checked) for a request that arrived at `started`; `deadline_ms` is
  // its deadline (0: none). A plan the host expects to answer only after its deadline is refused
  // at once (503 overloaded, with a retry time), one not started by deadline +
  // limits.deadline_margin_ms is answered 503 then; a started plan gets what is left of the
  // deadline as its solver's budget.
  virtual Expected<PlanAnswer> plan(PlanCall call, Clock::time_point started,
                                    double deadline_ms) = 0;
  // How long until what the host holds now is answered [ms], at least 1 (a 429's Retry-After).
  virtual double drain_ms() const = 0;
  // start | pause | step | reset | stop (checked by the caller): the simulation's state after it.
  // Events go to the sink the host was made with.
  virtual Expected<Json> simulate(const std::string& action, std::optional<bool> realtime) = 0;
  virtual Expected<Json> sim_state() = 0;
  // The worker process the race lives in, or -1 on the daemon's threads.
  virtual int worker() const { return -1; }
};

}  // namespace rapid::server
