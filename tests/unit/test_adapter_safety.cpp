// The adapter's safety rules, one test each, on the simulated world in virtual time with a
// scripted daemon (hardware_adapter/testing/fixtures.hpp).
#include <doctest/doctest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <mutex>
#include <thread>

#include "rapid/adapter/keepalive_sink.hpp"
#include "testing/fixtures.hpp"

using namespace rapid::adapter;
using rapid::adapter::testing::FakePlanner;
using rapid::adapter::testing::Harness;
using rapid::adapter::testing::one_drone_config;

namespace {
double planar(const Waypoint& a, const Waypoint& b) {
  return std::hypot(a.x - b.x, a.y - b.y);
}
}  // namespace

TEST_CASE("takeoff waits for mocap of every agent, then the drone follows the plan's next point") {
  FakePlanner fake;
  Harness h(one_drone_config(), &fake);
  h.world.set_mocap_frozen(true);
  for (int i = 0; i < 5; ++i) h.step();
  CHECK(h.loop.phase() == Phase::idle);
  CHECK(h.world.drones().at("cf1").tz == 0);  // no takeoff without mocap
  h.world.set_mocap_frozen(false);
  REQUIRE(h.to_racing());
  h.step();
  const Decision* d = h.decision("cf1");
  REQUIRE(d);
  CHECK(d->action == Action::follow);
  REQUIRE(d->waypoint);
  CHECK(d->waypoint->z == doctest::Approx(h.config.altitude_m));  // altitude held
  const auto& state = fake.last_request.states.at("cf1");
  CHECK(state.size() == 6);
  CHECK(d->waypoint->x == doctest::Approx(state[0] + 0.1));  // the plan's next position
  CHECK(fake.last_request.stamp > 0);                        // the mocap stamp
}

TEST_CASE("mocap stale: hold the last safe position, then land") {
  FakePlanner fake;
  auto cfg = one_drone_config();
  Harness h(cfg, &fake);
  REQUIRE(h.to_racing());
  for (int i = 0; i < 5; ++i) h.step();
  const Waypoint last = *h.decision("cf1")->waypoint;
  const int calls = fake.calls;
  h.world.set_mocap_frozen(true);
  bool held = false, landed = false;
  for (int i = 0; i < 20 && !landed; ++i) {
    h.step();
    const Decision* d = h.decision("cf1");
    REQUIRE(d);
    if (d->action == Action::hold) {
      held = true;
      CHECK(d->reason == "mocap stale");
      REQUIRE(d->waypoint);
      CHECK(planar(*d->waypoint, last) < 1e-9);  // the last safe position, not a new plan
    }
    if (d->action == Action::land) {
      landed = true;
      CHECK(held);
      CHECK(h.t - 0.5 >= cfg.safety.mocap_land_s - 0.15);
    }
  }
  CHECK(held);
  CHECK(landed);
  // No plan was asked for from a stale snapshot after the hold time (one period of slack).
  CHECK(fake.calls <= calls + 3);
  CHECK_FALSE(h.world.drones().at("cf1").streaming);
  for (int i = 0; i < 20 && h.step(); ++i) {
  }
  CHECK(h.loop.phase() == Phase::landed);
  CHECK(h.world.drones().at("cf1").z < 0.05);
}

TEST_CASE("daemon unreachable or too slow: hold (never a stale plan), then land") {
  FakePlanner fake;
  auto cfg = one_drone_config();
  cfg.safety.daemon_land_s = 1.0;
  Harness h(cfg, &fake);
  REQUIRE(h.to_racing());
  for (int i = 0; i < 5; ++i) h.step();
  const Waypoint last = *h.decision("cf1")->waypoint;
  for (auto mode : {FakePlanner::Mode::timeout, FakePlanner::Mode::error}) {
    fake.mode = mode;
    h.step();
    const Decision* d = h.decision("cf1");
    REQUIRE(d);
    CHECK(d->action == Action::hold);
    CHECK(d->reason == (mode == FakePlanner::Mode::timeout ? "daemon unreachable or too slow"
                                                           : "daemon refused the snapshot"));
    REQUIRE(d->waypoint);
    CHECK(planar(*d->waypoint, last) < 1e-9);
  }
  fake.mode = FakePlanner::Mode::timeout;
  bool landed = false;
  for (int i = 0; i < 15 && !landed; ++i) {
    h.step();
    landed = h.decision("cf1") && h.decision("cf1")->action == Action::land;
  }
  CHECK(landed);
  CHECK(h.loop.phase() == Phase::landing);
}

TEST_CASE("an answer for another snapshot is never followed") {
  FakePlanner fake;
  Harness h(one_drone_config(), &fake);
  REQUIRE(h.to_racing());
  h.step();
  const Waypoint last = *h.decision("cf1")->waypoint;
  fake.mode = FakePlanner::Mode::wrong_stamp;
  h.step();
  CHECK(h.decision("cf1")->action == Action::hold);
  CHECK(h.decision("cf1")->reason == "unusable plan answer");
  CHECK(planar(*h.decision("cf1")->waypoint, last) < 1e-9);
}

