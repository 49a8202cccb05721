#include "routes.hpp"

#include <filesystem>
#include <fstream>
#include <sstream>

#include "metrics.hpp"
#include "rapid/io/options_json.hpp"
#include "rapid/solver/dynamics.hpp"
#include "rapid/solver/options.hpp"
#include "registry.hpp"
#include "request_target.hpp"

#ifndef RAPID_VERSION
#define RAPID_VERSION "0.0.0"
#endif

namespace rapid::server {

namespace {

HttpResponse from(const Expected<Json>& r, int status = 200) {
  if (!r) return error_response(r.error());
  return json_response(status, r->dump(-1, ' ', false, Json::error_handler_t::replace));
}

Expected<Json> body_json(const HttpRequest& request) {
  if (request.parsed_body) return std::move(*request.parsed_body);
  if (request.body.empty()) return api_error(400, "malformed_json", "the body is empty");
  return parse_json_body(request.body);
}

Json info_json(const Registry& registry) {
  Json models = Json::object();
  for (auto kind : {solver::ModelKind::dubins, solver::ModelKind::quadrotor}) {
    const auto l = solver::default_limits(kind);
    const auto model = solver::make_dynamics(kind);
    Json state = kind == solver::ModelKind::dubins ? Json{"px", "py", "v", "theta"}
                                                   : Json{"px", "py", "pz", "roll", "pitch", "yaw"};
    Json control = kind == solver::ModelKind::dubins ? Json{"a", "omega"}
                                                     : Json{"vx", "vy", "vz", "p", "q", "r"};
    models[solver::to_string(kind)] = {{"state", state},
                                       {"control", control},
                                       {"nx", model->nx()},
                                       {"nu", model->nu()},
                                       {"defaults",
                                        {{"v_max", l.v_max},
                                         {"v_min", l.v_min},
                                         {"a_min", l.a_min},
                                         {"a_max", l.a_max},
                                         {"omega_max", l.omega_max},
                                         {"radius", l.radius}}}};
  }
  return Json{
      {"name", "rapid"},
      {"version", RAPID_VERSION},
      {"api", "v1"},
      {"models", models},
      {"planners", {"rapid", "reactive", "seibr"}},
      {"planner_defaults", io::planner_options_json(solver::PlannerOptions{})},
      {"simulation_defaults",
       {{"max_steps", nullptr},  // per race: default_max_steps (race_json.hpp)
        {"max_steps_rule",
         {{"speed_fraction", sim::kBudgetSpeedFraction},
          {"min_steps", sim::kMinBudgetSteps},
          {"max_steps", registry.config().limits.max_sim_steps}}},
        {"seed", SimSettings{}.seed},
        {"grid_jitter", SimSettings{}.grid_jitter}}},
      {"limits", limits_json(registry.config().limits)},
      {"workers", registry.workers()},
      {"token_required", !registry.config().token.empty()},
      {"reads_protected", registry.config().protect_reads && !registry.config().token.empty()}};
}

std::string content_type_of(const std::filesystem::path& p) {
  const std::string ext = p.extension().string();
  if (ext == ".html") return "text/html; charset=utf-8";
  if (ext == ".js" || ext == ".mjs") return "text/javascript; charset=utf-8";
  if (ext == ".css") return "text/css; charset=utf-8";
  if (ext == ".json") return "application/json";
  if (ext == ".svg") return "image/svg+xml";
  if (ext == ".png") return "image/png";
  if (ext == ".ico") return "image/x-icon";
  return "application/octet-stream";
}

}  // namespace

Router::Router(Registry* registry, Metrics* metrics, std::string web_root, std::string token,
               bool protect_reads)
    : registry_(registry),
      metrics_(metrics),
      web_root_(std::move(web_root)),
      token_(std::move(token)),
      protect_reads_(protect_reads) {
  Registry& reg = *registry_;
  auto add = [&](std::string method, std::string pattern, bool mutating, std::string summary,
                 std::string req, std::string res, std::function<HttpResponse(HttpRequest&)> h,
                 std::string type = "application/json") {
    Route r;
    r.method = std::move(method);
    r.pattern = std::move(pattern);
    r.mutating = mutating;
    r.summary = std::move(summary);
    r.request_schema = std::move(req);
    r.response_schema = std::move(res);
    r.response_type = std::move(type);
    r.handler = std::move(h);
    routes_.push_back(std::move(r));
  };
  add("GET", "/healthz", false, "Liveness: the daemon answers and its workers run", "", "Health",
      [&reg](HttpRequest&) {
        return json_response(
            200,
            Json{{"status", "ok"}, {"workers", reg.workers()}, {"races", reg.race_count()}}.dump());
      });
  add(
      "GET", "/metrics", false, "Prometheus metrics (text format 0.0.4)", "", "",
      [this, &reg](HttpRequest&) {
        HttpResponse r =
            json_response(200, metrics_->render(reg.worker_restarts(), reg.plans_skipped()));
        r.content_type = "text/plain; version=0.0.4";
        return r;
      },
      "text/plain");
  add("GET", "/api/v1/info", false, "Version, models, planners, limits and defaults", "", "Info",
      [&reg](HttpRequest&) { return json_response(200, info_json(reg).dump()); });
  add("GET", "/api/v1/openapi.json", false, "This OpenAPI 3 document", "", "",
      [this](HttpRequest&) { return json_response(200, openapi().dump()); });
  add("GET", "/api/v1/tracks", false, "Built-in and uploaded tracks", "", "TrackList",
      [&reg](HttpRequest&) { return json_response(200, reg.list_tracks().dump()); });
  add("POST", "/api/v1/tracks", true,
      "Upload a track (?name=NAME, optional &closed=true|false; body TUM racetrack CSV as "
      "text/csv, or our track JSON)",
      "TrackUpload", "TrackCreated", [&reg](HttpRequest& req) {
        const auto it = req.query.find("name");
        if (it == req.query.end()) {
          return error_response(api_error(400, "missing_field", "?name=NAME is required", "name"));
        }
        std::optional<bool> closed;
        if (const auto c = req.query.find("closed"); c != req.query.end()) {
          if (c->second != "true" && c->second != "false") {
            return error_response(api_error(400, "invalid_query",
                                            "closed is true or false (unset: the reader decides "
                                            "from the points' ends)",
                                            "closed"));
          }
          closed = c->second == "true";
        }
        return from(reg.upload_track(it->second, req.content_type, req.body, closed), 201);
      });
  add("GET", "/api/v1/tracks/{name}", false, "A track: centerline, widths, start and finish", "",
      "Track", [&reg](HttpRequest& req) { return from(reg.get_track(req.params["name"])); });
  add("POST", "/api/v1/races", true, "Create a race", "RaceDefinition", "RaceCreated",
      [&reg](HttpRequest& req) {
        auto body = body_json(req);
        if (!body) return error_response(body.error());
        auto made = reg.create_race(*body);
        if (!made) return error_response(made.error());
        return json_response(201, Json{{"race_id", made->id}}.dump());
      });
  // The client's id: a balancer in front of several daemons routes every request of a race by
  // its id (deploy/haproxy.cfg), so the id has to exist before the race does.
  add("PUT", "/api/v1/races/{id}", true,
      "Create a race with the client's id (201; 200 if it exists with the same definition)",
      "RaceDefinition", "RaceCreated", [&reg](HttpRequest& req) {
        auto body = body_json(req);
        if (!body) return error_response(body.error());
        auto made = reg.create_race(*body, req.params["id"]);
        if (!made) return error_response(made.error());
        return json_response(made->created ? 201 : 200, Json{{"race_id", made->id}}.dump());
      });
  add("GET", "/api/v1/races", false, "Every race, in creation order", "", "RaceList",
      [&reg](HttpRequest&) { return json_response(200, reg.list_races().dump()); });
  add("GET", "/api/v1/races/{id}", false, "A race: its definition and state", "", "Race",
      [&reg](HttpRequest& req) { return from(reg.get_race(req.params["id"])); });
  add("DELETE", "/api/v1/races/{id}", true, "Delete a race and its log", "", "RaceDeleted",
      [&reg](HttpRequest& req) { return from(reg.delete_race(req.params["id"])); });
  add("POST", "/api/v1/races/{id}/plan", true, "One snapshot in, one plan out", "PlanRequest",
      "PlanResponse", [&reg](HttpRequest& req) {
        auto body = body_json(req);
        if (!body) return error_response(body.error());
        auto out = reg.plan(req.params["id"], *body, req.started, req.body);
        if (!out) return error_response(out.error());
        return json_response(200, std::move(*out));
      });
  add("POST", "/api/v1/races/{id}/simulate", true,
      "Drive the daemon's simulation: start, pause, step, reset, stop", "SimulateRequest",
      "Simulation", [&reg](HttpRequest& req) {
        auto body = body_json(req);
        if (!body) return error_response(body.error());
        return from(reg.simulate(req.params["id"], *body));
      });
  add("GET", "/api/v1/races/{id}/simulation", false,
      "The simulation's state, and its result once finished or stopped", "", "Simulation",
      [&reg](HttpRequest& req) { return from(reg.simulation(req.params["id"])); });
  add(
      "GET", "/api/v1/races/{id}/log", false,
      "The race's recorded snapshots and plans as JSON lines (?from=SEQ&limit=N)", "", "",
      [&reg](HttpRequest& req) {
        auto from_seq = query_int(req, "from", 1);
        if (!from_seq) return error_response(from_seq.error());
        auto limit = query_int(req, "limit", -1);
        if (!limit) return error_response(limit.error());
        std::string out;
        auto ok = reg.read_log(req.params["id"], *from_seq, *limit, [&](const std::string& line) {
          out += line;
          out += '\n';
          return true;
        });
        if (!ok) return error_response(ok.error());
        HttpResponse r = json_response(200, std::move(out));
        r.content_type = "application/x-ndjson";
        return r;
      },
      "application/x-ndjson");
  Route stream;
  stream.method = "GET";
  stream.pattern = "/api/v1/races/{id}/stream";
  stream.websocket = true;
  stream.summary = "WebSocket (Upgrade): the plan exchange and watch mode, messages in docs/api.md";
  stream.handler = [](HttpRequest&) {
    return error_response(
        api_error(426, "upgrade_required", "this route is a WebSocket: send an Upgrade request"));
  };
  routes_.push_back(std::move(stream));
}

namespace {

std::vector<std::string> split_path(const std::string& path) {
  std::vector<std::string> out;
  std::size_t k = 1;
  while (k <= path.size()) {
    const std::size_t next = path.find('/', k);
    out.push_back(path.substr(k, next == std::string::npos ? std::string::npos : next - k));
    if (next == std::string::npos) break;
    k = next + 1;
  }
  return out;
}

}  // namespace

const Route* Router::match(const std::string& method, const std::string& path, HttpRequest* request,
                           bool* path_known) const {
  const auto segments = split_path(path);
  *path_known = false;
  for (const auto& route : routes_) {
    const auto pattern = split_path(route.pattern);
    if (pattern.size() != segments.size()) continue;
    std::map<std::string, std::string> params;
    bool ok = true;
    for (std::size_t k = 0; k < pattern.size() && ok; ++k) {
      if (pattern[k].size() > 2 && pattern[k].front() == '{') {
        if (segments[k].empty()) ok = false;
        params[pattern[k].substr(1, pattern[k].size() - 2)] = segments[k];
      } else {
        ok = pattern[k] == segments[k];
      }
    }
    if (!ok) continue;
    *path_known = true;
    if (route.method != method && !(method == "HEAD" && route.method == "GET")) continue;
    request->params = std::move(params);
    return &route;
  }
  return nullptr;
}

std::optional<std::string> Router::stream_race(const std::string& path) const {
  const auto s = split_path(path);
  if (s.size() == 5 && s[0] == "api" && s[1] == "v1" && s[2] == "races" && !s[3].empty() &&
      s[4] == "stream") {
    return s[3];
  }
  return std::nullopt;
}

namespace {
// Compares in time that depends on the lengths only, not on where the first difference is.
bool same_secret(std::string_view given, std::string_view secret) {
  if (given.size() != secret.size()) return false;
  unsigned char diff = 0;
  for (std::size_t i = 0; i < given.size(); ++i) {
    diff |= static_cast<unsigned char>(given[i] ^ secret[i]);
  }
  return diff == 0;
}
}  // namespace

bool Router::authorized(const HttpRequest& request) const {
  if (token_.empty()) return true;
  constexpr std::string_view kBearer = "Bearer ";
  const std::string_view auth = request.authorization;
  if (auth.substr(0, kBearer.size()) == kBearer &&
      same_secret(auth.substr(std::min(auth.size(), kBearer.size())), token_)) {
    return true;
  }
  const auto it = request.query.find("token");  // browsers cannot set WebSocket headers
  return it != request.query.end() && same_secret(it->second, token_);
}

HttpResponse Router::handle(HttpRequest& request) const {
  bool known = false;
  const Route* route = match(request.method, request.path, &request, &known);
  if (!route) {
    if (known) {
      return error_response(
          api_error(405, "method_not_allowed", request.method + " is not allowed on this path"));
    }
    if (request.method == "GET" && request.path.rfind("/api/", 0) != 0) {
      return static_file(request.path);
    }
    return error_response(api_error(404, "not_found", "no route " + request.path));
  }
  // What stays open when reads are protected: liveness and what a client needs to learn that
  // it needs a token (info says reads_protected) and how to talk to the daemon.
  const bool open_read = route->pattern == "/healthz" || route->pattern == "/api/v1/info" ||
                         route->pattern == "/api/v1/openapi.json";
  if ((route->mutating || (reads_protected() && !open_read)) && !authorized(request)) {
    HttpResponse r = error_response(
        api_error(401, "unauthorized",
                  route->mutating ? "this route needs 'Authorization: Bearer <token>'"
                                  : "this daemon protects reads: 'Authorization: Bearer <token>'"));
    r.headers.emplace_back("WWW-Authenticate", "Bearer");
    return r;
  }
  try {
    return route->handler(request);
  } catch (const std::exception& e) {
    return error_response(api_error(500, "internal", e.what()));
  }
}

HttpResponse Router::static_file(const std::string& path) const {
  namespace fs = std::filesystem;
  auto not_found = [] { return error_response(api_error(404, "not_found", "no such file")); };
  if (web_root_.empty()) return not_found();
  std::string rel = path == "/" ? "index.html" : path.substr(1);
  // Only plain relative names: no "..", no hidden files, no backslashes or NULs.
  for (const auto& part : split_path("/" + rel)) {
    if (part.empty() || part[0] == '.') return not_found();
  }
  if (rel.find_first_of("\\\0", 0, 2) != std::string::npos) return not_found();
  std::error_code ec;
  const fs::path root = fs::canonical(web_root_, ec);
  if (ec) return not_found();
  const fs::path file = fs::weakly_canonical(root / rel, ec);
  if (ec) return not_found();
  const std::string f = file.string(), r = root.string() + "/";
  if (f.compare(0, r.size(), r) != 0 || !fs::is_regular_file(file, ec)) return not_found();
  std::ifstream in(file, std::ios::binary);
  std::ostringstream data;
  data << in.rdbuf();
  HttpResponse out = json_response(200, data.str());
  out.content_type = content_type_of(file);
  out.headers.emplace_back("Cache-Control", "no-cache");
  return out;
}

}  // namespace rapid::server
