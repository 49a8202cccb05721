#pragma once
// Plain request/response values between the HTTP transport (http_server.cpp) and the routes
// (routes.cpp), so routes know nothing of Beast.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "api_error.hpp"
#include "json_in.hpp"

namespace rapid::server {

struct HttpRequest {
  std::string method;  // "GET", "POST", ...
  std::string path;    // decoded path, no query
  std::map<std::string, std::string> query;
  std::map<std::string, std::string> params;  // {name} segments of the matched route
  std::string body;
  // A WebSocket plan message's request, parsed already (`body` is then empty): the message goes
  // through the same route as POST .../plan.
  Json* parsed_body = nullptr;  // taken (moved) by the route
  std::string content_type;
  std::string authorization;
  std::string request_id;
  std::chrono::steady_clock::time_point started;
};

struct HttpResponse {
  int status = 200;
  std::string content_type = "application/json";
  std::string body;
  std::vector<std::pair<std::string, std::string>> headers;
};

inline HttpResponse json_response(int status, std::string body) {
  HttpResponse r;
  r.status = status;
  r.body = std::move(body);
  return r;
}

// Retry-After is whole seconds (RFC 9110), at least 1; retry_after_ms in the body is precise.
inline HttpResponse error_response(const ApiError& e) {
  HttpResponse r = json_response(e.status, error_body(e));
  if (e.retry_after_ms > 0) {
    r.headers.emplace_back(
        "Retry-After",
        std::to_string(std::max(1L, static_cast<long>(std::ceil(e.retry_after_ms / 1000)))));
  }
  return r;
}

}  // namespace rapid::server
