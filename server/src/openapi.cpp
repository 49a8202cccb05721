// The OpenAPI 3 document, generated from the route table (routes.cpp) so that it lists exactly
// the routes the daemon serves.
#include "rapid/io/options_json.hpp"
#include "routes.hpp"

namespace rapid::server {

namespace {

Json solver_enum() {
  Json kinds = Json::array();
  for (solver::SolverKind k : solver::kSolverKinds) kinds.push_back(solver::to_string(k));
  return {{"type", "string"}, {"enum", kinds}};
}

// The race's "planner" object: every field PlannerOptions has, typed by its default value (the
// fields and defaults are options_json.cpp's, the one list GET /races/{id} also shows).
Json planner_options_schema() {
  Json props = Json::object();
  const Json defaults = io::planner_options_json(solver::PlannerOptions{});
  for (const auto& [key, value] : defaults.items()) {
    const char* type = value.is_boolean()          ? "boolean"
                       : value.is_number_integer() ? "integer"
                       : value.is_number()         ? "number"
                                                   : "string";
    props[key] = {{"type", type}, {"default", value}};
  }
  props["solver"] = solver_enum();
  props["solver"]["default"] = solver::to_string(solver::PlannerOptions{}.solver);
  props["solver"]["description"] =
      "NLP solver of every solve (plan, soft retry, SE-IBR rounds, certificate); docs/api.md";
  Json selections = Json::array();
  for (solver::EquilibriumSelection e : solver::kEquilibriumSelections)
    selections.push_back(solver::to_string(e));
  props["equilibrium"]["enum"] = selections;
  props["equilibrium"]["description"] =
      "RAPID's equilibrium selection (docs/equilibrium.md); equilibrium_starts: 1 to 3";
  return {{"type", "object"}, {"additionalProperties", false}, {"properties", props}};
}

Json schemas() {
  const Json number = {{"type", "number"}};
  const Json vec = {{"type", "array"}, {"items", number}};
  const Json trajectory = {{"type", "object"},
                           {"properties",
                            {{"states", {{"type", "array"}, {"items", vec}}},
                             {"controls", {{"type", "array"}, {"items", vec}}}}}};
  return Json{
      {"Error",
       {{"type", "object"},
        {"required", {"error"}},
        {"properties",
         {{"error",
           {{"type", "object"},
            {"required", {"code", "message", "field"}},
            {"properties",
             {{"code", {{"type", "string"}}},
              {"message", {{"type", "string"}}},
              {"field", {{"type", "string"}}},
              {"retry_after_ms",
               {{"type", "number"},
                {"description",
                 "429/503 refusals: when a retry may be served [ms] (also Retry-After, whole "
                 "seconds)"}}}}}}}}}}},
      {"Health", {{"type", "object"}, {"properties", {{"status", {{"type", "string"}}}}}}},
      {"Info", {{"type", "object"}, {"description", "see docs/api.md"}}},
      {"TrackList", {{"type", "object"}, {"properties", {{"tracks", {{"type", "array"}}}}}}},
      {"Track", {{"type", "object"}, {"description", "centerline, widths, start and finish"}}},
      {"TrackUpload",
       {{"type", "string"},
        {"description", "TUM racetrack CSV (text/csv) or our track JSON (application/json)"}}},
      {"TrackCreated", {{"type", "object"}, {"properties", {{"name", {{"type", "string"}}}}}}},
      {"RaceDefinition",
       {{"type", "object"},
        {"required", {"track", "agents"}},
        {"additionalProperties", false},
        {"properties",
         {{"track", {{"type", "string"}}},
          {"agents",
           {{"type", "array"},
            {"items",
             {{"type", "object"},
              {"required", {"id", "model"}},
              {"additionalProperties", false},
              {"properties",
               {{"id", {{"type", "string"}}},
                {"model", {{"type", "string"}, {"enum", {"dubins", "quadrotor"}}}},
                {"planner", {{"type", "string"}, {"enum", {"rapid", "reactive", "seibr"}}}},
                {"v_max", number},
                {"v_min", number},
                {"a_min", number},
                {"a_max", number},
                {"omega_max", number},
                {"radius", number},
                {"initial_state", vec}}}}}}},
          {"planner", planner_options_schema()},
          {"simulation", {{"type", "object"}}}}}}},
      {"RaceCreated", {{"type", "object"}, {"properties", {{"race_id", {{"type", "string"}}}}}}},
      {"RaceList", {{"type", "object"}, {"properties", {{"races", {{"type", "array"}}}}}}},
      {"Race", {{"type", "object"}}},
      {"RaceDeleted", {{"type", "object"}, {"properties", {{"deleted", {{"type", "string"}}}}}}},
      {"PlanRequest",
       {{"type", "object"},
        {"required", {"states"}},
        {"additionalProperties", false},
        {"properties",
         {{"stamp", number},
          {"states", {{"type", "object"}, {"additionalProperties", vec}}},
          {"ego", {{"type", "string"}}},
          {"certify", {{"type", "boolean"}}},
          {"deadline_ms", number},
          {"max_iterations", {{"type", "integer"}}}}}}},
      {"PlanResponse",
       {{"type", "object"},
        {"properties",
         {{"stamp", number},
          {"ego", {{"type", "string"}}},
          {"status",
           {{"type", "string"},
            {"enum",
             {"solved", "solved_relaxed", "fallback_iterate", "fallback_shifted",
              "fallback_brake"}}}},
          {"fallback", {{"type", "boolean"}}},
          {"reason", {{"type", "string"}}},
          {"solver", solver_enum()},
          {"solver_status", {{"type", "string"}}},
          {"alpha", number},
          {"solve_ms", number},
          {"iterations", {{"type", "integer"}}},
          {"progress", {{"type", "object"}}},
          {"plans", {{"type", "object"}, {"additionalProperties", trajectory}}},
          {"nash_gap", {{"type", "object"}}},
          {"equilibrium",
           {{"type", "object"},
            {"description",
             "RAPID with planner.equilibrium ego_best: chosen start (none, warm, hold_line, "
             "cold), candidates kept, selection_ms, candidates; docs/api.md"}}}}}}},
      {"SimulateRequest",
       {{"type", "object"},
        {"required", {"action"}},
        {"additionalProperties", false},
        {"properties",
         {{"action", {{"type", "string"}, {"enum", {"start", "pause", "step", "reset", "stop"}}}},
          {"realtime", {{"type", "boolean"}}}}}}},
      {"Simulation",
       {{"type", "object"},
        {"properties",
         {{"state",
           {{"type", "string"}, {"enum", {"idle", "running", "paused", "finished", "stopped"}}}},
          {"step", {{"type", "integer"}}},
          {"time", number},
          {"realtime", {{"type", "boolean"}}},
          {"result", {{"type", "object"}}}}}}}};
}

Json ref(const std::string& name) {
  return Json{{"$ref", "#/components/schemas/" + name}};
}

}  // namespace

Json Router::openapi() const {
  Json paths = Json::object();
  for (const auto& r : routes_) {
    Json op = {{"summary", r.summary}};
    std::string lower = r.method;
    for (auto& c : lower) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    std::string op_id = lower;
    Json params = Json::array();
    for (std::size_t k = 0; k < r.pattern.size(); ++k) {
      const char c = r.pattern[k];
      if (c == '{') {
        const std::size_t end = r.pattern.find('}', k);
        params.push_back({{"name", r.pattern.substr(k + 1, end - k - 1)},
                          {"in", "path"},
                          {"required", true},
                          {"schema", {{"type", "string"}}}});
      }
      op_id += std::isalnum(static_cast<unsigned char>(c)) ? c : '_';
    }
    if (r.pattern == "/api/v1/tracks" && r.method == "POST") {
      params.push_back({{"name", "name"},
                        {"in", "query"},
                        {"required", true},
                        {"schema", {{"type", "string"}, {"pattern", "^[A-Za-z0-9_-]{1,64}$"}}}});
      params.push_back(
          {{"name", "closed"},
           {"in", "query"},
           {"required", false},
           {"description",
            "force the track closed or open; unset: the reader decides from the points' ends "
            "(docs/tracks.md)"},
           {"schema", {{"type", "string"}, {"enum", {"true", "false"}}}}});
    }
    if (r.pattern == "/api/v1/races/{id}" && r.method == "PUT") {
      params[0]["schema"]["pattern"] = "^[A-Za-z0-9_-]{1,64}$";
    }
    if (r.pattern == "/api/v1/races/{id}/log") {
      for (const char* q : {"from", "limit"}) {
        params.push_back({{"name", q},
                          {"in", "query"},
                          {"required", false},
                          {"schema", {{"type", "integer"}, {"minimum", 0}}}});
      }
    }
    if (!params.empty()) op["parameters"] = params;
    op["operationId"] = op_id;
    if (!r.request_schema.empty()) {
      Json content = {{"application/json", {{"schema", ref(r.request_schema)}}}};
      if (r.request_schema == "TrackUpload") {
        content["text/csv"] = {{"schema", {{"type", "string"}}}};
      }
      op["requestBody"] = {{"required", true}, {"content", content}};
    }
    Json ok = {{"description", "success"}};
    if (!r.response_schema.empty()) {
      ok["content"] = {{r.response_type, {{"schema", ref(r.response_schema)}}}};
    } else {
      ok["content"] = {{r.response_type, {{"schema", {{"type", "string"}}}}}};
    }
    Json responses = Json::object();
    if (r.websocket) {
      responses["101"] = {{"description", "switching to the WebSocket protocol"}};
    } else {
      const bool creates = r.response_schema.find("Created") != std::string::npos;
      if (creates && r.method == "PUT") {
        responses["201"] = ok;
        responses["200"] = {{"description", "the race exists with the same definition"},
                            {"content", ok["content"]}};
      } else {
        responses[creates && r.method == "POST" ? "201" : "200"] = ok;
      }
    }
    responses["default"] = {{"description", "an error (docs/api.md lists the codes)"},
                            {"content", {{"application/json", {{"schema", ref("Error")}}}}}};
    op["responses"] = responses;
    if (r.mutating) op["security"] = Json::array({{{"bearer", Json::array()}}});
    paths[r.pattern][lower] = op;
  }
  return Json{
      {"openapi", "3.0.3"},
      {"info",
       {{"title", "RAPID planning daemon"},
        {"version", "1"},
        {"description",
         "Multi-agent racing plans from one constrained potential game per step. "
         "docs/api.md is the reference."}}},
      {"servers", Json::array({{{"url", "/"}}})},
      {"paths", paths},
      {"components",
       {{"schemas", schemas()},
        {"securitySchemes",
         {{"bearer",
           {{"type", "http"},
            {"scheme", "bearer"},
            {"description", "required on mutating routes when the daemon has a token"}}}}}}}};
}

}  // namespace rapid::server
