// libFuzzer target: the JSON request bodies of the HTTP routes (race definitions, plan requests,
// simulate bodies) through the daemon's own readers, and every plan request it accepts on to the
// planner the way the daemon plans it (RaceEngine::plan, through the worker protocol's codec
// and back); WebSocket messages have fuzz_ws_messages, track uploads fuzz_track_files. Any
// crash, sanitizer report or exception escaping them is a bug; errors and failed solves are
// fine.
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "fixtures.hpp"
#include "json_in.hpp"
#include "race_engine.hpp"
#include "worker_protocol.hpp"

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
    // As an Ipopt race's worker receives it.
    auto decoded = wire::decode_request(wire::encode(1, wire::Plan{"r", *call, 0, {}}));
    if (!decoded) __builtin_trap();
    const PlanCall& back = std::get<wire::Plan>(decoded->second).call;
    if (back.ego != call->ego || back.request.states.size() != call->request.states.size() ||
        back.request.stamp != call->request.stamp) {
      __builtin_trap();
    }
    // Planned as the daemon plans it; one race for the whole run, so warm starts carry over
    // from input to input like a client's snapshots. Iterations capped to keep inputs fast.
    static RaceEngine engine(two_agents(), hairpin());
    PlanCall capped = *call;
    capped.request.max_iterations = std::min(capped.request.max_iterations.value_or(15), 15);
    capped.request.deadline_ms.reset();
    auto answer = engine.plan(capped);
    if (answer && (answer->body.empty() || answer->status.empty())) __builtin_trap();
  }
  // The simulate body's reader (Registry::simulate).
  ObjectReader r(*doc, "");
  (void)r.string("action", true);
  (void)r.boolean("realtime");
  r.finish();
  return 0;
}
