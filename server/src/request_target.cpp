#include "request_target.hpp"

namespace rapid::server {

namespace {

int hex_value(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

// Percent-decoding; false on a malformed escape or a decoded NUL.
bool url_decode(std::string_view in, std::string* out, bool plus_is_space) {
  out->clear();
  for (std::size_t k = 0; k < in.size(); ++k) {
    char c = in[k];
    if (c == '%') {
      if (k + 2 >= in.size()) return false;
      const int hi = hex_value(in[k + 1]), lo = hex_value(in[k + 2]);
      if (hi < 0 || lo < 0) return false;
      c = static_cast<char>(hi * 16 + lo);
      if (c == '\0') return false;
      k += 2;
    } else if (c == '+' && plus_is_space) {
      c = ' ';
    }
    out->push_back(c);
  }
  return true;
}

}  // namespace

bool split_target(std::string_view target, HttpRequest* r) {
  const auto q = target.find('?');
  if (!url_decode(target.substr(0, q), &r->path, false)) return false;
  if (r->path.empty() || r->path[0] != '/') return false;
  if (q == std::string_view::npos) return true;
  std::string_view rest = target.substr(q + 1);
  while (!rest.empty()) {
    const auto amp = rest.find('&');
    const std::string_view pair = rest.substr(0, amp);
    const auto eq = pair.find('=');
    std::string key, value;
    if (!url_decode(pair.substr(0, eq), &key, true)) return false;
    if (eq != std::string_view::npos && !url_decode(pair.substr(eq + 1), &value, true)) {
      return false;
    }
    if (!key.empty()) r->query[key] = value;
    if (amp == std::string_view::npos) break;
    rest = rest.substr(amp + 1);
  }
  return true;
}

std::string loggable_target(std::string_view target) {
  const auto q = target.find('?');
  if (q == std::string_view::npos) return std::string(target);
  std::string out(target.substr(0, q + 1));
  std::string_view rest = target.substr(q + 1);
  for (;;) {
    const auto amp = rest.find('&');
    const std::string_view pair = rest.substr(0, amp);
    const auto eq = pair.find('=');
    // The key as split_target reads it: "%74oken" is the token too.
    std::string key;
    if (eq != std::string_view::npos && eq + 1 < pair.size() &&
        url_decode(pair.substr(0, eq), &key, true) && key == "token") {
      out.append(pair.substr(0, eq + 1));
      out += "***";
    } else {
      out.append(pair);
    }
    if (amp == std::string_view::npos) break;
    out += '&';
    rest = rest.substr(amp + 1);
  }
  return out;
}

Expected<std::int64_t> query_int(const HttpRequest& request, const std::string& key,
                                 std::int64_t fallback) {
  const auto it = request.query.find(key);
  if (it == request.query.end()) return fallback;
  const std::string& v = it->second;
  if (v.empty() || v.size() > 18 || v.find_first_not_of("0123456789") != std::string::npos) {
    return api_error(400, "invalid_query", "expected a non-negative integer", key);
  }
  return std::stoll(v);
}

}  // namespace rapid::server
