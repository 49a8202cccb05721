#pragma once
// A race planned in a solver worker process (worker.hpp): races solved with Ipopt, whose MUMPS is
// not thread-safe. Requests go to the worker over worker_protocol.hpp; the worker answers in
// arrival order, so the race's requests are answered in order. The race is opened in the worker
// when made, reopened (planners cold) when the worker was restarted, closed when destroyed.
#include <memory>

#include "race_host.hpp"
#include "worker_pool.hpp"

namespace rapid::server {

class WorkerRace final : public RaceHost {
 public:
  // Opens the race in `worker`; an error when it cannot be opened there.
  static Expected<std::unique_ptr<WorkerRace>> open(std::string id, Json definition,
                                                    std::string track_json, WorkerPool* pool,
                                                    int worker, const Limits& limits);
  ~WorkerRace() override;

  Expected<PlanAnswer> plan(PlanCall call, Clock::time_point started, double deadline_ms) override;
  double drain_ms() const override;
  Expected<Json> simulate(const std::string& action, std::optional<bool> realtime) override;
  Expected<Json> sim_state() override;
  int worker() const override { return worker_; }
  // The worker was restarted: opens the race there again.
  Expected<bool> reopen();

 private:
  WorkerRace() = default;
  // A request about this race; reopens it once if the worker (restarted) does not know it.
  Expected<wire::Reply> call(const wire::Request& request,
                             std::optional<Clock::time_point> start_by = {});

  std::string id_;
  Json definition_;
  std::string track_json_;
  WorkerPool* pool_ = nullptr;
  int worker_ = 0;
  int request_timeout_ms_ = 0;
  int deadline_margin_ms_ = 0;
};

}  // namespace rapid::server