TEST_CASE("a fallback plan is followed only while it stays inside the geofence") {
  FakePlanner fake;
  Harness h(one_drone_config(), &fake);
  REQUIRE(h.to_racing());
  h.step();
  fake.mode = FakePlanner::Mode::fallback;
  h.step();
  CHECK(h.decision("cf1")->action == Action::follow);
  CHECK(h.decision("cf1")->reason == "fallback plan inside the geofence");
  const Waypoint last = *h.decision("cf1")->waypoint;
  fake.offset_y = 0.5;  // reaches y = 2.5 m at the horizon: beyond 1 m + 0.3 m margin
  h.step();
  CHECK(h.decision("cf1")->action == Action::hold);
  CHECK(h.decision("cf1")->reason == "fallback plan leaves the geofence");
  CHECK(planar(*h.decision("cf1")->waypoint, last) < 1e-9);
  CHECK(h.loop.stats().fallback_rejected == 1);
}

TEST_CASE("every waypoint is clamped to the track plus the margin") {
  FakePlanner fake;
  auto cfg = one_drone_config();
  cfg.safety.max_step_m = 10;  // only the fence here
  Harness h(cfg, &fake);
  REQUIRE(h.to_racing());
  fake.offset_y = 3.0;  // a solved plan whose next point is 3 m to the side
  h.step();
  const Decision* d = h.decision("cf1");
  CHECK(d->action == Action::follow);
  REQUIRE(d->waypoint);
  CHECK(d->waypoint->y == doctest::Approx(1.0 + cfg.safety.geofence_margin_m).epsilon(1e-3));
  CHECK(d->detail.find("clamped") != std::string::npos);
  CHECK(h.loop.stats().clamped >= 1);
}

TEST_CASE("consecutive waypoints are at most max_step_m apart") {
  FakePlanner fake;
  auto cfg = one_drone_config();
  Harness h(cfg, &fake);
  REQUIRE(h.to_racing());
  h.step();
  Waypoint prev = *h.decision("cf1")->waypoint;
  fake.step_x = 2.0;  // a plan 2 m ahead per step
  for (int i = 0; i < 5; ++i) {
    h.step();
    const Waypoint w = *h.decision("cf1")->waypoint;
    CHECK(planar(w, prev) <= cfg.safety.max_step_m + 1e-9);
    prev = w;
  }
  CHECK(h.loop.stats().step_limited >= 5);
}

TEST_CASE("emergency stop: the sink's emergency at once, nothing streamed after") {
  FakePlanner fake;
  Harness h(one_drone_config(), &fake);
  REQUIRE(h.to_racing());
  h.step();
  const int sent = h.world.drones().at("cf1").setpoints;
  h.loop.emergency("test");
  CHECK(h.world.emergency_called());
  CHECK(h.loop.phase() == Phase::emergency);
  CHECK_FALSE(h.step());
  CHECK(h.world.drones().at("cf1").setpoints == sent);
}

TEST_CASE("a stop request (SIGINT/SIGTERM) lands every controlled drone") {
  FakePlanner fake;
  auto cfg = one_drone_config();
  AgentConfig b;
  b.id = b.mocap_frame = "cf2";
  b.planner = "reactive";
  cfg.agents.push_back(b);
  cfg.sim_start = {{2.0, 0.4}, {2.0, -0.4}};
  Harness h(cfg, &fake);
  REQUIRE(h.to_racing());
  h.step();
  h.loop.request_land("SIGTERM");
  CHECK(h.loop.phase() == Phase::landing);
  CHECK_FALSE(h.world.drones().at("cf1").streaming);
  CHECK_FALSE(h.world.drones().at("cf2").streaming);
  while (h.step()) {
  }
  CHECK(h.loop.phase() == Phase::landed);
  CHECK(h.world.drones().at("cf1").z < 0.05);
  CHECK(h.world.drones().at("cf2").z < 0.05);
}

TEST_CASE("an observed agent whose mocap goes stale: hold, then land") {
  FakePlanner fake;
  auto cfg = one_drone_config();
  AgentConfig opp;
  opp.id = opp.mocap_frame = "opp";
  opp.controlled = false;
  cfg.agents.push_back(opp);
  cfg.sim_start = {{2.0, 0.4}, {3.0, -0.4}};
  Harness h(cfg, &fake);
  REQUIRE(h.to_racing());
  h.step();
  CHECK(fake.last_request.states.count("opp") == 1);  // observed agents are in the snapshot
  CHECK(h.world.drones().at("opp").setpoints == 0);   // but never commanded
  h.world.set_mocap_frozen(true, "opp");
  bool held = false, landed = false;
  for (int i = 0; i < 20 && !landed; ++i) {
    h.step();
    const Decision* d = h.decision("cf1");
    if (d && d->action == Action::hold) held = true;
    if (d && d->action == Action::land) landed = true;
  }
  CHECK(held);
  CHECK(landed);
}

