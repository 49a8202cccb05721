#include "rapid/solver/error.hpp"

namespace rapid::solver {

const char* to_string(ErrorCode code) {
  switch (code) {
    case ErrorCode::invalid_argument:
      return "invalid_argument";
    case ErrorCode::out_of_range:
      return "out_of_range";
    case ErrorCode::invalid_track:
      return "invalid_track";
    case ErrorCode::parse_error:
      return "parse_error";
    case ErrorCode::io_error:
      return "io_error";
  }
  return "unknown";
}

}  // namespace rapid::solver
