#pragma once
// Bad-input channel of the solver library: an error value with a stable code, a message and the
// name of the offending field. Programmer bugs are asserts; solve outcomes are a status inside
// PlanResult. Nothing here throws.
#include <cassert>
#include <optional>
#include <string>
#include <utility>
#include <variant>

namespace rapid::solver {

enum class ErrorCode {
  invalid_argument,  // wrong size, NaN, out of range: the caller's input is malformed
  out_of_range,      // well-formed but outside what the model or options allow
  invalid_track,     // a track that cannot be built (too few points, self-overlap, ...)
  parse_error,       // a file or text that could not be read (I/O layer)
  io_error,          // a file that could not be opened or written (I/O layer)
};

const char* to_string(ErrorCode code);

struct Error {
  ErrorCode code = ErrorCode::invalid_argument;
  std::string message;
  std::string field;  // dotted path of the offending input, e.g. "states[1][2]"; may be empty
};

inline Error make_error(ErrorCode code, std::string message, std::string field = {}) {
  return Error{code, std::move(message), std::move(field)};
}

// A value or an Error (std::expected is C++23; this is the part of it we use).
template <typename T>
class Result {
 public:
  Result(T value) : v_(std::move(value)) {}      // NOLINT(google-explicit-constructor)
  Result(Error error) : v_(std::move(error)) {}  // NOLINT(google-explicit-constructor)

  bool ok() const { return std::holds_alternative<T>(v_); }
  explicit operator bool() const { return ok(); }

  T& value() & {
    assert(ok());
    return std::get<T>(v_);
  }
  const T& value() const& {
    assert(ok());
    return std::get<T>(v_);
  }
  T&& value() && {
    assert(ok());
    return std::get<T>(std::move(v_));
  }
  const Error& error() const {
    assert(!ok());
    return std::get<Error>(v_);
  }
  T* operator->() { return &value(); }
  const T* operator->() const { return &value(); }
  T& operator*() & { return value(); }
  const T& operator*() const& { return value(); }

 private:
  std::variant<T, Error> v_;
};

// For functions that return nothing but can fail.
struct Ok {};
using Status = Result<Ok>;

}  // namespace rapid::solver
