#pragma once
// The daemon's one clock for deadlines: CLOCK_MONOTONIC (std::chrono::steady_clock on Linux),
// read the same way in the daemon and in its worker processes.
#include <chrono>
#include <cstdint>
#include <optional>

namespace rapid::server {

using Clock = std::chrono::steady_clock;

inline std::int64_t monotonic_ns(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(t.time_since_epoch()).count();
}
inline std::int64_t monotonic_ns() {
  return monotonic_ns(std::chrono::steady_clock::now());
}

// A plan's deadline counts from its request's arrival (`queued_ns`): the time already spent
// waiting comes off the solver's budget, so an answer is never later than asked. `requested` is
// the request's deadline, `fallback` the race's; no deadline (0) stays none.
inline std::optional<double> remaining_deadline_ms(std::optional<double> requested, double fallback,
                                                   std::int64_t queued_ns) {
  const double deadline = requested.value_or(fallback);
  if (!(deadline > 0)) return requested;
  const double waited_ms = static_cast<double>(monotonic_ns() - queued_ns) * 1e-6;
  return deadline - waited_ms > 0.05 ? deadline - waited_ms : 0.05;
}

}  // namespace rapid::server
