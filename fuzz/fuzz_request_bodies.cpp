// libFuzzer target: every request body the daemon parses (race definitions, plan requests over
// HTTP and as WebSocket messages, simulate bodies) goes through the daemon's own readers. Any
// crash, sanitizer report or exception escaping them is a bug; errors are fine.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "json_in.hpp"
#include "race_json.hpp"
#include "rapid/solver/builtin_tracks.hpp"

using namespace rapid::server;

namespace {

const std::shared_ptr<const rapid::solver::Track>& hairpin() {
  static const auto track =
      std::make_shared<const rapid::solver::Track>(rapid::solver::builtin_track("hairpin").value());
  return track;
}

const RaceDef& two_agents() {
  static const RaceDef def = [] {
    const Json body = Json::parse(R"({"track": "hairpin", "agents": [
      {"id": "ego", "model": "dubins"}, {"id": "q", "model": "quadrotor", "planner": "reactive"}]})");
    return parse_race_def(body, Limits{}, [](const std::string&) { return hairpin(); }).value();
  }();
  return def;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto doc = parse_json_body(text);
  if (!doc) return 0;
  const Limits limits;
  auto lookup = [](const std::string& name) {
    return name == "hairpin" ? hairpin() : std::shared_ptr<const rapid::solver::Track>();
  };
  if (auto def = parse_race_def(*doc, limits, lookup)) {
    // What the daemon stores must parse back to the same definition.
    const Json stored = race_def_json(*def);
    auto again = parse_race_def(stored, limits, lookup);
    if (!again || race_def_json(*again) != stored) __builtin_trap();
  }
  if (auto call = parse_plan_request(*doc, two_agents(), *hairpin(), limits)) {
    const PlanCall back = plan_call_from_json(plan_call_json(*call), 2);
    if (back.ego != call->ego) __builtin_trap();
  }
  // The WebSocket form: the same body with "type" and "id" removed by the session.
  if (doc->is_object()) {
    Json message = *doc;
    message.erase("type");
    message.erase("id");
    (void)parse_plan_request(message, two_agents(), *hairpin(), limits);
  }
  // The simulate body's reader.
  ObjectReader r(*doc, "");
  (void)r.string("action", true);
  (void)r.boolean("realtime");
  r.finish();
  return 0;
}