TEST_CASE("the race's finish: the drone flies to its landing slot on the finish line, then lands") {
  FakePlanner fake;
  auto cfg = one_drone_config();
  cfg.sim_start = {{18.5, 0.0}};
  Harness h(cfg, &fake);
  REQUIRE(h.to_racing());
  fake.step_x = 0.3;
  for (int i = 0; i < 100 && h.step(); ++i) {
  }
  CHECK(h.loop.finished("cf1"));
  CHECK(h.loop.phase() == Phase::landed);
  const auto& d = h.world.drones().at("cf1");
  CHECK(d.x == doctest::Approx(20.25).epsilon(0.01));  // the one drone's slot: mid-line, past it
  CHECK(std::abs(d.y) < 0.1);
}

namespace {
// Records every call with its time (thread-safe: the keep-alive sends from its own thread).
struct RecordingSink : WaypointSink {
  struct Sent {
    std::string frame;
    Waypoint w;
    std::chrono::steady_clock::time_point t;
  };
  std::mutex m;
  std::vector<Sent> sent;
  std::vector<std::string> calls;  // "send cf1", "land cf1", "emergency"
  const char* kind() const override { return "recording"; }
  bool takeoff(const std::vector<std::string>&, double, double) override { return true; }
  void send(const std::string& frame, const Waypoint& w) override {
    std::lock_guard lock(m);
    sent.push_back({frame, w, std::chrono::steady_clock::now()});
    calls.push_back("send " + frame);
  }
  bool land(const std::vector<std::string>& frames, double) override {
    std::lock_guard lock(m);
    for (const auto& f : frames) calls.push_back("land " + f);
    return true;
  }
  void emergency() override {
    std::lock_guard lock(m);
    calls.push_back("emergency");
  }
  std::vector<Sent> of(const std::string& frame) {
    std::lock_guard lock(m);
    std::vector<Sent> out;
    for (const auto& s : sent)
      if (s.frame == frame) out.push_back(s);
    return out;
  }
};
}  // namespace

TEST_CASE(
    "setpoint keep-alive: a stalled loop's drone holds its last waypoint, no gap, none "
    "after land") {
  using namespace std::chrono_literals;
  RecordingSink inner;
  KeepaliveSink sink(&inner, 0.1);
  sink.send("cf1", Waypoint{1, 2, 0.5, 0});
  sink.send("cf2", Waypoint{3, 4, 0.5, 0});
  // The loop is on time for cf2 (every 50 ms) and stalls for cf1 for 0.6 s.
  for (int i = 0; i < 12; ++i) {
    std::this_thread::sleep_for(50ms);
    sink.send("cf2", Waypoint{3, 4 + 0.01 * i, 0.5, 0});
  }
  const auto cf1 = inner.of("cf1");
  REQUIRE(cf1.size() >= 4);  // ~0.6 s / 0.1 s, less the first
  for (std::size_t k = 1; k < cf1.size(); ++k) {
    CHECK(cf1[k].w.x == 1);  // the last waypoint, held: never anything new
    CHECK(cf1[k].w.y == 2);
    const double gap = std::chrono::duration<double>(cf1[k].t - cf1[k - 1].t).count();
    // Keep-alive 0.1 s, checked every 33 ms; the firmware levels at 0.5 s. Wide for a noisy
    // machine: this is about there being a stream at all, not its timing.
    CHECK_MESSAGE(gap < 0.3, "gap " << gap << " s");
  }
  // cf2's loop was on time (13 sends): repeated only if this thread was itself late by 0.1 s.
  const auto cf2 = inner.of("cf2");
  REQUIRE(cf2.size() >= 13);
  CHECK(sink.repeats() == static_cast<long>(cf1.size() - 1 + cf2.size() - 13));
  // The loop's longest gap is cf2's (cf1's loop has not come back): ~50 ms.
  CHECK(sink.longest_gap_s() >= 0.04);
  CHECK(sink.longest_gap_s() < 0.6);

  // Land cf1: nothing is streamed to it afterwards, by the keep-alive or the loop.
  REQUIRE(sink.land({"cf1"}, 1.0));
  const std::size_t at_land = inner.of("cf1").size();
  sink.send("cf1", Waypoint{9, 9, 0.5, 0});
  std::this_thread::sleep_for(300ms);
  CHECK(inner.of("cf1").size() == at_land);
  {
    std::lock_guard lock(inner.m);
    const auto land_at = std::find(inner.calls.begin(), inner.calls.end(), "land cf1");
    REQUIRE(land_at != inner.calls.end());
    CHECK(std::find(land_at, inner.calls.end(), "send cf1") == inner.calls.end());
  }
  // cf2 keeps being held until the emergency stop; then nothing at all.
  CHECK(inner.of("cf2").size() > cf2.size());
  sink.emergency();
  std::size_t after;
  {
    std::lock_guard lock(inner.m);
    after = inner.sent.size();
  }
  std::this_thread::sleep_for(300ms);
  std::lock_guard lock(inner.m);
  CHECK(inner.sent.size() == after);
}
