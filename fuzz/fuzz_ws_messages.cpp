// libFuzzer target: the text of one message a client sends on /api/v1/races/{id}/stream, through
// what the daemon's WebSocket session does with it: parse_ws_message, then for "plan" the plan
// request reader the registry calls, and the answer's framing; for errors, the error message.
// Crashes, sanitizer reports and escaping exceptions are bugs; error answers are fine, but every
// answer must be one JSON object with the client's id.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "fixtures.hpp"
#include "ws_message.hpp"

using namespace rapid::server;

namespace {

void check_error_text(const Json& id, const ApiError& e) {
  const Json back = Json::parse(ws_error_text(id, e));
  if (back.at("type") != "error" || back.at("id") != id) __builtin_trap();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  Json id;
  auto message = parse_ws_message(text, &id);
  if (!message) {
    check_error_text(id, message.error());
    return 0;
  }
  if (message->id != id) __builtin_trap();
  if (message->type == WsMessage::Type::watch) {
    if (message->from < 0) __builtin_trap();
    return 0;
  }
  if (message->body.contains("type") || message->body.contains("id")) __builtin_trap();
  const auto& race = rapid::fuzz::two_agents();
  auto call = parse_plan_request(message->body, race, *rapid::fuzz::hairpin(), Limits{});
  if (!call) {
    check_error_text(id, call.error());
    return 0;
  }
  // The session splices the id into the worker's answer: the result must stay one object.
  const std::string answer = R"({"stamp":0,"ego":"ego"})";
  const std::string framed = "{\"type\":\"plan\",\"id\":" + id.dump() + "," + answer.substr(1);
  if (Json::parse(framed).at("id") != id) __builtin_trap();
  return 0;
}
