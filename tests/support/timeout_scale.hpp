#pragma once
// RAPID_TIMEOUT_SCALE (default 1): how many times longer the timing-sensitive tests allow for
// timeouts and deadlines, for slow builds (scripts/test_asan.sh sets it for ASan + UBSan). What a
// test checks stays the same; only how long it waits for it changes.
#include <cstdlib>

namespace rapid::testing {

inline double timeout_scale() {
  const char* text = std::getenv("RAPID_TIMEOUT_SCALE");
  const double scale = text ? std::atof(text) : 1.0;
  return scale > 1.0 ? scale : 1.0;
}

}  // namespace rapid::testing
