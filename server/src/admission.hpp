#pragma once
// Admission control of the solves the daemon runs on its own threads (docs/load.md). At most
// `slots` solves run at once (the core count by default: more would only share the cores), taken
// in arrival order; a race's own requests are answered in arrival order (its Turnstile). A plan
// with a deadline is refused at arrival when it is expected to be answered after its deadline
// (the solves ahead of it times the recent time per plan), and given up on (503) when it has not
// started by its start-by time: under overload the cores go to the plans that can still be on
// time. Thread-safe.
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <mutex>
#include <optional>

#include "api_error.hpp"
#include "clock.hpp"

namespace rapid::server {

// One race's requests in arrival order: take() on arrival, wait() for the turn, done() after.
class Turnstile {
 public:
  std::uint64_t take();
  // Waits for `ticket`'s turn (the requests before it are done).
  void wait(std::uint64_t ticket);
  void done();
  // Requests taken and not done (waiting or being answered).
  int in_line() const;

 private:
  mutable std::mutex mutex_;
  std::condition_variable turn_;
  std::uint64_t next_ = 0, serving_ = 0;
};

class Admission {
 public:
  // `slots` concurrent solves; `queue_limit` requests waiting for a slot beyond them.
  Admission(int slots, int queue_limit);
  int slots() const { return slots_; }

  // A place in the daemon's queue, from a plan's admission to its answer (Place::~Place).
  class Place {
   public:
    Place() = default;
    Place(Place&& o) noexcept : owner_(o.owner_) { o.owner_ = nullptr; }
    Place& operator=(Place&&) = delete;
    ~Place();
    explicit operator bool() const { return owner_ != nullptr; }

   private:
    friend class Admission;
    explicit Place(Admission* owner) : owner_(owner) {}
    Admission* owner_ = nullptr;
  };
  // nullopt-like (empty Place) when the queue is full.
  Place enter();
  // How long a plan entering now would take to be answered [ms]: the solves ahead of it in the
  // daemon (in groups of `slots`) or in its own race's line (`race_ahead`, one at a time),
  // whichever is longer, times the recent time per plan (a moving average over about the last
  // 10 plans). 0 when a slot is free, or before any plan was timed.
  double expected_answer_ms(int race_ahead) const;
  // How long until what is admitted now has been answered [ms] (the Retry-After of refusals);
  // at least 1 ms.
  double drain_ms() const;

  // A solve slot, held while solving (Slot::~Slot frees it). `plan`: its time feeds the time
  // per plan (simulation steps, which solve for every agent at once, do not).
  class Slot {
   public:
    Slot() = default;
    Slot(Slot&& o) noexcept : owner_(o.owner_), start_(o.start_), plan_(o.plan_) {
      o.owner_ = nullptr;
    }
    Slot& operator=(Slot&& o) noexcept {
      if (this != &o) {
        if (owner_) owner_->release(start_, plan_);
        owner_ = o.owner_;
        start_ = o.start_;
        plan_ = o.plan_;
        o.owner_ = nullptr;
      }
      return *this;
    }
    ~Slot();
    explicit operator bool() const { return owner_ != nullptr; }
    // A plan given up on after it got its slot (not timed).
    void untimed() { plan_ = false; }

   private:
    friend class Admission;
    Slot(Admission* owner, Clock::time_point start, bool plan)
        : owner_(owner), start_(start), plan_(plan) {}
    Admission* owner_ = nullptr;
    Clock::time_point start_;
    bool plan_ = false;
  };
  // Waits, in arrival order, for a free slot; an empty Slot when none was free by `start_by`.
  Slot acquire(bool plan, std::optional<Clock::time_point> start_by = {});

 private:
  void release(Clock::time_point start, bool plan);
  void leave();

  // One waiting request: released by its own condition variable (one wake-up per hand-over,
  // not every waiter's at every release).
  struct Waiter {
    std::condition_variable cv;
    bool granted = false;
  };

  const int slots_;
  const int queue_limit_;
  mutable std::mutex mutex_;
  int busy_ = 0;                 // slots held (a slot handed over stays counted)
  int in_system_ = 0;            // places held
  std::deque<Waiter*> waiting_;  // oldest first
  double plan_ms_ = 0;           // moving average of a plan's time in its slot
};

}  // namespace rapid::server

namespace rapid::server {

// The refusals of plans with a deadline, one wording for every host (docs/api.md, 503
// overloaded): expected only after the deadline (refused at arrival), or not started by its
// start-by time.
ApiError refused_late(double expected_ms, double deadline_ms);
ApiError not_started_in_time(double retry_after_ms);

}  // namespace rapid::server
