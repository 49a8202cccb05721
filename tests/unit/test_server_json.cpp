// The daemon's JSON mapping: strict reading (every malformed input is an error naming its field,
// never a crash or a silently wrong value) and the race definition round trip.
#include <doctest/doctest.h>

#include "config.hpp"
#include "frame.hpp"
#include "http_types.hpp"
#include "json_in.hpp"
#include "race_json.hpp"
#include "rapid/io/options_json.hpp"
#include "rapid/sim/builtin_tracks.hpp"
#include "worker_protocol.hpp"
#include "ws_message.hpp"

#include <sys/socket.h>
#include <unistd.h>

using namespace rapid::server;

namespace {

std::shared_ptr<const rapid::solver::Track> hairpin() {
  static auto t =
      std::make_shared<const rapid::solver::Track>(rapid::sim::builtin_track("hairpin").value());
  return t;
}

TrackLookup lookup() {
  return [](const std::string& n) { return n == "hairpin" ? hairpin() : nullptr; };
}

Expected<RaceDef> race(const std::string& text) {
  auto body = parse_json_body(text);
  REQUIRE(body.ok());
  return parse_race_def(*body, Limits{}, lookup());
}

void expect_error(const Expected<RaceDef>& r, int status, const std::string& code,
                  const std::string& field) {
  REQUIRE_FALSE(r.ok());
  CHECK(r.error().status == status);
  CHECK(r.error().code == code);
  CHECK(r.error().field == field);
}

const char* kTwo = R"({"track": "hairpin", "agents": [
  {"id": "ego", "model": "dubins", "v_max": 2.4, "planner": "rapid"},
  {"id": "opp", "model": "dubins", "v_max": 2.5, "planner": "reactive"}]})";

}  // namespace

TEST_CASE("bodies: malformed, too deep, non-finite") {
  CHECK(parse_json_body("{").error().code == "malformed_json");
  CHECK(parse_json_body("NaN").error().code == "malformed_json");
  CHECK(parse_json_body(std::string(40, '[') + std::string(40, ']')).error().code ==
        "malformed_json");
  CHECK(parse_json_body(std::string(30, '[') + std::string(30, ']')).ok());
  // Brackets inside strings do not count as depth.
  CHECK(parse_json_body("{\"a\": \"" + std::string(100, '[') + "\"}").ok());
  auto big = parse_json_body(R"({"x": [1, 1e400]})");
  REQUIRE_FALSE(big.ok());
  CHECK(big.error().code == "not_finite");
  CHECK(big.error().field == "x[1]");
  CHECK(parse_json_body(R"({"x": -1e400})").error().code == "not_finite");
  CHECK(parse_json_body(R"({"a": {"b": [0, [1, 2e999]]}})").error().field == "a.b[1][1]");
  CHECK(parse_json_body(R"({"a": 1, "v": 1e999})").error().field == "v");
}

TEST_CASE("race definitions: defaults filled, round trip exact") {
  auto r = race(kTwo);
  if (!r.ok()) FAIL(r.error().code << " " << r.error().field << " " << r.error().message);
  CHECK(r->agents.size() == 2);
  CHECK(r->agents[1].planner == rapid::solver::PlannerKind::reactive);
  CHECK(r->agents[0].spec.limits.v_max == 2.4);
  CHECK(r->options.horizon == rapid::solver::PlannerOptions{}.horizon);
  const Json j = race_def_json(*r);
  auto again = parse_race_def(j, Limits{}, lookup());
  REQUIRE(again.ok());
  CHECK(race_def_json(*again) == j);
}

