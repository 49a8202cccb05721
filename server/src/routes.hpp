#pragma once
// The route table of /api/v1 and friends: every route's method, path pattern, whether it mutates
// (bearer token), its summary, and its handler. The OpenAPI document is generated from this one
// table, so the two cannot drift apart.
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "http_types.hpp"
#include "json_in.hpp"

namespace rapid::server {

class Registry;
class Metrics;

struct Route {
  std::string method;
  std::string pattern;  // "/api/v1/races/{id}/plan"
  bool mutating = false;
  bool websocket = false;  // served by the WebSocket upgrade, not by `handler`
  std::string summary;
  std::string request_schema;   // components/schemas name, or ""
  std::string response_schema;  // components/schemas name, or ""
  std::string response_type = "application/json";
  std::function<HttpResponse(HttpRequest&)> handler;
};

class Router {
 public:
  // protect_reads: every route but /healthz, /api/v1/info and /api/v1/openapi.json needs the
  // token (mutating routes always do, when there is one).
  Router(Registry* registry, Metrics* metrics, std::string web_root, std::string token,
         bool protect_reads = false);
  // Matches and runs a route (404 / 405 / 401 as JSON errors); static files under web_root.
  HttpResponse handle(HttpRequest& request) const;
  // The WebSocket route's race id if `path` is one, else nullopt.
  std::optional<std::string> stream_race(const std::string& path) const;
  bool authorized(const HttpRequest& request) const;
  // Reads need the token too: the WebSocket stream is refused 401 before the upgrade without it.
  bool reads_protected() const { return protect_reads_ && !token_.empty(); }
  const std::vector<Route>& routes() const { return routes_; }
  Json openapi() const;

 private:
  const Route* match(const std::string& method, const std::string& path, HttpRequest* request,
                     bool* path_known) const;
  HttpResponse static_file(const std::string& path) const;
  Registry* registry_;
  Metrics* metrics_;
  std::string web_root_;
  std::string token_;
  bool protect_reads_ = false;
  std::vector<Route> routes_;
};

}  // namespace rapid::server
