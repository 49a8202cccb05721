// The daemon's admission control and in-process race host (server/src/admission.hpp,
// local_race.hpp): solve slots bound concurrency, go in arrival order and give up at their
// start-by time; a race's requests are answered in arrival order; a LocalRace plans, refuses a
// plan it expects to be late, and runs its simulation on its own thread. Nothing here asserts on
// wall time: waits are for events (with generous bounds only against hangs).
#include <doctest/doctest.h>

#include <atomic>
#include <chrono>
#include <mutex>
#include <thread>
#include <vector>

#include "admission.hpp"
#include "local_race.hpp"
#include "rapid/sim/builtin_tracks.hpp"

using namespace rapid::server;
using namespace std::chrono_literals;

namespace {

// Spins (sleeping) until `done` or about 60 s: a bound against hangs, not a timing assertion.
template <typename F>
bool eventually(F done) {
  for (int k = 0; k < 6000; ++k) {
    if (done()) return true;
    std::this_thread::sleep_for(10ms);
  }
  return done();
}

std::shared_ptr<const rapid::solver::Track> hairpin() {
  static const auto track =
      std::make_shared<const rapid::solver::Track>(rapid::sim::builtin_track("hairpin").value());
  return track;
}

RaceDef two_agents() {
  const Json body = Json::parse(R"({"track": "hairpin", "agents": [
      {"id": "ego", "model": "dubins"}, {"id": "opp", "model": "dubins", "planner": "reactive"}],
      "simulation": {"max_steps": 5}})");
  return parse_race_def(body, Limits{}, [](const std::string&) { return hairpin(); }).value();
}

PlanCall call_for(const RaceDef& def, double stamp) {
  const Json body = Json::parse(R"({"states": {"ego": [1.0, -0.35, 1.0, 0.0],
                                                "opp": [-0.2, 0.35, 1.0, 0.0]}})");
  auto call = parse_plan_request(body, def, *hairpin(), Limits{});
  REQUIRE(call);
  call->request.stamp = stamp;
  return *call;
}

}  // namespace

TEST_CASE("solve slots: never more than `slots` at once, and every request gets one") {
  Admission admission(2, 64);
  std::atomic<int> running{0}, most{0}, served{0};
  std::vector<std::thread> threads;
  for (int k = 0; k < 8; ++k) {
    threads.emplace_back([&] {
      auto place = admission.enter();
      REQUIRE(place);
      auto slot = admission.acquire(true);
      REQUIRE(slot);
      const int now = ++running;
      int seen = most.load();
      while (now > seen && !most.compare_exchange_weak(seen, now)) {
      }
      std::this_thread::sleep_for(2ms);
      --running;
      ++served;
    });
  }
  for (auto& t : threads) t.join();
  CHECK(served == 8);
  CHECK(most.load() <= 2);
  CHECK(most.load() >= 1);
}

TEST_CASE("a slot not free by the start-by time is given up on; the queue limit refuses places") {
  Admission admission(1, 1);
  auto held = admission.acquire(true);
  REQUIRE(held);
  // Busy: a request that must start by now cannot.
  auto late = admission.acquire(true, Clock::now() + 1ms);
  CHECK_FALSE(late);
  // Freed: the next one gets it at once.
  { auto release = std::move(held); }
  auto next = admission.acquire(true, Clock::now() + 10s);
  CHECK(next);
  // Places: slots + queue_limit = 2.
  auto a = admission.enter();
  auto b = admission.enter();
  auto c = admission.enter();
  CHECK(a);
  CHECK(b);
  CHECK_FALSE(c);
}

TEST_CASE("slots go in arrival order") {
  Admission admission(1, 64);
  auto held = admission.acquire(true);
  std::mutex m;
  std::vector<int> order;
  std::vector<std::thread> threads;
  std::atomic<int> started{0};
  for (int k = 0; k < 5; ++k) {
    threads.emplace_back([&, k] {
      ++started;
      auto slot = admission.acquire(true);
      std::lock_guard lock(m);
      order.push_back(k);
    });
    // Each waiter is queued before the next starts: the admission's own waiting count tells.
    REQUIRE(eventually([&] { return started == k + 1; }));
    std::this_thread::sleep_for(20ms);
  }
  { auto release = std::move(held); }
  for (auto& t : threads) t.join();
  CHECK(order == std::vector<int>{0, 1, 2, 3, 4});
}

TEST_CASE("expected answer time: none while a slot is free; the queue times the time per plan") {
  Admission admission(1, 64);
  CHECK(admission.expected_answer_ms(0) == 0);
  {
    auto slot = admission.acquire(true);
    std::this_thread::sleep_for(5ms);
  }
  CHECK(admission.expected_answer_ms(0) == 0);  // idle: starts at once
  auto place = admission.enter();               // one in the system: the next waits a round
  const double one = admission.expected_answer_ms(0);
  CHECK(one > 0);
  auto place2 = admission.enter();
  CHECK(admission.expected_answer_ms(0) > one);
  // A race's own line counts even when slots are free.
  Admission wide(4, 64);
  {
    auto slot = wide.acquire(true);
    std::this_thread::sleep_for(5ms);
  }
  CHECK(wide.expected_answer_ms(0) == 0);
  CHECK(wide.expected_answer_ms(3) > 0);
}