TEST_CASE("race definitions: every planner option is read and written back") {
  // Each option away from its default: what GET /api/v1/races/{id} and the race log write
  // (io::planner_options_json) is what POST /api/v1/races reads, field for field.
  const auto not_default = rapid::solver::PlannerOptions{}.solver == rapid::solver::SolverKind::ipm
                               ? rapid::solver::SolverKind::ipopt
                               : rapid::solver::SolverKind::ipm;
  const Json planner = {{"horizon", 7},
                        {"solver", rapid::solver::to_string(not_default)},
                        {"dt", 0.05},
                        {"d_min", 0.4},
                        {"safety_margin", 0.15},
                        {"track_margin", 0.02},
                        {"alpha_active", 0.2},
                        {"alpha_inactive", 0.01},
                        {"active_threshold_m2", 3.0},
                        {"attract_inside_margin", false},
                        {"deadline_ms", 40.0},
                        {"max_iterations", 45},
                        {"tolerance", 1e-5},
                        {"warm_start", false},
                        {"collision_prune_margin", 0.75},
                        {"seibr_max_rounds", 2},
                        {"seibr_tolerance", 0.02},
                        {"seibr_alpha_s", 0.5},
                        {"seibr_neighbourhood", 4.0},
                        {"equilibrium", "ego_best"},
                        {"equilibrium_starts", 3}};
  Json body = Json::parse(kTwo);
  body["planner"] = planner;
  auto r = parse_race_def(body, Limits{}, lookup());
  if (!r.ok()) FAIL(r.error().code << " " << r.error().field << " " << r.error().message);
  CHECK_FALSE(r->options.attract_inside_margin);
  CHECK(r->options.seibr_neighbourhood == 4.0);
  const Json written = race_def_json(*r)["planner"];
  CHECK(written == planner);
  const Json defaults = rapid::io::planner_options_json(rapid::solver::PlannerOptions{});
  for (const auto& [key, value] : defaults.items()) {
    CAPTURE(key);
    CHECK(planner.contains(key));  // this test sets every option the solver has
    CHECK(value != planner[key]);  // away from its default
  }
}

TEST_CASE("race definitions: every error names its field") {
  expect_error(race(R"({"agents": []})"), 400, "missing_field", "track");
  expect_error(race(R"({"track": "nope", "agents": [{"id": "a", "model": "dubins"}]})"), 404,
               "not_found", "track");
  expect_error(race(R"({"track": "../x", "agents": [{"id": "a", "model": "dubins"}]})"), 400,
               "invalid_name", "track");
  expect_error(race(R"({"track": "hairpin", "agents": [{"id": "a", "model": "dubins"}], "x": 1})"),
               400, "unknown_field", "x");
  expect_error(race(R"({"track": "hairpin", "agents": [{"id": "a", "model": "car"}]})"), 422,
               "out_of_range", "agents[0].model");
  expect_error(
      race(R"({"track": "hairpin", "agents": [{"id": "a", "model": "dubins", "v_max": "2"}]})"),
      400, "invalid_type", "agents[0].v_max");
  expect_error(race(R"({"track": "hairpin", "agents": [{"id": "a", "model": "dubins"},
                                                      {"id": "a", "model": "dubins"}]})"),
               400, "duplicate_agent", "agents[1].id");
  expect_error(race(R"({"track": "hairpin", "agents": [{"id": "a", "model": "dubins"}],
                        "planner": {"horizon": 0}})"),
               422, "out_of_range", "planner.horizon");
  expect_error(race(R"({"track": "hairpin", "agents": [{"id": "a", "model": "dubins"}],
                        "planner": {"solver": "mumps"}})"),
               422, "out_of_range", "planner.solver");
  expect_error(race(R"({"track": "hairpin", "agents": [{"id": "a", "model": "dubins"}],
                        "planner": {"solver": 1}})"),
               400, "invalid_type", "planner.solver");
  expect_error(race(R"({"track": "hairpin", "agents": [{"id": "a", "model": "dubins"}],
                        "planner": {"horizon": 1000000}})"),
               422, "out_of_range", "planner.horizon");
  expect_error(race(R"({"track": "hairpin", "agents": [{"id": "a", "model": "dubins"}],
                        "planner": {"horizon": 2.5}})"),
               400, "invalid_type", "planner.horizon");
  // Read by rapid_io's one planner-options reader: its faults keep the API's codes.
  expect_error(race(R"({"track": "hairpin", "agents": [{"id": "a", "model": "dubins"}],
                        "planner": {"bogus": 1}})"),
               400, "unknown_field", "planner.bogus");
  expect_error(race(R"({"track": "hairpin", "agents": [{"id": "a", "model": "dubins"}],
                        "planner": {"warm_start": "yes"}})"),
               400, "invalid_type", "planner.warm_start");
  expect_error(race(R"({"track": "hairpin", "agents": [{"id": "a", "model": "dubins"}],
                        "planner": {"seibr_max_rounds": 1e12}})"),
               422, "out_of_range", "planner.seibr_max_rounds");
  expect_error(race(R"({"track": "hairpin", "agents": [{"id": "a", "model": "dubins",
                        "initial_state": [0, 0, 1]}]})"),
               400, "wrong_size", "agents[0].initial_state");
  expect_error(
      race(R"({"track": "hairpin", "agents": [{"id": "a", "model": "dubins", "v_max": -1}]})"), 422,
      "out_of_range", "agents[0].v_max");
  std::string many = R"({"track": "hairpin", "agents": [)";
  for (int k = 0; k < 11; ++k) {
    many += (k ? "," : "") + std::string(R"({"id": "a)") + std::to_string(k) +
            R"(", "model": "dubins"})";
  }
  expect_error(race(many + "]}"), 422, "out_of_range", "agents");
}

