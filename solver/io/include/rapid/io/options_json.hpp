#pragma once
// The planner options as JSON, field for field (names as in solver/options.hpp and the daemon's
// "planner" object, docs/api.md): the one list that race logs, tournament results and the daemon's
// race definitions all write, so no file records fewer options than the solver used.
#include <nlohmann/json.hpp>

#include "rapid/solver/options.hpp"

namespace rapid::io {

nlohmann::json planner_options_json(const solver::PlannerOptions& options);

}  // namespace rapid::io
