#include "ws_message.hpp"

#include <algorithm>

namespace rapid::server {

Expected<WsMessage> parse_ws_message(std::string_view text, Json* id) {
  *id = Json(nullptr);
  auto doc = parse_json_body(text);
  if (!doc) return doc.error();
  if (!doc->is_object()) return api_error(400, "invalid_type", "expected an object");
  WsMessage m;
  if (const auto it = doc->find("id"); it != doc->end()) m.id = *it;
  *id = m.id;
  // Type-checked before it is read: nlohmann's value() throws on a non-string "type", and an
  // exception here would end the connection's thread and with it the daemon.
  const auto type = doc->find("type");
  if (type == doc->end() || !type->is_string() || (*type != "plan" && *type != "watch")) {
    return api_error(400, "invalid_argument", "type is 'plan' or 'watch'", "type");
  }
  if (*type == "watch") {
    m.type = WsMessage::Type::watch;
    if (const auto from = doc->find("from"); from != doc->end() && from->is_number_integer()) {
      // Seqs above 2^63 wrap negative: like any seq < 1, no replay.
      m.from = std::max<std::int64_t>(0, from->get<std::int64_t>());
    }
    return m;
  }
  m.type = WsMessage::Type::plan;
  doc->erase("type");
  doc->erase("id");
  m.body = std::move(*doc);
  return m;
}

std::string ws_error_text(const Json& id, const ApiError& e) {
  const Json m = {{"type", "error"}, {"id", id}, {"error", error_object(e)}};
  return m.dump(-1, ' ', false, Json::error_handler_t::replace);
}

}  // namespace rapid::server