TEST_CASE("plan requests: sizes, ids, plausibility; the worker form round-trips") {
  auto def = race(kTwo);
  REQUIRE(def.ok());
  auto plan = [&](const std::string& text) {
    auto body = parse_json_body(text);
    REQUIRE(body.ok());
    return parse_plan_request(*body, *def, *hairpin(), Limits{});
  };
  auto ok = plan(R"({"stamp": 1.5, "states": {"ego": [0, -0.4, 1, 0], "opp": [-1.2, 0.35, 1, 0]},
                     "ego": "opp", "deadline_ms": 20})");
  REQUIRE(ok.ok());
  CHECK(ok->ego == 1);
  CHECK(ok->request.deadline_ms == doctest::Approx(20));
  const PlanCall back = plan_call_from_json(plan_call_json(*ok), 2);
  CHECK(back.ego == 1);
  CHECK(back.request.stamp == 1.5);
  CHECK(*back.request.states[0] == *ok->request.states[0]);
  // One agent left out: it is not in the race any more.
  auto one = plan(R"({"states": {"ego": [0, -0.4, 1, 0]}})");
  REQUIRE(one.ok());
  CHECK_FALSE(one->request.states[1].has_value());

  auto err = [&](const std::string& text, const std::string& code, const std::string& field) {
    auto r = plan(text);
    REQUIRE_FALSE(r.ok());
    CHECK(r.error().code == code);
    CHECK(r.error().field == field);
  };
  err(R"({"states": {"ego": [0, 0, 1]}})", "wrong_size", "states.ego");
  err(R"({"states": {"ego": [0, 0, 1, "x"]}})", "invalid_type", "states.ego[3]");
  err(R"({"states": {"who": [0, 0, 1, 0]}})", "unknown_agent", "states.who");
  err(R"({"states": {"opp": [0, 0, 1, 0]}})", "missing_field", "states.ego");
  err(R"({"states": {"ego": [0, 0, 1, 0]}, "ego": "zz"})", "unknown_agent", "ego");
  err(R"({"states": {"ego": [1000, 0, 1, 0]}})", "implausible_state", "states.ego");
  err(R"({"states": {"ego": [0, 0, 100, 0]}})", "implausible_state", "states.ego[2]");
  err(R"({"states": {"ego": [0, 0, 1, 0]}, "certify": 1})", "invalid_type", "certify");
  err(R"({"states": [[0, 0, 1, 0]]})", "invalid_type", "states");
  err(R"({"states": {"ego": [0, 0, 1, 0]}, "deadline_ms": -1})", "out_of_range", "deadline_ms");
}

