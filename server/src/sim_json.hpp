#pragma once
// The daemon's simulations as JSON: one step for watchers (docs/api.md, "sim_step") and a race's
// result (the fields of `rapid sim --json` without the per-step log).
#include <string>

#include "json_in.hpp"
#include "race_json.hpp"
#include "rapid/sim/simulator.hpp"

namespace rapid::server {

Json sim_step_json(const sim::SimStepReport& report, const RaceDef& race);
Json sim_result_json(const sim::SimSession& session, const std::string& track_label);

}  // namespace rapid::server
