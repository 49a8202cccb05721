// libFuzzer target: the JSON request bodies of the HTTP routes (race definitions, plan requests,
// simulate bodies) through the daemon's own readers; WebSocket messages have fuzz_ws_messages,
// track uploads fuzz_track_files. Any crash, sanitizer report or exception escaping them is a
// bug; errors are fine.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "fixtures.hpp"
#include "json_in.hpp"

using namespace rapid::server;
using rapid::fuzz::hairpin;
using rapid::fuzz::lookup_track;
using rapid::fuzz::two_agents;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto doc = parse_json_body(text);
  if (!doc) return 0;
  const Limits limits;
  if (auto def = parse_race_def(*doc, limits, lookup_track)) {
    // What the daemon stores must parse back to the same definition.
    const Json stored = race_def_json(*def);
    auto again = parse_race_def(stored, limits, lookup_track);
    if (!again || race_def_json(*again) != stored) __builtin_trap();
  }
  if (auto call = parse_plan_request(*doc, two_agents(), *hairpin(), limits)) {
    const PlanCall back = plan_call_from_json(plan_call_json(*call), 2);
    if (back.ego != call->ego) __builtin_trap();
  }
  // The simulate body's reader (Registry::simulate).
  ObjectReader r(*doc, "");
  (void)r.string("action", true);
  (void)r.boolean("realtime");
  r.finish();
  return 0;
}