TEST_CASE("config files: fields, limits, unknown keys, no token in files") {
  ServerConfig c;
  REQUIRE(read_config_json(R"({"listen": "0.0.0.0:9000", "limits": {"max_agents": 4}})", &c).ok());
  CHECK(c.listen == "0.0.0.0:9000");
  CHECK(c.limits.max_agents == 4);
  CHECK(read_config_json(R"({"limits": {"max_agnets": 4}})", &c).error().field ==
        "limits.max_agnets");
  CHECK(read_config_json(R"({"token": "x"})", &c).error().field == "token");
  CHECK(read_config_json(R"({"limits": {"min_dt": 2, "max_dt": 1}})", &c).error().code ==
        "out_of_range");
  // The lingering close's bounds: read, reported, negative refused by name.
  c = ServerConfig{};
  REQUIRE(read_config_json(R"({"limits": {"linger_ms": 0, "linger_bytes": 4096}})", &c).ok());
  CHECK(c.limits.linger_ms == 0);
  CHECK(c.limits.linger_bytes == 4096);
  CHECK(limits_json(c.limits)["linger_bytes"] == 4096);
  CHECK(read_config_json(R"({"limits": {"linger_ms": -1}})", &c).error().field ==
        "limits.linger_ms");
  CHECK(read_config_json(R"({"limits": {"linger_bytes": -1}})", &c).error().field ==
        "limits.linger_bytes");
}

TEST_CASE("identifiers") {
  CHECK(is_plain_identifier("hairpin_2-b"));
  CHECK_FALSE(is_plain_identifier(""));
  CHECK_FALSE(is_plain_identifier("a/b"));
  CHECK_FALSE(is_plain_identifier(".."));
  CHECK_FALSE(is_plain_identifier(std::string(65, 'a')));
}

TEST_CASE("worker frames: header and body survive, EOF is reported") {
  int fds[2];
  REQUIRE(::socketpair(AF_UNIX, SOCK_STREAM, 0, fds) == 0);
  REQUIRE(write_frame(fds[0], R"({"id":1})", R"({"a":"x\ny"})"));
  REQUIRE(write_frame(fds[0], R"({"id":2})"));
  Frame f;
  REQUIRE(read_frame(fds[1], &f));
  CHECK(f.header == R"({"id":1})");
  CHECK(f.body == R"({"a":"x\ny"})");
  REQUIRE(read_frame(fds[1], &f));
  CHECK(f.header == R"({"id":2})");
  CHECK(f.body.empty());
  ::close(fds[0]);
  CHECK_FALSE(read_frame(fds[1], &f));
  ::close(fds[1]);
}

TEST_CASE("worker protocol: RunRaces, its records and its progress round-trip") {
  wire::RunRaces m;
  m.track_json = R"({"points": [[0, 0, 1, 1], [1, 0, 1, 1]]})";
  m.options.seed = 18446744073709551557ULL;
  m.options.starts = 5;
  m.options.planner.solver = rapid::solver::SolverKind::ipopt;
  m.options.sampling.speed = 1.0 / 3.0;
  m.races = {1, 3};
  const Frame frame = wire::encode(7, wire::Request(m));
  auto decoded = wire::decode_request(frame);
  REQUIRE(decoded.ok());
  CHECK(decoded->first == 7);
  const auto* r = std::get_if<wire::RunRaces>(&decoded->second);
  REQUIRE(r != nullptr);
  CHECK(r->track_json == m.track_json);
  CHECK(r->races == m.races);
  CHECK(r->options.seed == m.options.seed);
  CHECK(r->options.starts == 5);
  CHECK(r->options.planner.solver == rapid::solver::SolverKind::ipopt);
  CHECK(r->options.sampling.speed == m.options.sampling.speed);

  rapid::sim::RaceRecord record;
  record.race = 3;
  record.seed = 42;
  record.planners = {rapid::solver::PlannerKind::rapid, rapid::solver::PlannerKind::reactive};
  record.v_max = {2.4, 2.5};
  record.solve_ms = {{1.0 / 3.0}, {}};
  wire::Reply reply;
  reply.id = 7;
  reply.records = std::vector<rapid::sim::RaceRecord>{record};
  auto back = wire::decode_from_worker(wire::encode(reply));
  REQUIRE(back.has_value());
  const auto* answer = std::get_if<wire::Reply>(&*back);
  REQUIRE(answer != nullptr);
  CHECK(answer->id == 7);
  CHECK_FALSE(answer->error.has_value());
  REQUIRE(answer->records.has_value());
  REQUIRE(answer->records->size() == 1);
  CHECK(answer->records->front().race == 3);
  CHECK(answer->records->front().planners == record.planners);
  CHECK(answer->records->front().solve_ms == record.solve_ms);

  auto done = wire::decode_from_worker(wire::encode(wire::RaceDone{3}));
  REQUIRE(done.has_value());
  REQUIRE(std::holds_alternative<wire::RaceDone>(*done));
  CHECK(std::get<wire::RaceDone>(*done).race == 3);

  // Options the worker cannot read: an error naming the field, and its reply still finds the
  // caller (request_id), who would otherwise wait for it forever.
  Frame bad = frame;
  bad.header = R"({"id": 9, "op": "run_races", "options": {"seed": "x"}, "races": [1]})";
  auto refused = wire::decode_request(bad);
  REQUIRE_FALSE(refused.ok());
  CHECK(refused.error().field == "seed");
  CHECK(wire::request_id(bad) == 9);
}

