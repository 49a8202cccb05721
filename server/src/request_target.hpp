#pragma once
// The request target as the daemon reads it: the percent-decoded path, the query's parameters,
// integer parameters, and the form of the target that may be logged. No Beast here, so the
// fuzzer (fuzz/fuzz_request_target.cpp) reaches the same code as the server.
#include <cstdint>
#include <string>
#include <string_view>

#include "http_types.hpp"

namespace rapid::server {

// Fills r->path and r->query; false for a malformed escape, a decoded NUL or a path that does not
// start with '/'. '+' is a space in the query only; a repeated key keeps its last value.
bool split_target(std::string_view target, HttpRequest* r);

// The target with the value of every `token` query parameter (browsers' WebSocket credential)
// replaced by "***", so no credential reaches a log file.
std::string loggable_target(std::string_view target);

// A non-negative integer query parameter (`fallback` when absent), else invalid_query.
Expected<std::int64_t> query_int(const HttpRequest& request, const std::string& key,
                                 std::int64_t fallback);

}  // namespace rapid::server
