#include "worker_race.hpp"

#include "admission.hpp"
#include "clock.hpp"

namespace rapid::server {

Expected<std::unique_ptr<WorkerRace>> WorkerRace::open(std::string id, Json definition,
                                                       std::string track_json, WorkerPool* pool,
                                                       int worker, const Limits& limits) {
  std::unique_ptr<WorkerRace> r(new WorkerRace());
  r->id_ = std::move(id);
  r->definition_ = std::move(definition);
  r->track_json_ = std::move(track_json);
  r->pool_ = pool;
  r->worker_ = worker;
  r->request_timeout_ms_ = limits.request_timeout_ms;
  r->deadline_margin_ms_ = limits.deadline_margin_ms;
  if (auto ok = r->reopen(); !ok) {
    r->pool_ = nullptr;  // nothing to close
    return ok.error();
  }
  return r;
}

WorkerRace::~WorkerRace() {
  if (pool_) {
    pool_->call(worker_, wire::CloseRace{id_}, std::chrono::milliseconds(request_timeout_ms_));
  }
}

Expected<bool> WorkerRace::reopen() {
  auto reply = pool_->call(worker_, wire::OpenRace{id_, definition_, track_json_},
                           std::chrono::milliseconds(request_timeout_ms_));
  if (!reply) return reply.error();
  return true;
}

Expected<wire::Reply> WorkerRace::call(const wire::Request& request,
                                       std::optional<Clock::time_point> start_by) {
  const auto timeout = std::chrono::milliseconds(request_timeout_ms_);
  auto reply = pool_->call(worker_, request, timeout, start_by);
  if (reply || reply.error().code != kRaceNotOpen) return reply;
  // The worker was restarted and has not reopened this race yet: open it now and ask again.
  const auto restarting =
      api_error(503, "worker_restarted", "the solver worker is restarting; retry");
  if (!reopen()) return restarting;
  reply = pool_->call(worker_, request, timeout, start_by);
  if (!reply && reply.error().code == kRaceNotOpen) return restarting;
  return reply;
}

Expected<PlanAnswer> WorkerRace::plan(PlanCall plan_call, Clock::time_point started,
                                      double deadline_ms) {
  // Admission (docs/load.md): a plan that its busy worker is expected to answer only after the
  // deadline (its queue times the recent time per plan) is refused now; one the worker has not
  // started by deadline + deadline_margin_ms is answered 503 then (the worker skips it).
  wire::Plan request{id_, std::move(plan_call), monotonic_ns(started), std::nullopt};
  std::optional<Clock::time_point> start_by;
  if (deadline_ms > 0) {
    const double expected_ms = pool_->expected_answer_ms(worker_);
    if (expected_ms > deadline_ms) return refused_late(expected_ms, deadline_ms);
    start_by = started + std::chrono::microseconds(static_cast<long>(deadline_ms * 1000)) +
               std::chrono::milliseconds(deadline_margin_ms_);
    request.start_by_ns = monotonic_ns(*start_by);
  }
  auto reply = this->call(request, start_by);
  if (!reply) return reply.error();
  return std::move(reply->plan);
}

double WorkerRace::drain_ms() const {
  return pool_->drain_ms(worker_);
}

Expected<Json> WorkerRace::simulate(const std::string& action, std::optional<bool> realtime) {
  auto reply = call(wire::Simulate{id_, action, realtime});
  if (!reply) return reply.error();
  return std::move(reply->state);
}

Expected<Json> WorkerRace::sim_state() {
  auto reply = call(wire::SimStateQuery{id_});
  if (!reply) return reply.error();
  return std::move(reply->state);
}

}  // namespace rapid::server
