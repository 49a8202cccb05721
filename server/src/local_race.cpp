#include "local_race.hpp"

#include <spdlog/spdlog.h>

#include <thread>

#include "clock.hpp"

namespace rapid::server {

LocalRace::LocalRace(RaceDef def, std::shared_ptr<const solver::Track> track, Admission* admission,
                     int deadline_margin_ms, SimEventSink sink, std::atomic<std::uint64_t>* skipped)
    : engine_(std::move(def), std::move(track)),
      admission_(admission),
      deadline_margin_ms_(deadline_margin_ms),
      sink_(std::move(sink)),
      skipped_(skipped) {}

LocalRace::~LocalRace() {
  std::unique_lock lock(sim_mutex_);
  stopping_ = true;
  sim_wake_.notify_all();
  sim_wake_.wait(lock, [&] { return threads_ == 0; });
}

Expected<PlanAnswer> LocalRace::plan(PlanCall call, Clock::time_point started, double deadline_ms) {
  std::optional<Clock::time_point> start_by;
  if (deadline_ms > 0) {
    const double expected_ms = admission_->expected_answer_ms(turn_.in_line());
    if (expected_ms > deadline_ms) return refused_late(expected_ms, deadline_ms);
    start_by = started + std::chrono::microseconds(static_cast<long>(deadline_ms * 1000)) +
               std::chrono::milliseconds(deadline_margin_ms_);
  }
  Admission::Place place = admission_->enter();
  if (!place) {
    return with_retry_after(
        api_error(503, "overloaded", "the daemon's solve queue is full; retry later"),
        admission_->drain_ms());
  }
  Turn turn(turn_);
  Admission::Slot slot;
  if (!start_by || Clock::now() <= *start_by) slot = admission_->acquire(true, start_by);
  if (!slot) {
    // Unsolved, so the planner's warm start stays where its last answered plan left it.
    if (skipped_) ++*skipped_;
    return not_started_in_time(admission_->drain_ms());
  }
  call.request.deadline_ms = remaining_deadline_ms(
      call.request.deadline_ms, engine_.def().options.deadline_ms, monotonic_ns(started));
  return engine_.plan(call);
}

double LocalRace::drain_ms() const {
  return admission_->drain_ms();
}

void LocalRace::emit(std::vector<SimEvent>& events) {
  for (auto& e : events) sink_(std::move(e));
}

Expected<Json> LocalRace::simulate(const std::string& action, std::optional<bool> realtime) {
  Turn turn(turn_);
  // A step solves for every agent: it takes a slot like a plan (other actions solve nothing).
  Admission::Slot slot;
  if (action == "step") slot = admission_->acquire(false);
  auto out = engine_.simulate(action, realtime, monotonic_ns());
  if (!out) return out.error();
  emit(out->events);
  ensure_sim_thread();
  return std::move(out->state);
}

Expected<Json> LocalRace::sim_state() {
  Turn turn(turn_);
  return engine_.sim_state_json();
}

void LocalRace::ensure_sim_thread() {
  if (!engine_.next_step_ns()) return;
  std::lock_guard lock(sim_mutex_);
  if (sim_thread_ || stopping_) return;
  sim_thread_ = true;
  ++threads_;
  std::thread([this] { sim_loop(); }).detach();
}

void LocalRace::sim_loop() {
  for (;;) {
    std::optional<std::int64_t> due;
    {
      Turn turn(turn_);
      due = engine_.next_step_ns();
      std::unique_lock lock(sim_mutex_);
      if (!due || stopping_) {
        sim_thread_ = false;  // with the turn held: simulate() starts a new thread if needed
        break;
      }
      if (*due <= monotonic_ns()) {
        lock.unlock();
        Admission::Slot slot = admission_->acquire(false);
        auto events = engine_.step_if_due(monotonic_ns());
        emit(events);
        continue;
      }
    }
    // Not due yet: sleep without the turn (plans and actions go on meanwhile).
    std::unique_lock lock(sim_mutex_);
    const auto wake = Clock::time_point(std::chrono::nanoseconds(*due));
    sim_wake_.wait_until(lock, wake, [&] { return stopping_; });
  }
  std::lock_guard lock(sim_mutex_);
  --threads_;
  sim_wake_.notify_all();
}

}  // namespace rapid::server
