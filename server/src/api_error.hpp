#pragma once
// The server's bad-input channel: an HTTP status, a stable code (docs/api.md's table), a message
// and the JSON path of the offending field. Mapped to {"error": {...}} in exactly one place
// (error_body).
#include <string>

#include "rapid/solver/error.hpp"

namespace rapid::server {

struct ApiError {
  int status = 400;
  std::string code;
  std::string message;
  std::string field;
  // A refusal (429, 503): how long until a retry may be served, in ms; 0 when unknown. Sent as
  // "retry_after_ms" in the error object and, rounded up to whole seconds, as Retry-After.
  double retry_after_ms = 0;
};

inline ApiError api_error(int status, std::string code, std::string message,
                          std::string field = {}) {
  return ApiError{status, std::move(code), std::move(message), std::move(field)};
}

inline ApiError with_retry_after(ApiError error, double ms) {
  error.retry_after_ms = ms;
  return error;
}

// The solver's bad-input errors: invalid_argument is the caller's malformed input (400), the
// rest is well-formed but impossible (422), tracks that cannot be built are 400 invalid_track.
ApiError from_solver(const solver::Error& error);

// {"error": {"code", "message", "field"[, "retry_after_ms"]}} as compact JSON text.
std::string error_body(const ApiError& error);

// A value or an ApiError (T must be default-constructible).
template <typename T>
class Expected {
 public:
  Expected(T value) : value_(std::move(value)), ok_(true) {}  // NOLINT
  Expected(ApiError error) : error_(std::move(error)) {}      // NOLINT
  bool ok() const { return ok_; }
  explicit operator bool() const { return ok_; }
  T& value() { return value_; }
  const T& value() const { return value_; }
  T* operator->() { return &value_; }
  const T* operator->() const { return &value_; }
  T& operator*() { return value_; }
  const ApiError& error() const { return error_; }

 private:
  T value_{};
  ApiError error_;
  bool ok_ = false;
};

}  // namespace rapid::server