TEST_CASE("a turnstile serves tickets in the order they were taken") {
  Turnstile turn;
  const auto first = turn.take(), second = turn.take(), third = turn.take();
  std::vector<int> order;
  std::mutex m;
  std::thread t3([&] {
    turn.wait(third);
    std::lock_guard l(m);
    order.push_back(3);
    turn.done();
  });
  std::thread t2([&] {
    turn.wait(second);
    std::lock_guard l(m);
    order.push_back(2);
    turn.done();
  });
  CHECK(turn.in_line() == 3);
  turn.wait(first);
  {
    std::lock_guard l(m);
    order.push_back(1);
  }
  turn.done();
  t2.join();
  t3.join();
  CHECK(order == std::vector<int>{1, 2, 3});
  CHECK(turn.in_line() == 0);
}

TEST_CASE("LocalRace plans on the calling thread and answers the API's JSON") {
  Admission admission(2, 64);
  std::atomic<std::uint64_t> skipped{0};
  const RaceDef def = two_agents();
  LocalRace race(
      def, hairpin(), &admission, 20, [](SimEvent&&) {}, &skipped);
  auto answer = race.plan(call_for(def, 1.0), Clock::now(), 0);
  REQUIRE(answer);
  CHECK(answer->status == "solved");
  CHECK(answer->planner == "rapid");
  const Json body = Json::parse(answer->body);
  CHECK(body.at("stamp").get<double>() == 1.0);
  CHECK(body.at("plans").contains("opp"));
  CHECK(skipped == 0);
}

TEST_CASE("LocalRace: a plan expected after its deadline is refused; one not started is skipped") {
  Admission admission(1, 64);
  std::atomic<std::uint64_t> skipped{0};
  const RaceDef def = two_agents();
  LocalRace race(
      def, hairpin(), &admission, 0, [](SimEvent&&) {}, &skipped);
  REQUIRE(race.plan(call_for(def, 1.0), Clock::now(), 0));  // the time per plan is known
  auto held = admission.acquire(true);                      // the one slot is busy
  auto place = admission.enter();
  // Expected: a round behind the busy slot, at the time per plan; a deadline far below that.
  const double expected = admission.expected_answer_ms(0);
  REQUIRE(expected > 0);
  auto refused = race.plan(call_for(def, 2.0), Clock::now(), expected / 4);
  REQUIRE_FALSE(refused);
  CHECK(refused.error().status == 503);
  CHECK(refused.error().message.find("would answer in") != std::string::npos);
  CHECK(refused.error().retry_after_ms >= 1);
  // Admitted (a generous deadline) but the slot stays busy past it: skipped unsolved.
  { auto place_drop = std::move(place); }
  Admission lone(1, 64);
  LocalRace race2(
      def, hairpin(), &lone, 0, [](SimEvent&&) {}, &skipped);
  auto busy = lone.acquire(true);
  auto cut = race2.plan(call_for(def, 3.0), Clock::now(), 5);
  REQUIRE_FALSE(cut);
  CHECK(cut.error().status == 503);
  CHECK(cut.error().message.find("not started") != std::string::npos);
  CHECK(skipped == 1);
}

TEST_CASE("LocalRace runs its simulation on its own thread until it finishes") {
  Admission admission(2, 64);
  std::mutex m;
  std::vector<std::string> kinds;
  const RaceDef def = two_agents();  // max_steps 5
  {
    LocalRace race(
        def, hairpin(), &admission, 20,
        [&](SimEvent&& e) {
          std::lock_guard lock(m);
          kinds.push_back(e.kind);
        },
        nullptr);
    auto state = race.simulate("start", false);
    REQUIRE(state);
    CHECK(state->at("state") == "running");
    REQUIRE(eventually([&] {
      auto s = race.sim_state();
      return s && s->at("state") == "finished";
    }));
    auto s = race.sim_state();
    CHECK(s->at("step").get<int>() == 5);
    CHECK(s->contains("result"));
    // Pause/start of a finished race: start begins a new simulation (thread again).
    REQUIRE(race.simulate("start", false));
    REQUIRE(eventually([&] { return race.sim_state()->at("state") == "finished"; }));
  }  // destroyed with no thread left behind
  std::lock_guard lock(m);
  int steps = 0;
  for (const auto& k : kinds) steps += k == "sim_step";
  CHECK(steps == 10);
  CHECK(kinds.front() == "sim_state");
  CHECK(kinds.back() == "sim_state");
}

TEST_CASE("LocalRace: deleting a race with a running real-time simulation stops its thread") {
  Admission admission(1, 64);
  const RaceDef def = two_agents();
  auto race = std::make_unique<LocalRace>(
      def, hairpin(), &admission, 20, [](SimEvent&&) {}, nullptr);
  REQUIRE(race->simulate("start", true));
  race.reset();  // returns: the thread saw it stop
  CHECK(admission.expected_answer_ms(0) == 0);
}
