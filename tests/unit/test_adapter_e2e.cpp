// The paper's three-drone hardware race (one RAPID drone against two reactive-MPC drones) flown by
// one adapter end to end against the real daemon, with the sim mocap source and waypoint sink:
// in virtual time through the library, and in real time through the rapid-adapter executable.
#include <doctest/doctest.h>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>
#include <thread>

#include "../support/timeout_scale.hpp"
#include "rapid/adapter/daemon.hpp"
#include "testing/fixtures.hpp"
#include "testing/local_daemon.hpp"

using namespace rapid::adapter;
namespace rc = rapid::client;

namespace {

rc::testing::LocalDaemon& daemon() {
  static rc::testing::LocalDaemon d(RAPID_CLI);
  return d;
}

AdapterConfig three_drones() {
  std::string error;
  auto c = parse_config(R"({
    "daemon": {"track": "hairpin", "plan_timeout_ms": 90, "plan_deadline_ms": 40},
    "takeoff_duration_s": 1.0, "land_duration_s": 1.5,
    "agents": [{"id": "cf1", "planner": "rapid", "v_max": 1.5},
               {"id": "cf2", "planner": "reactive", "v_max": 1.65},
               {"id": "cf3", "planner": "reactive", "v_max": 1.8}],
    "sim": {"noise_std_m": 0.003, "dropout": 0.05, "latency_s": 0.02, "lag_tau_s": 0.12},
    "safety": {"max_duration_s": 60}})",
                        &error);
  REQUIRE_MESSAGE(c, error);
  c->port = daemon().port();
  // Virtual time: a slow build (ASan) may take longer per plan without changing the race (the
  // wall-clock budget may then exceed the virtual period).
  c->plan_timeout_ms *= rapid::testing::timeout_scale();
  c->plan_deadline_ms *= rapid::testing::timeout_scale();
  return *c;
}

}  // namespace

TEST_CASE("three drones race end to end: sim source and sink, the real daemon") {
  REQUIRE(daemon().ok());
  AdapterConfig cfg = three_drones();
  rc::Client client(client_options(cfg));
  auto setup = setup_race(client, cfg);
  REQUIRE_MESSAGE(setup.ok(), (setup.ok() ? "" : setup.error().to_string()));
  DaemonPlanner planner(&client, setup->race_id);
  testing::Harness h(cfg, &planner, setup->track);

  long racing_periods = 0, streamed = 0, follows = 0;
  std::map<std::string, long> per_drone;
  for (int i = 0; i < 900 && h.step(); ++i) {
    if (h.loop.phase() != Phase::racing) continue;
    ++racing_periods;
    for (const auto& d : h.loop.last_decisions()) {
      if (d.action == Action::land) continue;
      // Every flying drone gets a setpoint every period: follow or hold, never nothing.
      CHECK_MESSAGE(d.waypoint.has_value(), d.id << " " << to_string(d.action) << " " << d.reason);
      if (d.waypoint) {
        ++streamed;
        ++per_drone[d.id];
      }
      if (d.action == Action::follow) ++follows;
    }
  }
  MESSAGE("racing periods " << racing_periods << ", setpoints " << streamed << ", follows "
                            << follows << ", plans ok " << h.loop.stats().plans_ok << ", failed "
                            << h.loop.stats().plans_failed << ", closest pair "
                            << h.world.min_pair_distance_flying());
  CHECK(h.loop.phase() == Phase::landed);
  for (const char* id : {"cf1", "cf2", "cf3"}) {
    CHECK_MESSAGE(h.loop.finished(id), id);
    CHECK(h.world.drones().at(id).z < 0.05);  // landed
    CHECK(per_drone[id] > 50);
  }
  // Each drone landed on its own slot: no two on the same spot.
  const auto& dr = h.world.drones();
  for (auto a = dr.begin(); a != dr.end(); ++a)
    for (auto b = std::next(a); b != dr.end(); ++b)
      CHECK(std::hypot(a->second.x - b->second.x, a->second.y - b->second.y) > 0.4);
  // The daemon kept up in most periods (0.97 on an idle machine; ctest -j shares the cores).
  CHECK(follows > 0.75 * streamed);
  // No collision: the drones (radius 0.15 m) never touched.
  CHECK(h.world.min_pair_distance_flying() > 0.3);
  client.delete_race(setup->race_id);
}

TEST_CASE("rapid-adapter run: the sim race in real time; SIGTERM lands everyone") {
  REQUIRE(daemon().ok());
  const std::string dir = daemon().state_dir();
  const std::string cfg_path = dir + "/adapter.json", log_path = dir + "/adapter.log";
  // Real time: a slow build (ASan) gets a longer period, with the plans' timeout and deadline
  // (80 and 30 ms at the default 10 Hz) in proportion, and the race runs that much longer; at
  // most 4 times, as the rate is also the race's dt (0.4 s then).
  const double scale = std::min(4.0, rapid::testing::timeout_scale());
  {
    std::ofstream out(cfg_path);
    out << R"({"daemon": {"port": )" << daemon().port() << R"(, "track": "hairpin",
      "delete_race_at_exit": true, "plan_timeout_ms": )"
        << 80 * scale << R"(, "plan_deadline_ms": )" << 30 * scale << R"(}, "rate_hz": )"
        << 10 / scale << R"(,
      "takeoff_duration_s": 1.0, "land_duration_s": 1.0, "pid_file": ")"
        << dir << R"(/adapter.pid",
      "agents": [{"id": "cf1", "planner": "rapid", "v_max": 1.5},
                 {"id": "cf2", "planner": "reactive", "v_max": 1.65},
                 {"id": "cf3", "planner": "reactive", "v_max": 1.8}]})";
  }
  pid_t pid = fork();
  if (pid == 0) {
    execl(RAPID_ADAPTER, RAPID_ADAPTER, "run", "--config", cfg_path.c_str(), "--log-file",
          log_path.c_str(), "--log-level", "debug", static_cast<char*>(nullptr));
    _exit(127);
  }
  std::this_thread::sleep_for(std::chrono::duration<double>(4 * scale));
  kill(pid, SIGTERM);
  int status = 0;
  waitpid(pid, &status, 0);
  REQUIRE(WIFEXITED(status));
  CHECK(WEXITSTATUS(status) == 0);
  std::ifstream in(log_path);
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string log = ss.str();
  CHECK(log.find("phase takeoff -> racing") != std::string::npos);
  CHECK(log.find("cf1 follow: ") != std::string::npos);  // a plan or a fallback inside the fence
  CHECK(log.find("cf2 follow: plan") != std::string::npos);
  CHECK(log.find("cf3 land: SIGINT/SIGTERM") != std::string::npos);
  CHECK(log.find("-> landed") != std::string::npos);
  if (log.find("-> landed") == std::string::npos) MESSAGE(log);
}
