// The C++ client (clients/cpp) against the real daemon binary on a free loopback port: every call
// and its error cases, as a user of the public API sees them.
#include <doctest/doctest.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <optional>
#include <sstream>
#include <thread>

#include "rapid/client/client.hpp"
#include "rapid/client/stream.hpp"
#include "testing/local_daemon.hpp"

namespace rc = rapid::client;
using namespace std::chrono_literals;

namespace {

rc::testing::LocalDaemon& daemon() {
  static rc::testing::LocalDaemon d(RAPID_CLI);
  return d;
}

rc::ClientOptions options() {
  rc::ClientOptions o;
  o.port = daemon().port();
  return o;
}

rc::RaceDefinition quad_race() {
  rc::RaceDefinition def;
  def.track = "hairpin";
  def.agents = {{.id = "ego", .model = "quadrotor", .planner = "rapid", .v_max = 1.5},
                {.id = "opp", .model = "quadrotor", .planner = "reactive", .v_max = 1.8}};
  return def;
}

rc::PlanRequest grid_request(double stamp = 0.0) {
  rc::PlanRequest r;
  r.stamp = stamp;
  r.states = {{"ego", {3.5, 0.35, 1.0, 0, 0, 0}}, {"opp", {2.8, -0.35, 1.0, 0, 0, 0}}};
  r.ego = "ego";
  return r;
}

std::string read_file(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

}  // namespace

TEST_CASE("the daemon starts") {
  REQUIRE(daemon().ok());
}

TEST_CASE("health and info") {
  rc::Client client(options());
  auto h = client.health();
  REQUIRE(h.ok());
  CHECK(h->status == "ok");
  CHECK(h->workers == 2);
  auto info = client.info();
  REQUIRE(info.ok());
  CHECK(info->api == "v1");
  REQUIRE(info->models.count("quadrotor") == 1);
  CHECK(info->models["quadrotor"].nx == 6);
  CHECK(info->models["quadrotor"].control.at(0) == "vx");
  CHECK(info->models["quadrotor"].defaults.at("v_max") > 0);
  CHECK(std::find(info->planners.begin(), info->planners.end(), "reactive") !=
        info->planners.end());
  CHECK(info->limits.at("max_agents") == 10);
  CHECK(info->planner_defaults.at("horizon") == 5);
  CHECK(info->planner_defaults.at("warm_start") == 1);
}

TEST_CASE("tracks: list, get, upload and their errors") {
  rc::Client client(options());
  auto list = client.tracks();
  REQUIRE(list.ok());
  bool hairpin = false;
  for (const auto& t : *list) hairpin |= t.name == "hairpin" && t.builtin;
  CHECK(hairpin);

  auto t = client.track("hairpin");
  REQUIRE(t.ok());
  CHECK(t->summary.name == "hairpin");
  CHECK(t->centerline.size() == t->s.size());
  CHECK(t->w_left.size() == t->s.size());
  CHECK(t->bbox[2] > t->bbox[0]);
  CHECK(t->start.s == doctest::Approx(t->start_s));

  auto missing = client.track("no_such_track");
  REQUIRE(!missing.ok());
  CHECK(missing.error().status == 404);
  CHECK(missing.error().code == "not_found");

  const std::string csv = read_file(std::string(RAPID_TEST_DATA_DIR) + "/kidney.csv");
  REQUIRE(!csv.empty());
  auto up = client.upload_track("kidney_cpp", csv, "text/csv");
  REQUIRE(up.ok());
  CHECK(*up == "kidney_cpp");
  auto again = client.upload_track("kidney_cpp", csv, "text/csv");
  REQUIRE(!again.ok());
  CHECK(again.error().status == 409);
  CHECK(again.error().code == "track_exists");
  auto media = client.upload_track("kidney_cpp2", csv, "text/plain");
  REQUIRE(!media.ok());
  CHECK(media.error().code == "unsupported_media_type");
  auto bad_name = client.upload_track("bad name!", csv, "text/csv");
  REQUIRE(!bad_name.ok());
  CHECK(bad_name.error().code == "invalid_name");
}

TEST_CASE("races: create, list, get, delete and their errors") {
  rc::Client client(options());
  auto id = client.create_race(quad_race());
  REQUIRE(id.ok());
  CHECK(id->size() == 13);

  auto list = client.races();
  REQUIRE(list.ok());
  bool found = false;
  for (const auto& r : *list)
    if (r.race_id == *id) {
      found = true;
      CHECK(r.agents == std::vector<std::string>{"ego", "opp"});
      CHECK(r.simulation == "idle");
    }
  CHECK(found);

  auto race = client.race(*id);
  REQUIRE(race.ok());
  CHECK(race->summary.track == "hairpin");
  REQUIRE(race->definition.agents.size() == 2);
  CHECK(race->definition.agents[1].planner.value_or("") == "reactive");
  CHECK(race->definition.agents[0].v_max.value_or(0) == doctest::Approx(1.5));
  CHECK(race->definition.agents[0].radius.has_value());  // defaults filled in
  CHECK(race->definition.planner.horizon.value_or(0) == 5);
  CHECK(race->definition.planner.dt.value_or(0) == doctest::Approx(0.1));

  auto bad = quad_race();
  bad.agents[1].v_max = -1.0;
  auto refused = client.create_race(bad);
  REQUIRE(!refused.ok());
  CHECK(refused.error().status == 422);
  CHECK(refused.error().code == "out_of_range");
  CHECK(refused.error().field == "agents[1].v_max");

  auto dup = quad_race();
  dup.agents[1].id = "ego";
  auto duplicate = client.create_race(dup);
  REQUIRE(!duplicate.ok());
  CHECK(duplicate.error().code == "duplicate_agent");

  auto no_track = quad_race();
  no_track.track = "no_such_track";
  CHECK(!client.create_race(no_track).ok());

  auto del = client.delete_race(*id);
  REQUIRE(del.ok());
  CHECK(*del == *id);
  auto gone = client.race(*id);
  REQUIRE(!gone.ok());
  CHECK(gone.error().code == "not_found");
  auto del_again = client.delete_race(*id);
  REQUIRE(!del_again.ok());
  CHECK(del_again.error().status == 404);
}

TEST_CASE("races: PUT with the client's id: made, the same again, another definition, a bad id") {
  rc::Client client(options());
  auto made = client.create_race(quad_race(), "cpp-put-1");
  REQUIRE(made.ok());
  CHECK(*made == "cpp-put-1");
  auto again = client.create_race(quad_race(), "cpp-put-1");  // 200: it exists, same definition
  REQUIRE(again.ok());
  CHECK(*again == "cpp-put-1");
  auto race = client.race("cpp-put-1");
  REQUIRE(race.ok());
  CHECK(race->summary.track == "hairpin");

  auto other = quad_race();
  other.agents[1].v_max = 1.2;
  auto conflict = client.create_race(other, "cpp-put-1");
  REQUIRE(!conflict.ok());
  CHECK(conflict.error().status == 409);
  CHECK(conflict.error().code == "race_exists");
  CHECK(conflict.error().field == "id");

  auto bad = client.create_race(quad_race(), "no.dots");
  REQUIRE(!bad.ok());
  CHECK(bad.error().status == 400);
  CHECK(bad.error().code == "invalid_id");
  CHECK(bad.error().field == "id");
  REQUIRE(client.delete_race("cpp-put-1").ok());
}

TEST_CASE("plan: a solved plan, keep-alive, and the error cases") {
  rc::Client client(options());
  auto id = client.create_race(quad_race());
  REQUIRE(id.ok());

  auto req = grid_request(1.25);
  req.certify = true;
  auto plan = client.plan(*id, req);
  REQUIRE(plan.ok());
  CHECK(plan->stamp == doctest::Approx(1.25));
  CHECK(plan->ego == "ego");
  CHECK(plan->planner == "rapid");
  CHECK(plan->fallback == (plan->status != "solved"));
  REQUIRE(plan->plans.count("ego") == 1);
  REQUIRE(plan->plans.count("opp") == 1);  // RAPID plans the joint equilibrium
  const auto& traj = plan->plans["ego"];
  REQUIRE(traj.states.size() == 6);
  CHECK(traj.controls.size() == 5);
  CHECK(traj.states[0] == req.states["ego"]);
  REQUIRE(plan->nash_gap.has_value());
  if (plan->nash_gap->certified) CHECK(plan->nash_gap->max < 1e-4);  // kNashGapTolerance
  CHECK((plan->solver == "ipopt" || plan->solver == "ipm"));
  CHECK(plan->progress.count("opp") == 1);

  // The reactive drone's own plan, over the same connection, many times.
  auto opp_req = grid_request(1.35);
  opp_req.ego = "opp";
  for (int i = 0; i < 5; ++i) {
    auto p = client.plan(*id, opp_req);
    REQUIRE(p.ok());
    CHECK(p->planner == "reactive");
    CHECK(p->plans.count("ego") == 0);
  }

  auto wrong = grid_request();
  wrong.states["opp"] = {1.0, 2.0, 3.0};
  auto ws = client.plan(*id, wrong);
  REQUIRE(!ws.ok());
  CHECK(ws.error().status == 400);
  CHECK(ws.error().code == "wrong_size");
  CHECK(ws.error().field == "states.opp");

  auto unknown = grid_request();
  unknown.states["cf9"] = {0, 0, 1, 0, 0, 0};
  auto ua = client.plan(*id, unknown);
  REQUIRE(!ua.ok());
  CHECK(ua.error().code == "unknown_agent");

  auto far = grid_request();
  far.states["opp"] = {500, 500, 1, 0, 0, 0};
  auto implausible = client.plan(*id, far);
  REQUIRE(!implausible.ok());
  CHECK(implausible.error().status == 422);
  CHECK(implausible.error().code == "implausible_state");

  auto missing_race = client.plan("r000000000000", grid_request());
  REQUIRE(!missing_race.ok());
  CHECK(missing_race.error().code == "not_found");

  // An error answer leaves the connection usable.
  CHECK(client.plan(*id, grid_request(2.0)).ok());
  client.delete_race(*id);
}

TEST_CASE("plan: RAPID's equilibrium selection, set in the race definition, reported per plan") {
  rc::Client client(options());
  auto def = quad_race();
  def.planner.equilibrium = "ego_best";
  def.planner.equilibrium_starts = 3;
  def.planner.track_margin = 0.01;
  auto id = client.create_race(def);
  REQUIRE(id.ok());
  auto race = client.race(*id);
  REQUIRE(race.ok());
  CHECK(race->definition.planner.track_margin.value_or(0) == 0.01);
  CHECK(race->definition.planner.equilibrium.value_or("") == "ego_best");
  CHECK(race->definition.planner.equilibrium_starts.value_or(0) == 3);
  auto plan = client.plan(*id, grid_request(0.5));
  REQUIRE(plan.ok());
  REQUIRE(plan->equilibrium.has_value());
  const std::string& chosen = plan->equilibrium->chosen;
  CHECK((chosen == "none" || chosen == "warm" || chosen == "hold_line" || chosen == "cold"));
  CHECK(plan->equilibrium->kept >= 0);
  CHECK(plan->equilibrium->kept <= 3);
  CHECK(plan->equilibrium->selection_ms <= plan->solve_ms);

  auto bad = quad_race();
  bad.planner.equilibrium = "nash";
  auto refused = client.create_race(bad);
  REQUIRE(!refused.ok());
  CHECK(refused.error().field == "planner.equilibrium");
  client.delete_race(*id);
}

TEST_CASE("plan: a daemon that does not answer in time is a timeout, then recovers") {
  rc::Client client(options());
  auto id = client.create_race(quad_race());
  REQUIRE(id.ok());
  REQUIRE(client.plan(*id, grid_request()).ok());
  daemon().pause();
  auto late = client.plan(*id, grid_request(0.1), 300ms);
  daemon().resume();
  REQUIRE(!late.ok());
  CHECK(late.error().code == rc::Error::timeout);
  CHECK(late.error().is_transport());
  // The next request gets its own answer, never the late one.
  auto next = client.plan(*id, grid_request(0.2));
  REQUIRE(next.ok());
  CHECK(next->stamp == doctest::Approx(0.2));
  client.delete_race(*id);
}

TEST_CASE("a refusal under load says when to retry") {
  // A daemon of its own that takes at most 4 connections: the fifth is refused 503 overloaded
  // with retry_after_ms (and Retry-After: 1), decoded into Error::retry_after_ms.
  char path[] = "/tmp/rapid-cpp-test-config-XXXXXX";
  const int fd = mkstemp(path);
  REQUIRE(fd >= 0);
  const std::string config = R"({"limits": {"max_connections": 4}})";
  REQUIRE(write(fd, config.data(), config.size()) == static_cast<ssize_t>(config.size()));
  close(fd);
  rc::testing::LocalDaemon small(RAPID_CLI, {"--config", path});
  REQUIRE(small.port() != 0);
  rc::ClientOptions o;
  o.port = small.port();
  std::vector<int> held;
  for (int k = 0; k < 4; ++k) {
    const int s = socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_port = htons(small.port());
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    REQUIRE(connect(s, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0);
    held.push_back(s);
  }
  std::this_thread::sleep_for(300ms);  // the daemon has accepted all four
  rc::Client client(o);
  auto refused = client.health();
  REQUIRE(!refused.ok());
  CHECK(refused.error().status == 503);
  CHECK(refused.error().code == "overloaded");
  CHECK(refused.error().retry_after_ms == doctest::Approx(1000));
  for (int s : held) close(s);
  std::this_thread::sleep_for(300ms);
  rc::Client again(o);
  auto ok = again.health();
  CHECK(ok.ok());
  if (ok.ok()) CHECK(ok->status == "ok");
  // An error that is not a refusal carries no retry hint.
  auto missing = again.race("no-such-race");
  REQUIRE(!missing.ok());
  CHECK(missing.error().status == 404);
  CHECK(missing.error().retry_after_ms == 0);
  std::remove(path);
}

TEST_CASE("a daemon that is not there is connection_failed") {
  rc::ClientOptions o;
  o.port = 1;  // nothing listens on port 1 here
  rc::Client client(o);
  auto h = client.health();
  REQUIRE(!h.ok());
  CHECK(h.error().code == rc::Error::connection_failed);
  CHECK(h.error().status == 0);
  auto s = rc::Stream::connect(o, "demo");
  REQUIRE(!s.ok());
  CHECK(s.error().code == rc::Error::connection_failed);
}

TEST_CASE("simulate, simulation, race_busy and the log") {
  rc::Client client(options());
  auto id = client.create_race(quad_race());
  REQUIRE(id.ok());
  auto step = client.simulate(*id, {.action = "step"});
  REQUIRE(step.ok());
  CHECK(step->step == 1);
  auto state = client.simulation(*id);
  REQUIRE(state.ok());
  CHECK(state->step == 1);
  auto start = client.simulate(*id, {.action = "start", .realtime = true});
  REQUIRE(start.ok());
  CHECK(start->state == "running");
  auto busy = client.plan(*id, grid_request());
  REQUIRE(!busy.ok());
  CHECK(busy.error().status == 409);
  CHECK(busy.error().code == "race_busy");
  auto stop = client.simulate(*id, {.action = "stop"});
  REQUIRE(stop.ok());
  auto after = client.simulation(*id);
  REQUIRE(after.ok());
  CHECK(after->state == "stopped");
  CHECK(after->result_json.has_value());
  auto bad = client.simulate(*id, {.action = "jump"});
  REQUIRE(!bad.ok());
  CHECK(bad.error().field == "action");  // 422 out_of_range, like an unknown model or planner

  auto log = client.log(*id);
  REQUIRE(log.ok());
  REQUIRE(log->size() >= 2);
  CHECK(log->front().find("\"seq\"") != std::string::npos);
  auto limited = client.log(*id, 1, 1);
  REQUIRE(limited.ok());
  CHECK(limited->size() == 1);
  auto bad_query = client.log(*id, -5);
  REQUIRE(!bad_query.ok());
  CHECK(bad_query.error().code == "invalid_query");
  client.delete_race(*id);
}

TEST_CASE("stream: plan exchange, errors, watch") {
  rc::Client client(options());
  auto id = client.create_race(quad_race());
  REQUIRE(id.ok());

  auto stream = rc::Stream::connect(options(), *id);
  REQUIRE(stream.ok());
  auto plan = stream->plan(grid_request(3.0));
  REQUIRE(plan.ok());
  CHECK(plan->stamp == doctest::Approx(3.0));
  CHECK(plan->plans.at("ego").states.size() == 6);

  auto wrong = grid_request();
  wrong.states["ego"] = {1.0};
  auto err = stream->plan(wrong);
  REQUIRE(!err.ok());
  CHECK(err.error().code == "wrong_size");
  CHECK(err.error().field == "states.ego");
  CHECK(stream->is_open());

  // A watcher sees plans served to any client; with from = 1 it first replays the log.
  auto watcher = rc::Stream::connect(options(), *id);
  REQUIRE(watcher.ok());
  REQUIRE(watcher->watch(1).ok());
  auto replayed = watcher->next_event(5s);
  REQUIRE(replayed.ok());
  CHECK(replayed->type == "plan_served");
  CHECK(replayed->replay);
  CHECK(replayed->seq == 1);
  auto idle = watcher->next_event(100ms);  // nothing else recorded: a timeout, stream still open
  REQUIRE(!idle.ok());
  CHECK(idle.error().code == rc::Error::timeout);
  CHECK(watcher->is_open());
  REQUIRE(client.plan(*id, grid_request(4.0)).ok());
  auto live = watcher->next_event(5s);
  REQUIRE(live.ok());
  CHECK(live->type == "plan_served");
  CHECK(!live->replay);
  CHECK(live->seq == 2);
  CHECK(live->json.find("\"stamp\":4.0") != std::string::npos);

  auto bad_type = watcher->send_text(R"({"type": "fly"})");
  REQUIRE(bad_type.ok());
  auto ev = watcher->next_event(5s);
  REQUIRE(ev.ok());
  CHECK(ev->type == "error");
  REQUIRE(ev->error.has_value());
  CHECK(ev->error->code == "invalid_argument");

  REQUIRE(client.delete_race(*id).ok());
  auto deleted = watcher->next_event(5s);
  REQUIRE(deleted.ok());
  CHECK(deleted->type == "race_deleted");

  auto nowhere = rc::Stream::connect(options(), "r000000000000");
  REQUIRE(!nowhere.ok());
  CHECK(nowhere.error().status == 404);
  CHECK(nowhere.error().code == "not_found");
}

TEST_CASE("closed circuits without a repeated first point: upload_track's closed, and a race") {
  // tests/data/circuit_tenth.csv: F1TENTH's convention (382 m, points every 0.4 m, the first not
  // repeated, half-widths 1.1 m).
  rc::Client client(options());
  const std::string csv = read_file(std::string(RAPID_TEST_DATA_DIR) + "/circuit_tenth.csv");
  REQUIRE(!csv.empty());
  auto up = client.upload_track("tenth_cpp", csv, "text/csv");
  REQUIRE_MESSAGE(up.ok(), (up.ok() ? "" : up.error().message));
  auto t = client.track("tenth_cpp");
  REQUIRE(t.ok());
  CHECK(t->summary.closed);
  auto open = client.upload_track("tenth_cpp_open", csv, "text/csv", false);
  REQUIRE(!open.ok());
  CHECK(open.error().status == 400);
  CHECK(open.error().code == "invalid_track");
  CHECK(open.error().message.find("without it the file reads as closed") != std::string::npos);
  auto forced = client.upload_track("tenth_cpp_closed", csv, "text/csv", true);
  REQUIRE_MESSAGE(forced.ok(), (forced.ok() ? "" : forced.error().message));

  // A race on it with the daemon's default step budget (more than the old 600) finishes.
  rc::RaceDefinition def;
  def.track = "tenth_cpp";
  def.agents = {{.id = "ego", .model = "dubins", .planner = "rapid", .v_max = 2.5},
                {.id = "opp", .model = "dubins", .planner = "reactive", .v_max = 2.5}};
  auto id = client.create_race(def);
  REQUIRE_MESSAGE(id.ok(), (id.ok() ? "" : id.error().message));
  auto race = client.race(*id);
  REQUIRE(race.ok());
  REQUIRE(race->definition.simulation.max_steps.has_value());
  CHECK(*race->definition.simulation.max_steps == 3067);  // docs/api.md's example
  REQUIRE(client.simulate(*id, {.action = "start", .realtime = false}).ok());
  std::optional<rc::SimulationState> state;
  for (int k = 0; k < 6000; ++k) {  // 10 min at most
    auto s = client.simulation(*id);
    REQUIRE(s.ok());
    if (s->state == "finished" || s->state == "stopped") {
      state = *s;
      break;
    }
    std::this_thread::sleep_for(100ms);
  }
  REQUIRE(state.has_value());
  CHECK(state->state == "finished");
  REQUIRE(state->result_json.has_value());
  CHECK(state->result_json->find("\"stalled\":false") != std::string::npos);
  CHECK(state->result_json->find("\"finished\":[true,true]") != std::string::npos);
  CHECK(state->step > 600);
}
