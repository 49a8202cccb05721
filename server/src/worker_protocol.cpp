#include "worker_protocol.hpp"

#include "rapid/io/tournament_json.hpp"

namespace rapid::server::wire {

namespace {

// The message names on the wire: one table, read by encode and decode.
constexpr const char* kOps[] = {"open_race", "close_race", "plan",
                                "simulate",  "sim_state",  "run_races"};
static_assert(std::size(kOps) == std::variant_size_v<Request>);

std::string text(const Json& j) {
  return j.dump(-1, ' ', false, Json::error_handler_t::replace);
}

Json error_json(const ApiError& e) {
  return Json{{"status", e.status},
              {"code", e.code},
              {"message", e.message},
              {"field", e.field},
              {"retry_after_ms", e.retry_after_ms}};
}

ApiError error_from(const Json& e) {
  return with_retry_after(api_error(e.value("status", 500), e.value("code", "internal"),
                                    e.value("message", ""), e.value("field", "")),
                          e.value("retry_after_ms", 0.0));
}

struct Encoder {
  Json& h;
  std::string& body;
  void operator()(const OpenRace& m) const {
    h["race"] = m.race;
    h["definition"] = m.definition;
    body = m.track_json;
  }
  void operator()(const CloseRace& m) const { h["race"] = m.race; }
  void operator()(const Plan& m) const {
    h["race"] = m.race;
    h["queued_ns"] = m.queued_ns;
    if (m.start_by_ns) h["start_by_ns"] = *m.start_by_ns;
    body = text(plan_call_json(m.call));
  }
  void operator()(const Simulate& m) const {
    h["race"] = m.race;
    h["action"] = m.action;
    if (m.realtime) h["realtime"] = *m.realtime;
  }
  void operator()(const SimStateQuery& m) const { h["race"] = m.race; }
  void operator()(const RunRaces& m) const {
    h["options"] = io::tournament_options_json(m.options);
    h["races"] = m.races;
    body = m.track_json;
  }
};

template <std::size_t I = 0>
std::optional<Request> blank(const std::string& op) {
  if constexpr (I < std::variant_size_v<Request>) {
    if (op == kOps[I]) return Request(std::in_place_index<I>);
    return blank<I + 1>(op);
  } else {
    return std::nullopt;
  }
}

}  // namespace

Frame encode(std::uint64_t id, const Request& request) {
  Json h = {{"id", id}, {"op", kOps[request.index()]}};
  std::string body;
  std::visit(Encoder{h, body}, request);
  return Frame{h.dump(), std::move(body)};
}

Frame encode(const Reply& r) {
  Json h = {{"id", r.id}, {"ok", !r.error}};
  if (r.error) h["error"] = error_json(*r.error);
  if (r.skipped) h["skipped"] = true;
  if (r.not_open) h["not_open"] = true;
  std::string body;
  if (r.records) {
    h["records"] = true;
    body = io::race_records_json(*r.records);
  } else if (!r.plan.status.empty()) {
    h["plan"] = {{"status", r.plan.status},
                 {"reason", r.plan.reason},
                 {"planner", r.plan.planner},
                 {"fallback", r.plan.fallback},
                 {"solve_ms", r.plan.solve_ms}};
    body = r.plan.body;
  } else if (!r.state.is_null()) {
    body = text(r.state);
  }
  return Frame{h.dump(), std::move(body)};
}

Frame encode(const Event& e) {
  return Frame{Json{{"event", e.event.kind}, {"race", e.race}}.dump(), e.event.body};
}

Frame encode(const RaceDone& d) {
  return Frame{Json{{"race_done", d.race}}.dump(), {}};
}

Expected<std::pair<std::uint64_t, Request>> decode_request(const Frame& frame) {
  try {
    const Json h = Json::parse(frame.header);
    const std::uint64_t id = h.at("id").get<std::uint64_t>();
    auto request = blank(h.at("op").get<std::string>());
    if (!request) return api_error(500, "internal", "unknown worker request");
    if (auto* m = std::get_if<RunRaces>(&*request)) {
      auto options = io::parse_tournament_options(h.at("options"));
      if (!options) {
        return api_error(500, "internal",
                         "unreadable worker request: options: " + options.error().message,
                         options.error().field);
      }
      *m = RunRaces{frame.body, std::move(*options), h.at("races").get<std::vector<int>>()};
      return std::pair<std::uint64_t, Request>{id, std::move(*request)};
    }
    const std::string race = h.at("race").get<std::string>();
    if (auto* m = std::get_if<OpenRace>(&*request)) {
      *m = OpenRace{race, h.at("definition"), frame.body};
    } else if (auto* m = std::get_if<CloseRace>(&*request)) {
      m->race = race;
    } else if (auto* m = std::get_if<Plan>(&*request)) {
      m->race = race;
      m->queued_ns = h.at("queued_ns").get<std::int64_t>();
      if (h.contains("start_by_ns")) m->start_by_ns = h["start_by_ns"].get<std::int64_t>();
      const Json call = Json::parse(frame.body);
      m->call = plan_call_from_json(call, static_cast<int>(call.at("states").size()));
    } else if (auto* m = std::get_if<Simulate>(&*request)) {
      m->race = race;
      m->action = h.at("action").get<std::string>();
      if (h.contains("realtime")) m->realtime = h["realtime"].get<bool>();
    } else if (auto* m = std::get_if<SimStateQuery>(&*request)) {
      m->race = race;
    }
    return std::pair<std::uint64_t, Request>{id, std::move(*request)};
  } catch (const std::exception& e) {
    return api_error(500, "internal", std::string("unreadable worker request: ") + e.what());
  }
}

std::uint64_t request_id(const Frame& frame) {
  try {
    return Json::parse(frame.header).at("id").get<std::uint64_t>();
  } catch (const std::exception&) {
    return 0;
  }
}

std::optional<FromWorker> decode_from_worker(const Frame& frame) {
  try {
    const Json h = Json::parse(frame.header);
    if (h.contains("race_done")) return FromWorker(RaceDone{h["race_done"].get<int>()});
    if (h.contains("event")) {
      return FromWorker(Event{h.at("race").get<std::string>(),
                              SimEvent{h.at("event").get<std::string>(), frame.body}});
    }
    Reply r;
    r.id = h.at("id").get<std::uint64_t>();
    if (!h.at("ok").get<bool>()) r.error = error_from(h.at("error"));
    r.skipped = h.value("skipped", false);
    r.not_open = h.value("not_open", false);
    if (h.value("records", false)) {
      auto records = io::parse_race_records(frame.body);
      if (records) {
        r.records = std::move(*records);
      } else {
        r.error = api_error(500, "internal",
                            "unreadable records from the worker: " + records.error().message);
      }
    } else if (h.contains("plan")) {
      const Json& p = h["plan"];
      r.plan.status = p.at("status").get<std::string>();
      r.plan.reason = p.at("reason").get<std::string>();
      r.plan.planner = p.at("planner").get<std::string>();
      r.plan.fallback = p.at("fallback").get<bool>();
      r.plan.solve_ms = p.at("solve_ms").get<double>();
      r.plan.body = frame.body;
    } else if (!frame.body.empty()) {
      r.state = Json::parse(frame.body);
    }
    return FromWorker(std::move(r));
  } catch (const std::exception&) {
    return std::nullopt;
  }
}

}  // namespace rapid::server::wire
