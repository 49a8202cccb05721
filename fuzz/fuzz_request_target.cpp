// libFuzzer target: the request target (path and query string) of every route, as the server
// reads it: split_target (percent-decoding, the query's pairs), the integer parameters of the log
// route (query_int), and the form that is logged (loggable_target), which must hide every token.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "request_target.hpp"

using namespace rapid::server;

namespace {

bool has_nul(const std::string& s) {
  return s.find('\0') != std::string::npos;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view target(reinterpret_cast<const char*>(data), size);
  // Beast's request-line parser hands over only targets of bytes 0x21-0x7e and 0x80-0xff
  // (is_pathchar): anything else is a 400 before our code runs.
  for (const unsigned char c : target) {
    if (c <= 0x20 || c == 0x7f) return 0;
  }
  HttpRequest r;
  const bool ok = split_target(target, &r);
  const std::string logged = loggable_target(target);
  if (!ok) return 0;
  if (r.path.empty() || r.path[0] != '/' || has_nul(r.path)) __builtin_trap();
  for (const auto& [key, value] : r.query) {
    if (key.empty() || has_nul(key) || has_nul(value)) __builtin_trap();
  }
  for (const char* key : {"from", "limit"}) {
    if (auto v = query_int(r, key, -1); v && *v < -1) __builtin_trap();
  }
  // What is logged reads as the same request, but for the token's value.
  HttpRequest seen;
  if (!split_target(logged, &seen) || seen.path != r.path) __builtin_trap();
  if (const auto it = seen.query.find("token"); it != seen.query.end()) {
    if (!it->second.empty() && it->second != "***") __builtin_trap();
  }
  return 0;
}
