#pragma once
// JSON <-> the client's value types (internal: nlohmann never appears in a public header).
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "rapid/client/types.hpp"

namespace rapid::client::codec {

using nlohmann::json;

json to_json(const RaceDefinition& definition);
json to_json(const PlanRequest& request);
json to_json(const SimulateRequest& request);

// Decoders throw nlohmann exceptions on a shape that is not the API's; callers turn that into
// Error::bad_response.
Health health_from(const json& j);
Info info_from(const json& j);
std::vector<TrackSummary> tracks_from(const json& j);
Track track_from(const json& j);
RaceDefinition definition_from(const json& j);
RaceSummary race_summary_from(const json& j);
Race race_from(const json& j);
PlanResponse plan_from(const json& j);
SimulationState simulation_from(const json& j);

// {"error": {...}} of an answer (status given), or a bad_response Error describing the body.
Error error_from(int status, const std::string& body);
Error error_from_json(int status, const json& j, const std::string& body);
Error bad_response(const std::string& what, const std::string& body = "");

// Parse a body as a JSON object; returns a bad_response Error through *error on failure.
bool parse_object(const std::string& body, json* out, Error* error);

}  // namespace rapid::client::codec
