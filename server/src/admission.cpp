#include "admission.hpp"

#include <algorithm>

namespace rapid::server {

std::uint64_t Turnstile::take() {
  std::lock_guard lock(mutex_);
  return next_++;
}

void Turnstile::wait(std::uint64_t ticket) {
  std::unique_lock lock(mutex_);
  turn_.wait(lock, [&] { return serving_ == ticket; });
}

void Turnstile::done() {
  {
    std::lock_guard lock(mutex_);
    ++serving_;
  }
  turn_.notify_all();
}

int Turnstile::in_line() const {
  std::lock_guard lock(mutex_);
  return static_cast<int>(next_ - serving_);
}

Admission::Admission(int slots, int queue_limit)
    : slots_(std::max(1, slots)), queue_limit_(std::max(0, queue_limit)) {}

Admission::Place::~Place() {
  if (owner_) owner_->leave();
}

Admission::Place Admission::enter() {
  std::lock_guard lock(mutex_);
  if (in_system_ >= slots_ + queue_limit_) return Place();
  ++in_system_;
  return Place(this);
}

void Admission::leave() {
  std::lock_guard lock(mutex_);
  --in_system_;
}

double Admission::expected_answer_ms(int race_ahead) const {
  std::lock_guard lock(mutex_);
  // A plan entering now starts after in_system_ / slots_ rounds of the solves ahead of it (none
  // while a slot is free), or after its race's line, one at a time; then it solves itself.
  const int rounds = in_system_ < slots_ ? 0 : in_system_ / slots_;
  const int wait = std::max(rounds, race_ahead);
  return wait == 0 ? 0.0 : (wait + 1) * plan_ms_;
}

double Admission::drain_ms() const {
  std::lock_guard lock(mutex_);
  return std::max(1.0, plan_ms_ * in_system_ / slots_);
}

Admission::Slot::~Slot() {
  if (owner_) owner_->release(start_, plan_);
}

Admission::Slot Admission::acquire(bool plan, std::optional<Clock::time_point> start_by) {
  std::unique_lock lock(mutex_);
  if (busy_ < slots_ && waiting_.empty()) {
    ++busy_;
    return Slot(this, Clock::now(), plan);
  }
  Waiter me;
  waiting_.push_back(&me);
  const auto granted = [&] { return me.granted; };
  if (start_by) {
    me.cv.wait_until(lock, *start_by, granted);
  } else {
    me.cv.wait(lock, granted);
  }
  if (!me.granted) {  // not started by start_by: leaves the line
    waiting_.erase(std::find(waiting_.begin(), waiting_.end(), &me));
    return Slot();
  }
  return Slot(this, Clock::now(), plan);  // the releaser handed its slot over (busy_ unchanged)
}

void Admission::release(Clock::time_point start, bool plan) {
  std::lock_guard lock(mutex_);
  if (plan) {
    const double ms = std::chrono::duration<double, std::milli>(Clock::now() - start).count();
    plan_ms_ = plan_ms_ == 0 ? ms : 0.9 * plan_ms_ + 0.1 * ms;
  }
  if (waiting_.empty()) {
    --busy_;
    return;
  }
  Waiter* next = waiting_.front();
  waiting_.pop_front();
  next->granted = true;
  next->cv.notify_one();
}

}  // namespace rapid::server

namespace rapid::server {

ApiError refused_late(double expected_ms, double deadline_ms) {
  // Retry when the queue has shrunk enough for a plan to be on time.
  return with_retry_after(
      api_error(503, "overloaded",
                "the daemon would answer in ~" + std::to_string(static_cast<long>(expected_ms)) +
                    " ms, after this plan's deadline of " +
                    std::to_string(static_cast<long>(deadline_ms)) + " ms; retry later"),
      std::max(1.0, expected_ms - deadline_ms));
}

ApiError not_started_in_time(double retry_after_ms) {
  return with_retry_after(
      api_error(503, "overloaded",
                "the daemon had not started this plan by its deadline; retry later"),
      retry_after_ms);
}

}  // namespace rapid::server