TEST_CASE("error answers: the field's path, and when to retry a refusal") {
  const Json plain =
      Json::parse(error_body(api_error(400, "invalid_type", "expected a number", "x")));
  CHECK(plain["error"]["code"] == "invalid_type");
  CHECK(plain["error"]["field"] == "x");
  CHECK_FALSE(plain["error"].contains("retry_after_ms"));  // not a refusal: no retry hint
  CHECK(error_response(api_error(400, "invalid_type", "")).headers.empty());

  const ApiError refused = with_retry_after(api_error(503, "overloaded", "busy"), 1234.2);
  CHECK(Json::parse(error_body(refused))["error"]["retry_after_ms"] == 1235);  // rounded up
  const Json ws = Json::parse(ws_error_text(Json(7), refused));
  CHECK(ws["type"] == "error");
  CHECK(ws["id"] == 7);
  CHECK(ws["error"]["retry_after_ms"] == 1235);
  // Retry-After is whole seconds, rounded up, at least 1.
  const auto header = [](double ms) {
    const auto r = error_response(with_retry_after(api_error(429, "too_many_requests", ""), ms));
    REQUIRE(r.headers.size() == 1);
    CHECK(r.headers[0].first == "Retry-After");
    return r.headers[0].second;
  };
  CHECK(header(3) == "1");
  CHECK(header(1000) == "1");
  CHECK(header(1001) == "2");
  CHECK(header(12500) == "13");
}

TEST_CASE("the plan answer carries RAPID's equilibrium selection when it ran") {
  auto def = race(kTwo);
  REQUIRE(def.ok());
  rapid::solver::PlanResult result;
  result.plans.assign(def->agents.size(), std::nullopt);
  result.progress.assign(def->agents.size(), std::nullopt);
  CHECK_FALSE(plan_result_json(result, *def, 1.0, rapid::solver::PlannerKind::rapid)
                  .contains("equilibrium"));
  rapid::solver::EquilibriumChoice e;
  e.chosen = rapid::solver::EquilibriumStart::hold_line;
  e.kept = 2;
  e.ms = 1.5;
  rapid::solver::EquilibriumCandidate c;
  c.start = rapid::solver::EquilibriumStart::hold_line;
  c.converged = c.certified = c.kept = true;
  c.potential = -2.0;
  c.ego_cost = -1.0;
  e.candidates = {c};
  result.equilibrium = e;
  const Json j = plan_result_json(result, *def, 1.0, rapid::solver::PlannerKind::rapid);
  REQUIRE(j.contains("equilibrium"));
  CHECK(j["equilibrium"]["chosen"] == "hold_line");
  CHECK(j["equilibrium"]["kept"] == 2);
  CHECK(j["equilibrium"]["selection_ms"] == 1.5);
  REQUIRE(j["equilibrium"]["candidates"].size() == 1);
  CHECK(j["equilibrium"]["candidates"][0]["start"] == "hold_line");
  CHECK(j["equilibrium"]["candidates"][0]["ego_cost"] == -1.0);
  CHECK(j["equilibrium"]["candidates"][0]["kept"] == true);
}
