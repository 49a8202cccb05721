#pragma once
// The planner options as JSON, field for field (names as in solver/options.hpp and the daemon's
// "planner" object, docs/api.md): the one list that race logs, tournament results and the daemon's
// race definitions all write, and the one reader of it (the daemon's race definitions and the
// tournament options a `rapid worker` is sent), so no file records or reads fewer options than
// the solver has. Both walk one field table (options_json.cpp).
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "rapid/sim/race_plant.hpp"
#include "rapid/solver/options.hpp"

namespace rapid::io {

nlohmann::json planner_options_json(const solver::PlannerOptions& options);

// What a strict reader of ours found wrong, by kind: the daemon maps each kind to its API error
// code (docs/api.md: invalid_type, unknown_field, not_finite 400; out_of_range 422).
enum class JsonFault { invalid_type, unknown_field, not_finite, out_of_range };
struct JsonError {
  JsonFault fault = JsonFault::invalid_type;
  std::string message;
  std::string field;  // the full path, e.g. "planner.horizon"
};
// invalid_argument, or out_of_range for JsonFault::out_of_range; message and field kept.
solver::Error to_solver_error(const JsonError& error);

// Reads `object` (the options' JSON object; `path` prefixes field names, e.g. "planner") over
// `options`: a key absent or null keeps its value. Strict: unknown keys, wrong types, non-finite
// numbers, integers beyond int and unknown solver names are errors naming the field; the first
// one is returned. Values are not range-checked here: the caller validates (PlannerOptions::
// validate, the daemon's limits).
std::optional<JsonError> read_planner_options(const nlohmann::json& object, const std::string& path,
                                              solver::PlannerOptions* options);

// The simulator's plant (sim/race_plant.hpp) as JSON: {"kind": "ideal" | "realistic", then every
// field of sim::kPlantNumbers}, written into tournament results, the workers' tournament options
// and race logs; read strictly like the planner options (ranges checked by sim::validate).
nlohmann::json plant_options_json(const sim::PlantOptions& plant);
std::optional<JsonError> read_plant_options(const nlohmann::json& object, const std::string& path,
                                            sim::PlantOptions* plant);

}  // namespace rapid::io
