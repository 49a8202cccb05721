#pragma once
// Strict reading of request bodies: every field is checked for its type, unknown fields and
// non-finite numbers are errors naming the field's JSON path. Nothing here throws to the caller.
#include <Eigen/Core>
#include <initializer_list>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>

#include "api_error.hpp"

namespace rapid::server {

using Json = nlohmann::json;

inline constexpr int kMaxJsonDepth = 32;

// Parses a body: malformed_json for text that is not JSON or nests deeper than kMaxJsonDepth;
// numbers that overflow a double are not_finite.
Expected<Json> parse_json_body(std::string_view text);

// Reads one JSON object's fields. Each getter records the key as known; finish() reports the
// first key that was never asked for (unknown_field). Errors stick: after the first one, getters
// do nothing and error() returns it.
class ObjectReader {
 public:
  ObjectReader(const Json& object, std::string path);
  bool ok() const { return !error_; }
  const ApiError& error() const { return *error_; }
  void fail(ApiError error);
  const std::string& path() const { return path_; }
  std::string field(std::string_view key) const;

  bool has(std::string_view key);  // present and not null; records the key
  std::optional<double> number(std::string_view key, bool required = false);
  std::optional<int> integer(std::string_view key, bool required = false);
  std::optional<bool> boolean(std::string_view key, bool required = false);
  std::optional<std::string> string(std::string_view key, bool required = false);
  // Objects and arrays are returned as pointers into the document (null when absent).
  const Json* object(std::string_view key, bool required = false);
  const Json* array(std::string_view key, bool required = false);
  // A flat array of finite numbers.
  std::optional<Eigen::VectorXd> vector(std::string_view key, bool required = false);

  // unknown_field for any key not asked for.
  void finish();

 private:
  const Json* get(std::string_view key, bool required);
  const Json& object_;
  std::string path_;
  std::vector<std::string> known_;
  std::optional<ApiError> error_;
};

// A flat array of finite numbers at `path` (invalid_type / not_finite otherwise).
Expected<Eigen::VectorXd> read_vector(const Json& value, const std::string& path);

// Plain identifiers: [A-Za-z0-9_-]{1,64}.
bool is_plain_identifier(std::string_view text);

// JSON for a finite double, null otherwise.
inline Json number_or_null(double v) {
  return std::isfinite(v) ? Json(v) : Json(nullptr);
}
Json vector_json(const Eigen::VectorXd& v);
// The inner object of an error answer (HTTP and WebSocket): {"code", "message", "field"} and
// "retry_after_ms" when the error is a refusal that says when to retry.
Json error_object(const ApiError& error);

}  // namespace rapid::server
