#pragma once
// The messages a client sends on /api/v1/races/{id}/stream (docs/api.md): the text of one
// WebSocket message to a plain value, and the daemon's error message back. No Beast here, so the
// fuzzer and the tests reach the same code as the session.
#include <cstdint>
#include <string>
#include <string_view>

#include "json_in.hpp"

namespace rapid::server {

struct WsMessage {
  enum class Type { plan, watch };
  Type type = Type::plan;
  Json id;                // the client's id, echoed in the answer (null when absent)
  Json body;              // plan: the plan request, the message without "type" and "id"
  std::int64_t from = 0;  // watch: the log seq to replay from (0: no replay)
};

// Reads one text message. Errors are the API's (malformed_json, invalid_type,
// invalid_argument); `*id` gets the message's id as soon as it is known, for the error reply.
Expected<WsMessage> parse_ws_message(std::string_view text, Json* id);

// {"type": "error", "id": id, "error": {...}} as compact JSON text.
std::string ws_error_text(const Json& id, const ApiError& error);

}  // namespace rapid::server
