// The closed-loop simulator with fake planners (fixed or scripted controls), so every expected
// number is computed by hand: grid, finish interpolation, collisions, off-track, determinism.
#include <doctest/doctest.h>

#include <cmath>
#include <cstring>
#include <functional>
#include <memory>
#include <numbers>

#include "rapid/io/track_files.hpp"
#include "rapid/sim/simulator.hpp"
#include "rapid/solver/track.hpp"
#include "support/scene.hpp"

using namespace rapid::solver;
using namespace rapid::sim;

namespace {

// A straight open track along +x from x = 0 to x = length, half-widths w_left / w_right.
std::shared_ptr<const Track> straight_track(double length, double w_left, double w_right,
                                            std::optional<double> start_s = {}) {
  TrackSpec spec;
  spec.name = "straight";
  const int n = 11;
  for (int k = 0; k < n; ++k) {
    spec.points.push_back(TrackPoint{length * k / (n - 1), 0.0, w_right, w_left});
  }
  spec.start_s = start_s;
  auto track = Track::build(spec);
  REQUIRE(track.ok());
  return std::make_shared<const Track>(std::move(track).value());
}

// A closed circle of `radius`, counter-clockwise, start line at s = 0.
std::shared_ptr<const Track> circle_track(double radius, double w) {
  TrackSpec spec;
  spec.name = "circle";
  spec.closed = true;
  const int n = 64;
  for (int k = 0; k < n; ++k) {
    const double a = 2 * std::numbers::pi * k / n;
    spec.points.push_back(TrackPoint{radius * std::cos(a), radius * std::sin(a), w, w});
  }
  auto track = Track::build(spec);
  REQUIRE(track.ok());
  return std::make_shared<const Track>(std::move(track).value());
}

// Control of the ego as a function of the request (and the ego's state).
using ControlLaw = std::function<Eigen::VectorXd(const PlanRequest&, int ego)>;

// A planner that applies a control law and records every request it sees.
class FakePlanner final : public Planner {
 public:
  FakePlanner(int ego, int n, ControlLaw law, std::shared_ptr<std::vector<PlanRequest>> log)
      : ego_(ego), n_(n), law_(std::move(law)), log_(std::move(log)) {}
  PlannerKind kind() const override { return PlannerKind::reactive; }
  int ego() const override { return ego_; }
  Result<PlanResult> plan(const PlanRequest& request) override {
    if (log_) log_->push_back(request);
    if (!request.states[ego_]) return make_error(ErrorCode::invalid_argument, "ego absent");
    PlanResult result;
    result.ego = ego_;
    result.iterations = 3;
    result.solve_ms = 1.0;
    result.plans.resize(n_);
    Trajectory own;
    own.states.push_back(*request.states[ego_]);
    own.controls.push_back(law_(request, ego_));
    result.plans[ego_] = own;
    return result;
  }
  void reset() override {
    if (log_) log_->clear();
  }

 private:
  int ego_, n_;
  ControlLaw law_;
  std::shared_ptr<std::vector<PlanRequest>> log_;
};

// A planner that always fails with an Error.
class FailingPlanner final : public Planner {
 public:
  explicit FailingPlanner(int ego) : ego_(ego) {}
  PlannerKind kind() const override { return PlannerKind::reactive; }
  int ego() const override { return ego_; }
  Result<PlanResult> plan(const PlanRequest&) override {
    return make_error(ErrorCode::invalid_argument, "always fails");
  }
  void reset() override {}

 private:
  int ego_;
};

Eigen::VectorXd dubins_control(double a, double omega) {
  Eigen::VectorXd u(2);
  u << a, omega;
  return u;
}

ControlLaw constant(double a, double omega) {
  return [=](const PlanRequest&, int) { return dubins_control(a, omega); };
}

// Every agent gets the same law; requests of agent k are recorded in (*requests)[k].
PlannerFactory fake_factory(
    ControlLaw law, std::vector<std::shared_ptr<std::vector<PlanRequest>>>* requests = nullptr) {
  return [law, requests](PlannerKind, const RaceSetup& setup,
                         int ego) -> Result<std::unique_ptr<Planner>> {
    std::shared_ptr<std::vector<PlanRequest>> log;
    if (requests) {
      if (static_cast<int>(requests->size()) <= ego) requests->resize(ego + 1);
      (*requests)[ego] = std::make_shared<std::vector<PlanRequest>>();
      log = (*requests)[ego];
    }
    return std::unique_ptr<Planner>(
        new FakePlanner(ego, static_cast<int>(setup.agents.size()), law, log));
  };
}

std::vector<SimAgent> dubins_agents(int n) {
  std::vector<SimAgent> agents;
  for (int k = 0; k < n; ++k) {
    SimAgent a;
    a.spec.id = "car" + std::to_string(k);
    a.spec.model = ModelKind::dubins;
    a.spec.limits = default_limits(ModelKind::dubins);
    a.planner = PlannerKind::reactive;
    agents.push_back(a);
  }
  return agents;
}

Eigen::VectorXd dubins_state(double x, double y, double v, double theta) {
  Eigen::VectorXd s(4);
  s << x, y, v, theta;
  return s;
}

Simulator make_sim(std::shared_ptr<const Track> track, std::vector<SimAgent> agents, SimOptions sim,
                   PlannerFactory factory, PlannerOptions options = {}) {
  auto created = Simulator::create(std::move(track), std::move(agents), options, std::move(sim),
                                   std::move(factory));
  REQUIRE_MESSAGE(created.ok(), (created.ok() ? "" : created.error().message));
  return std::move(created).value();
}

bool bitwise_equal(const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
  return a.size() == b.size() &&
         std::memcmp(a.data(), b.data(), sizeof(double) * static_cast<std::size_t>(a.size())) == 0;
}

}  // namespace

TEST_CASE("grid: agent 0 ahead, alternating lateral offsets, inside the track, along the tangent") {
  auto track = straight_track(40, 1.5, 1.5, 8.0);
  auto agents = dubins_agents(4);
  std::vector<AgentSpec> specs;
  for (const auto& a : agents) specs.push_back(a.spec);
  GridOptions grid;  // defaults: gap 1.2, lateral 0.35, speed 1, front 0.5 m behind the start
  auto states = grid_states(*track, specs, grid, 1);
  REQUIRE(states.size() == 4);
  for (int k = 0; k < 4; ++k) {
    const TrackFrame f = track->locate(states[k](0), states[k](1));
    CHECK(f.s == doctest::Approx(8.0 - 0.5 - 1.2 * k).epsilon(1e-9));
    CHECK(f.e == doctest::Approx(k % 2 == 0 ? 0.35 : -0.35).epsilon(1e-9));
    CHECK(std::abs(f.e) < f.w_left - agents[k].spec.limits.radius);
    CHECK(states[k](2) == 1.0);
    CHECK(states[k](3) == doctest::Approx(track->heading(f.s)));
    if (k > 0) CHECK(track->locate(states[k - 1](0), states[k - 1](1)).s > f.s);
  }

  SUBCASE("jitter moves the slots, is seeded, and stays within its bound") {
    grid.jitter = 0.1;
    auto a = grid_states(*track, specs, grid, 5);
    auto b = grid_states(*track, specs, grid, 5);
    auto c = grid_states(*track, specs, grid, 6);
    bool differs = false;
    for (int k = 0; k < 4; ++k) {
      CHECK(bitwise_equal(a[k], b[k]));
      differs = differs || !bitwise_equal(a[k], c[k]);
      const TrackFrame f = track->locate(a[k](0), a[k](1));
      CHECK(std::abs(f.s - (8.0 - 0.5 - 1.2 * k)) <= 0.1 + 1e-9);
      CHECK(std::abs(f.e - (k % 2 == 0 ? 0.35 : -0.35)) <= 0.1 + 1e-9);
    }
    CHECK(differs);
  }

  SUBCASE("quadrotor slots hover at the grid altitude facing along the track") {
    AgentSpec quad{"q", ModelKind::quadrotor, default_limits(ModelKind::quadrotor)};
    auto q = grid_states(*track, {quad}, grid, 1);
    REQUIRE(q[0].size() == 6);
    CHECK(q[0](2) == kGridAltitude);
    CHECK(q[0](3) == 0.0);
    CHECK(q[0](4) == 0.0);
    CHECK(q[0](5) == doctest::Approx(track->heading(7.5)));
  }
}

TEST_CASE("grid on a closed track: slots behind the start line have s just below start_s") {
  auto track = circle_track(10, 1.5);
  SimOptions sim;
  sim.max_steps = 1;
  sim.grid.speed = 0;
  Simulator s = make_sim(track, dubins_agents(3), sim, fake_factory(constant(0, 0)));
  SimResult r = s.run();
  for (int k = 0; k < 3; ++k) {
    CHECK(r.agents[k].final_progress == doctest::Approx(-0.5 - 1.2 * k).epsilon(1e-6));
  }
  CHECK(r.order == std::vector<int>{0, 1, 2});
}

TEST_CASE("finish time is the exact crossing for constant speed; finished agents leave the race") {
  // Start line at 3 m (open default), finish at the last point, 30 m.
  auto track = straight_track(30, 1.5, 1.5);
  REQUIRE(track->finish_s() == doctest::Approx(30.0));
  SimOptions sim;
  sim.grid.speed = 2.0;
  sim.grid.gap = 1.3;  // crossing times fall between steps: the interpolation matters
  std::vector<std::shared_ptr<std::vector<PlanRequest>>> requests;
  PlannerOptions options;  // dt = 0.1
  Simulator s =
      make_sim(track, dubins_agents(2), sim, fake_factory(constant(0, 0), &requests), options);
  SimResult r = s.run();

  const double finish = track->finish_s();
  for (int k = 0; k < 2; ++k) {
    const double s0 = track->start_s() - 0.5 - 1.3 * k;
    const double expected = (finish - s0) / 2.0;
    REQUIRE(r.agents[k].finished);
    CHECK(*r.agents[k].finish_time == doctest::Approx(expected).epsilon(1e-9));
  }
  REQUIRE(r.winner.has_value());
  CHECK(*r.winner == 0);
  CHECK(r.order == std::vector<int>{0, 1});
  CHECK_FALSE(r.stalled);
  CHECK(r.collisions.empty());
  // The last agent crosses during the step that starts before its finish time.
  CHECK(r.steps == static_cast<int>(std::ceil(*r.agents[1].finish_time / options.dt)));
  CHECK(r.log.size() == static_cast<std::size_t>(r.steps + 1));

  // Agent 0 plans only while racing; afterwards agent 1's requests list it as absent.
  const double t0 = *r.agents[0].finish_time;
  REQUIRE(requests.size() == 2);
  for (const PlanRequest& q : *requests[0]) CHECK(q.stamp < t0);
  int absent = 0;
  for (const PlanRequest& q : *requests[1]) {
    REQUIRE(q.states.size() == 2);
    CHECK(q.states[1].has_value());
    if (q.stamp > t0) {
      CHECK_FALSE(q.states[0].has_value());
      ++absent;
    } else {
      CHECK(q.states[0].has_value());
    }
  }
  CHECK(absent > 0);

  // The held agent's state stays where it crossed; the log's controls mark it as finished.
  const SimStep& last = r.log.back();
  const std::size_t after = static_cast<std::size_t>(std::ceil(t0 / options.dt)) + 1;
  REQUIRE(after < r.log.size());
  CHECK(bitwise_equal(r.log[after].states[0], last.states[0]));
  CHECK_FALSE(r.log[after].controls[0].has_value());
  CHECK(std::isnan(r.log[after].solve_ms[0]));
  CHECK(r.log[after].iterations[0] == -1);
  CHECK(r.log[0].iterations[0] == 3);
  CHECK(r.agents[0].solve_ms.count == static_cast<int>(requests[0]->size()));
  CHECK(r.agents[0].solve_ms.median == 1.0);
  CHECK(r.agents[0].fallbacks == 0);
  CHECK(r.agents[0].clamped_controls == 0);
}

TEST_CASE("collisions: one event per pair and step below d_min, with whom") {
  auto track = straight_track(40, 2, 2);
  SimOptions sim;
  sim.max_steps = 8;
  // Agents 0 and 1 drive head-on across the track at 1 m/s each: the gap closes 0.2 m per step,
  // 1.0, 0.8, 0.6, 0.4, 0.2, 0.0, 0.2, 0.4, 0.6 at steps 0..8: below d_min = 0.3 at steps 4, 5, 6.
  // Agent 2 is far away.
  sim.initial_states = std::vector<Eigen::VectorXd>{dubins_state(10, 0.5, 1, -std::numbers::pi / 2),
                                                    dubins_state(10, -0.5, 1, std::numbers::pi / 2),
                                                    dubins_state(20, 0, 0, 0)};
  Simulator s = make_sim(track, dubins_agents(3), sim, fake_factory(constant(0, 0)));
  SimResult r = s.run();
  REQUIRE(r.collisions.size() == 3);
  for (int k = 0; k < 3; ++k) {
    const CollisionEvent& c = r.collisions[k];
    CHECK(c.step == 4 + k);
    CHECK(c.time == doctest::Approx(0.1 * (4 + k)));
    CHECK(c.a == 0);
    CHECK(c.b == 1);
    CHECK(c.distance < 0.3);
    CHECK(c.where.x() == doctest::Approx(10));
  }
  CHECK(r.agents[0].collisions == 3);
  CHECK(r.agents[1].collisions == 3);
  CHECK(r.agents[2].collisions == 0);
  CHECK(r.agents[0].collided_with == std::vector<int>{1});
  CHECK(r.agents[1].collided_with == std::vector<int>{0});
  CHECK(r.agents[2].collided_with.empty());
  // Nobody reaches the finish within max_steps.
  CHECK(r.stalled);
  CHECK(r.steps == 8);
  CHECK_FALSE(r.winner.has_value());
  for (const auto& a : r.agents) CHECK_FALSE(a.finished);
}

TEST_CASE("off-track steps are counted against each side's own half-width") {
  // Left half-width 1 m, right 3 m, radius 0.15: off on the left beyond e = 0.85.
  auto track = straight_track(40, 1, 3);
  SimOptions sim;
  sim.max_steps = 12;
  // Agent 0 drives left at 1 m/s from the centreline: e = 0.1 k at step k, off for k = 9..12.
  // Agent 1 drives right as far: e = -1.2 at most, inside the 3 m right half-width.
  sim.initial_states = std::vector<Eigen::VectorXd>{dubins_state(10, 0, 1, std::numbers::pi / 2),
                                                    dubins_state(20, 0, 1, -std::numbers::pi / 2)};
  Simulator s = make_sim(track, dubins_agents(2), sim, fake_factory(constant(0, 0)));
  SimResult r = s.run();
  CHECK(r.agents[0].offtrack_steps == 4);
  CHECK(r.agents[1].offtrack_steps == 0);
}

TEST_CASE("a failing planner brakes, counts as a failed plan and a fallback; clamping is counted") {
  auto track = straight_track(40, 1.5, 1.5);
  SimOptions sim;
  sim.max_steps = 5;
  sim.grid.speed = 1.0;
  auto factory = [](PlannerKind, const RaceSetup& setup,
                    int ego) -> Result<std::unique_ptr<Planner>> {
    if (ego == 0) return std::unique_ptr<Planner>(new FailingPlanner(ego));
    // Agent 1 asks for far more acceleration than a_max = 2: clamped every step.
    return std::unique_ptr<Planner>(new FakePlanner(ego, 2, constant(100, 0), nullptr));
  };
  Simulator s = make_sim(track, dubins_agents(2), sim, factory);
  SimResult r = s.run();
  CHECK(r.agents[0].failed_plans == 5);
  CHECK(r.agents[0].fallbacks == 5);
  CHECK(r.agents[0].solve_ms.count == 0);
  CHECK(r.log[0].plan_status[0] == "error");
  // Braking at a_min = -4 m/s^2 from 1 m/s stops in 0.25 s and never reverses.
  CHECK((*r.log[0].controls[0])(0) == doctest::Approx(-4.0));
  CHECK(r.log.back().states[0](2) == doctest::Approx(0.0));
  CHECK(r.agents[1].clamped_controls == 5);
  CHECK((*r.log[0].controls[1])(0) == doctest::Approx(2.0));
  CHECK(r.agents[1].failed_plans == 0);
}

TEST_CASE("bad input is an Error, not a crash") {
  auto track = straight_track(40, 1.5, 1.5);
  SimOptions sim;
  PlannerOptions bad;
  bad.horizon = 0;
  auto r1 = Simulator::create(track, dubins_agents(2), bad, sim, fake_factory(constant(0, 0)));
  REQUIRE_FALSE(r1.ok());
  CHECK(r1.error().field == "horizon");

  auto agents = dubins_agents(2);
  agents[1].spec.limits.v_max = -1;
  auto r2 = Simulator::create(track, agents, {}, sim, fake_factory(constant(0, 0)));
  REQUIRE_FALSE(r2.ok());
  CHECK(r2.error().field == "agents[1].v_max");

  sim.initial_states = std::vector<Eigen::VectorXd>{dubins_state(1, 0, 0, 0)};
  auto r3 = Simulator::create(track, dubins_agents(2), {}, sim, fake_factory(constant(0, 0)));
  REQUIRE_FALSE(r3.ok());
  CHECK(r3.error().field == "initial_states");

  auto r4 =
      Simulator::create(nullptr, dubins_agents(2), {}, SimOptions{}, fake_factory(constant(0, 0)));
  CHECK_FALSE(r4.ok());
}

TEST_CASE("deterministic: the same seed gives bitwise the same race") {
  auto track = circle_track(8, 1.5);
  // A steering law toward the centreline, so the agents go round and interact.
  ControlLaw steer = [track](const PlanRequest& q, int ego) {
    const Eigen::VectorXd& x = *q.states[ego];
    const TrackFrame f = track->locate(x(0), x(1));
    double dtheta = std::remainder(track->heading(f.s) - x(3), 2 * std::numbers::pi);
    const double omega = 2.0 * dtheta - 1.5 * f.e;
    const double a = 2.0 - 0.5 * ego - 0.3 * x(2);
    return dubins_control(a, omega);
  };
  SimOptions sim;
  sim.max_steps = 150;
  sim.seed = 11;
  sim.grid.jitter = 0.2;
  auto run_once = [&](std::uint64_t seed) {
    SimOptions o = sim;
    o.seed = seed;
    Simulator s = make_sim(track, dubins_agents(3), o, fake_factory(steer));
    return s.run();
  };
  SimResult a = run_once(11), b = run_once(11), c = run_once(12);
  REQUIRE(a.log.size() == b.log.size());
  for (std::size_t k = 0; k < a.log.size(); ++k) {
    for (int i = 0; i < 3; ++i) {
      CHECK(bitwise_equal(a.log[k].states[i], b.log[k].states[i]));
      CHECK(a.log[k].controls[i].has_value() == b.log[k].controls[i].has_value());
      if (a.log[k].controls[i] && b.log[k].controls[i]) {
        CHECK(bitwise_equal(*a.log[k].controls[i], *b.log[k].controls[i]));
      }
    }
  }
  CHECK(a.collisions.size() == b.collisions.size());
  CHECK(a.order == b.order);
  CHECK(a.steps == b.steps);
  CHECK_FALSE(bitwise_equal(a.log[0].states[0], c.log[0].states[0]));

  // run() again on the same simulator starts over from the same grid.
  Simulator s = make_sim(track, dubins_agents(3), sim, fake_factory(steer));
  SimResult r1 = s.run(), r2 = s.run();
  REQUIRE(r1.log.size() == r2.log.size());
  CHECK(bitwise_equal(r1.log.back().states[2], r2.log.back().states[2]));
  // The circle's finish is one lap (8 * 2 pi m) after the start: everyone gets round.
  CHECK(a.agents[0].final_progress > 0);
}

TEST_CASE("quadrotor: the applied control is clamped to planar v_max with vz and rates zero") {
  auto track = straight_track(40, 1.5, 1.5);
  SimOptions sim;
  sim.max_steps = 10;
  std::vector<SimAgent> agents(1);
  agents[0].spec = AgentSpec{"q", ModelKind::quadrotor, default_limits(ModelKind::quadrotor)};
  agents[0].planner = PlannerKind::reactive;
  ControlLaw too_fast = [](const PlanRequest&, int) {
    Eigen::VectorXd u(6);
    u << 3.0, 0.0, 0.5, 0.1, 0.0, 0.2;  // 3 m/s > v_max = 1.8, climbing and turning
    return u;
  };
  Simulator s = make_sim(track, agents, sim, fake_factory(too_fast));
  SimResult r = s.run();
  CHECK(r.agents[0].clamped_controls == 10);
  const Eigen::VectorXd& u = *r.log[0].controls[0];
  CHECK(u(0) == doctest::Approx(1.8));
  for (int k = 1; k < 6; ++k) CHECK(u(k) == 0.0);
  const Eigen::VectorXd& x = r.log.back().states[0];
  CHECK(x(2) == kGridAltitude);
  CHECK(x(5) == doctest::Approx(r.log[0].states[0](5)));
  CHECK(r.agents[0].final_progress == doctest::Approx(track->start_s() - 0.5 + 1.8).epsilon(1e-6));
}

// ---- SimSession: the race a step at a time ----

namespace {

SimSession make_session(std::shared_ptr<const Track> track, std::vector<SimAgent> agents,
                        SimOptions sim, PlannerFactory factory, PlannerOptions options = {}) {
  auto created = SimSession::create(std::move(track), std::move(agents), options, std::move(sim),
                                    std::move(factory));
  REQUIRE_MESSAGE(created.ok(), (created.ok() ? "" : created.error().message));
  return std::move(created).value();
}

bool same_optional(const std::optional<Eigen::VectorXd>& a,
                   const std::optional<Eigen::VectorXd>& b) {
  return a.has_value() == b.has_value() && (!a || bitwise_equal(*a, *b));
}

bool same_trajectory(const std::optional<Trajectory>& a, const std::optional<Trajectory>& b) {
  if (a.has_value() != b.has_value()) return false;
  if (!a) return true;
  if (a->states.size() != b->states.size() || a->controls.size() != b->controls.size()) {
    return false;
  }
  for (std::size_t t = 0; t < a->states.size(); ++t) {
    if (!bitwise_equal(a->states[t], b->states[t])) return false;
  }
  for (std::size_t t = 0; t < a->controls.size(); ++t) {
    if (!bitwise_equal(a->controls[t], b->controls[t])) return false;
  }
  return true;
}

bool same_double(double a, double b) {
  return std::memcmp(&a, &b, sizeof a) == 0;  // NaN == NaN, bit for bit
}

void check_same_step(const SimStep& a, const SimStep& b, bool compare_plans = true) {
  CHECK(same_double(a.time, b.time));
  REQUIRE(a.states.size() == b.states.size());
  for (std::size_t i = 0; i < a.states.size(); ++i) {
    CAPTURE(i);
    CHECK(bitwise_equal(a.states[i], b.states[i]));
    CHECK(same_optional(a.controls[i], b.controls[i]));
    CHECK(a.plan_status[i] == b.plan_status[i]);
    CHECK(a.iterations[i] == b.iterations[i]);
    CHECK(std::isnan(a.solve_ms[i]) == std::isnan(b.solve_ms[i]));
    if (compare_plans) CHECK(same_trajectory(a.ego_plans[i], b.ego_plans[i]));
  }
}

// Everything but the solve times (wall clock) bit for bit.
void check_same_result(const SimResult& a, const SimResult& b) {
  CHECK(a.winner == b.winner);
  CHECK(a.order == b.order);
  CHECK(a.steps == b.steps);
  CHECK(a.stalled == b.stalled);
  REQUIRE(a.collisions.size() == b.collisions.size());
  for (std::size_t k = 0; k < a.collisions.size(); ++k) {
    const CollisionEvent &x = a.collisions[k], &y = b.collisions[k];
    CHECK(x.step == y.step);
    CHECK(same_double(x.time, y.time));
    CHECK(x.a == y.a);
    CHECK(x.b == y.b);
    CHECK(same_double(x.distance, y.distance));
    CHECK(bitwise_equal(x.where, y.where));
  }
  REQUIRE(a.agents.size() == b.agents.size());
  for (std::size_t i = 0; i < a.agents.size(); ++i) {
    CAPTURE(i);
    const AgentReport &x = a.agents[i], &y = b.agents[i];
    CHECK(x.id == y.id);
    CHECK(x.planner == y.planner);
    CHECK(x.finished == y.finished);
    CHECK(x.finish_time.has_value() == y.finish_time.has_value());
    if (x.finish_time && y.finish_time) CHECK(same_double(*x.finish_time, *y.finish_time));
    CHECK(x.collisions == y.collisions);
    CHECK(x.collided_with == y.collided_with);
    CHECK(x.offtrack_steps == y.offtrack_steps);
    CHECK(x.fallbacks == y.fallbacks);
    CHECK(x.failed_plans == y.failed_plans);
    CHECK(x.clamped_controls == y.clamped_controls);
    CHECK(x.solve_ms.count == y.solve_ms.count);
    CHECK(same_double(x.final_progress, y.final_progress));
  }
  REQUIRE(a.log.size() == b.log.size());
  for (std::size_t k = 0; k < a.log.size(); ++k) {
    CAPTURE(k);
    check_same_step(a.log[k], b.log[k]);
  }
}

// Steps a session to the end, keeping every report.
std::vector<SimStepReport> step_to_end(SimSession& session) {
  std::vector<SimStepReport> reports;
  while (!session.done()) {
    auto report = session.step();
    REQUIRE(report.ok());
    reports.push_back(std::move(report).value());
  }
  return reports;
}

// The circle race of the determinism test: three agents steering toward the centreline.
ControlLaw steer_on(std::shared_ptr<const Track> track) {
  return [track](const PlanRequest& q, int ego) {
    const Eigen::VectorXd& x = *q.states[ego];
    const TrackFrame f = track->locate(x(0), x(1));
    const double dtheta = std::remainder(track->heading(f.s) - x(3), 2 * std::numbers::pi);
    return dubins_control(2.0 - 0.5 * ego - 0.3 * x(2), 2.0 * dtheta - 1.5 * f.e);
  };
}

// A straight race with something in every channel: agents 0 and 1 cross head-on (collisions at
// steps 4..6), agent 1 then leaves the track on the left (e = -0.5 + 0.1 k > 0.85 from k = 14),
// agent 2 finishes in step 14 -> 15 (2.9 m at 2 m/s), agents 3 and 4 stand overlapping from step 0
// on.
struct BusyRace {
  std::shared_ptr<const Track> track = straight_track(40, 1, 3);
  SimOptions sim;
  BusyRace() {
    sim.max_steps = 20;
    sim.initial_states = std::vector<Eigen::VectorXd>{
        dubins_state(10, 0.5, 1, -std::numbers::pi / 2),
        dubins_state(10, -0.5, 1, std::numbers::pi / 2), dubins_state(37.1, 0, 2, 0),
        dubins_state(30, 0, 0, 0), dubins_state(30, 0.2, 0, 0)};
  }
};

// Returns every present agent's plan (a joint planner), alpha = ego + 0.5, and on odd steps an
// iteration-limit fallback; agent 2's plan has no first control (the simulator must brake).
class JointFakePlanner final : public Planner {
 public:
  JointFakePlanner(int ego, int n) : ego_(ego), n_(n) {}
  PlannerKind kind() const override { return PlannerKind::rapid; }
  int ego() const override { return ego_; }
  Result<PlanResult> plan(const PlanRequest& request) override {
    PlanResult result;
    result.ego = ego_;
    result.alpha = ego_ + 0.5;
    if (calls_++ % 2 == 1) {
      result.fallback = true;
      result.status = PlanStatus::fallback_iterate;
      result.reason = FallbackReason::iteration_limit;
    }
    result.plans.resize(n_);
    for (int j = 0; j < n_; ++j) {
      if (!request.states[j]) continue;
      Trajectory t;
      t.states.push_back(*request.states[j]);
      if (ego_ != 2) t.controls.push_back(dubins_control(0.1 * j, 0));
      result.plans[j] = t;
    }
    return result;
  }
  void reset() override { calls_ = 0; }

 private:
  int ego_, n_, calls_ = 0;
};

}  // namespace

TEST_CASE("session: stepping to the end gives run()'s result, bit for bit") {
  SUBCASE("circle race with jitter") {
    auto track = circle_track(8, 1.5);
    SimOptions sim;
    sim.max_steps = 150;
    sim.seed = 11;
    sim.grid.jitter = 0.2;
    Simulator whole = make_sim(track, dubins_agents(3), sim, fake_factory(steer_on(track)));
    SimSession live = make_session(track, dubins_agents(3), sim, fake_factory(steer_on(track)));
    const std::vector<SimStepReport> reports = step_to_end(live);
    const SimResult expected = whole.run();
    check_same_result(live.result(), expected);
    CHECK(static_cast<int>(reports.size()) == expected.steps);
    CHECK(live.steps() == expected.steps);
    CHECK(live.time() == doctest::Approx(expected.steps * 0.1));
    for (int i = 0; i < 3; ++i)
      CHECK(bitwise_equal(live.states()[i], expected.log.back().states[i]));
    // Each report is the log's step k, then snapshot k + 1.
    for (std::size_t k = 0; k < reports.size(); ++k) {
      CAPTURE(k);
      CHECK(reports[k].index == static_cast<int>(k));
      check_same_step(reports[k].step, expected.log[k], /*compare_plans=*/false);
      CHECK(same_double(reports[k].next_time, expected.log[k + 1].time));
      for (int i = 0; i < 3; ++i) {
        CHECK(bitwise_equal(reports[k].next_states[i], expected.log[k + 1].states[i]));
      }
      CHECK(reports[k].done == (k + 1 == reports.size()));
    }
    // Progress of the last snapshot is the final progress; laps count from the start line.
    for (int i = 0; i < 3; ++i) {
      const Progress& p = reports.back().next_progress[i];
      CHECK(same_double(p.s, expected.agents[i].final_progress));
      CHECK(p.lap == static_cast<int>(std::floor((p.s - track->start_s()) / track->length())));
    }
    // Planned with the grid just behind the start line: lap -1 until the line is crossed.
    CHECK(reports.front().next_progress.back().lap == -1);
  }

  SUBCASE("the busy straight race (collisions, off-track, a finish, a stall)") {
    BusyRace race;
    Simulator whole =
        make_sim(race.track, dubins_agents(5), race.sim, fake_factory(constant(0, 0)));
    SimSession live =
        make_session(race.track, dubins_agents(5), race.sim, fake_factory(constant(0, 0)));
    step_to_end(live);
    const SimResult expected = whole.run();
    CHECK(expected.stalled);
    check_same_result(live.result(), expected);
  }

  SUBCASE("recorded plans, failing and joint planners") {
    auto track = straight_track(30, 1.5, 1.5);
    SimOptions sim;
    sim.max_steps = 40;
    sim.record_plans = true;
    PlannerFactory factory = [](PlannerKind, const RaceSetup& setup,
                                int ego) -> Result<std::unique_ptr<Planner>> {
      if (ego == 0) return std::unique_ptr<Planner>(new FailingPlanner(ego));
      return std::unique_ptr<Planner>(
          new JointFakePlanner(ego, static_cast<int>(setup.agents.size())));
    };
    Simulator whole = make_sim(track, dubins_agents(3), sim, factory);
    SimSession live = make_session(track, dubins_agents(3), sim, factory);
    step_to_end(live);
    const SimResult expected = whole.run();
    check_same_result(live.result(), expected);
    CHECK(expected.log[0].ego_plans[1].has_value());
  }
}

TEST_CASE("session: reset() goes back to the start and reproduces the same steps") {
  auto track = circle_track(8, 1.5);
  SimOptions sim;
  sim.max_steps = 150;
  sim.grid.jitter = 0.2;
  std::vector<std::shared_ptr<std::vector<PlanRequest>>> requests;
  SimSession live =
      make_session(track, dubins_agents(3), sim, fake_factory(steer_on(track), &requests));
  CHECK(live.steps() == 0);
  CHECK(live.time() == 0.0);
  for (int i = 0; i < 3; ++i) CHECK(bitwise_equal(live.states()[i], live.initial_states()[i]));

  std::vector<SimStepReport> first;
  for (int k = 0; k < 12; ++k) {
    auto report = live.step();
    REQUIRE(report.ok());
    first.push_back(std::move(report).value());
  }
  CHECK(live.steps() == 12);
  CHECK_FALSE(bitwise_equal(live.states()[0], live.initial_states()[0]));
  CHECK(requests[0]->size() == 12);

  live.reset();
  CHECK(requests[0]->empty());  // the planners were reset too
  CHECK(live.steps() == 0);
  CHECK(live.time() == 0.0);
  CHECK_FALSE(live.done());
  for (int i = 0; i < 3; ++i) CHECK(bitwise_equal(live.states()[i], live.initial_states()[i]));
  const SimResult fresh = live.result();
  CHECK(fresh.steps == 0);
  CHECK(fresh.log.size() == 1);
  CHECK(fresh.agents[0].solve_ms.count == 0);

  for (int k = 0; k < 12; ++k) {
    CAPTURE(k);
    auto again = live.step();
    REQUIRE(again.ok());
    CHECK(again->index == k);
    check_same_step(again->step, first[k].step);
    for (int i = 0; i < 3; ++i)
      CHECK(bitwise_equal(again->next_states[i], first[k].next_states[i]));
  }

  // Reset in the middle of a race that ended: the race can be run again to the same end.
  step_to_end(live);
  const SimResult ended = live.result();
  live.reset();
  step_to_end(live);
  check_same_result(live.result(), ended);
}

TEST_CASE("session: result() mid-race is the race so far; step() after the end is an Error") {
  BusyRace race;
  Simulator whole = make_sim(race.track, dubins_agents(5), race.sim, fake_factory(constant(0, 0)));
  const SimResult full = whole.run();
  SimSession live =
      make_session(race.track, dubins_agents(5), race.sim, fake_factory(constant(0, 0)));

  // Before the first step: the initial snapshot's events are there already.
  const SimResult start = live.result();
  CHECK(start.steps == 0);
  CHECK(start.log.size() == 1);
  REQUIRE(start.collisions.size() == 1);
  CHECK(start.collisions[0].step == 0);
  CHECK(start.collisions[0].a == 3);
  CHECK(start.collisions[0].b == 4);
  CHECK_FALSE(start.stalled);
  CHECK_FALSE(start.winner.has_value());

  for (int k = 1; k <= race.sim.max_steps; ++k) {
    CAPTURE(k);
    REQUIRE(live.step().ok());
    const SimResult r = live.result();
    CHECK(r.steps == k);
    CHECK(r.stalled == (k == race.sim.max_steps));
    REQUIRE(r.log.size() == static_cast<std::size_t>(k + 1));
    for (int j = 0; j < k; ++j) check_same_step(r.log[j], full.log[j]);
    for (int i = 0; i < 5; ++i) CHECK(bitwise_equal(r.log.back().states[i], live.states()[i]));
    for (const auto& c : r.log.back().controls) CHECK_FALSE(c.has_value());
    // Exactly the events of the snapshots so far.
    std::size_t so_far = 0;
    for (const CollisionEvent& c : full.collisions) so_far += c.step <= k ? 1 : 0;
    CHECK(r.collisions.size() == so_far);
    // Agent 2 crosses the line in step 14 -> 15 (2.9 m at 2 m/s from 37.1 m): the winner from then
    // on.
    CHECK(r.agents[2].finished == (k >= 15));
    CHECK(r.winner.has_value() == (k >= 15));
    CHECK(r.order.front() == (k >= 15 ? 2 : r.order.front()));
    CHECK(r.agents[1].offtrack_steps == std::max(0, k - 13));
  }
  CHECK(live.done());
  check_same_result(live.result(), full);

  auto late = live.step();
  REQUIRE_FALSE(late.ok());
  CHECK(late.error().code == ErrorCode::out_of_range);
  CHECK(late.error().field == "step");
  check_same_result(live.result(), full);  // the failed call changed nothing
}

TEST_CASE("session: the reports' collisions, off-track and finishes add up to the result") {
  BusyRace race;
  SimSession live =
      make_session(race.track, dubins_agents(5), race.sim, fake_factory(constant(0, 0)));
  const SimResult start = live.result();
  const std::vector<SimStepReport> reports = step_to_end(live);
  const SimResult end = live.result();
  REQUIRE(static_cast<int>(reports.size()) == end.steps);

  std::vector<CollisionEvent> events = start.collisions;
  std::vector<int> offtrack(5, 0), finished(5, 0);
  for (int i = 0; i < 5; ++i) offtrack[i] = start.agents[i].offtrack_steps;
  for (const SimStepReport& r : reports) {
    CAPTURE(r.index);
    for (const CollisionEvent& c : r.collisions) CHECK(c.step == r.index + 1);
    events.insert(events.end(), r.collisions.begin(), r.collisions.end());
    REQUIRE(r.offtrack.size() == 5);
    for (int i = 0; i < 5; ++i) offtrack[i] += r.offtrack[i] ? 1 : 0;
    for (int i : r.finished_now) {
      ++finished[i];
      // The interpolated crossing lies within this step.
      REQUIRE(end.agents[i].finish_time.has_value());
      CHECK(*end.agents[i].finish_time > r.step.time);
      CHECK(*end.agents[i].finish_time <= r.next_time);
    }
  }
  REQUIRE(events.size() == end.collisions.size());
  for (std::size_t k = 0; k < events.size(); ++k) {
    CHECK(events[k].step == end.collisions[k].step);
    CHECK(events[k].a == end.collisions[k].a);
    CHECK(events[k].b == end.collisions[k].b);
  }
  // 3 head-on events (steps 4..6) and 21 overlapping ones (steps 0..20).
  CHECK(end.collisions.size() == 24);
  for (int i = 0; i < 5; ++i) {
    CAPTURE(i);
    CHECK(offtrack[i] == end.agents[i].offtrack_steps);
    CHECK(finished[i] == (end.agents[i].finished ? 1 : 0));
  }
  CHECK(end.agents[1].offtrack_steps == 7);
  CHECK(finished == std::vector<int>{0, 0, 1, 0, 0});
  // The finished agent is held and no longer counted or planned.
  const SimStepReport& after = reports.back();
  CHECK(after.step.plan_status[2].empty());
  CHECK(after.plans[2].empty());
  CHECK(std::isnan(after.alpha[2]));
  CHECK(after.fallback_reason[2].empty());
  CHECK_FALSE(after.offtrack[2]);
  CHECK(after.done);
}

TEST_CASE("session: the report carries every planned agent's trajectory, alpha and fallbacks") {
  auto track = straight_track(40, 1.5, 1.5);
  SimOptions sim;
  sim.max_steps = 4;  // record_plans off: the log keeps no plans, the reports do
  PlannerFactory factory = [](PlannerKind, const RaceSetup& setup,
                              int ego) -> Result<std::unique_ptr<Planner>> {
    if (ego == 0) return std::unique_ptr<Planner>(new FailingPlanner(ego));
    if (ego == 1) return std::unique_ptr<Planner>(new FakePlanner(ego, 4, constant(0, 0), nullptr));
    return std::unique_ptr<Planner>(
        new JointFakePlanner(ego, static_cast<int>(setup.agents.size())));
  };
  SimSession live = make_session(track, dubins_agents(4), sim, factory);
  for (int k = 0; k < 4; ++k) {
    CAPTURE(k);
    auto r = live.step();
    REQUIRE(r.ok());
    REQUIRE(r->plans.size() == 4);
    // Agent 0's plan() failed: no result at all, the simulator braked.
    CHECK(r->plans[0].empty());
    CHECK(std::isnan(r->alpha[0]));
    CHECK(r->fallback_reason[0].empty());
    CHECK(r->step.plan_status[0] == "error");
    CHECK_FALSE(r->step.ego_plans[0].has_value());
    // Agent 1 plans only itself (reactive-like).
    REQUIRE(r->plans[1].size() == 4);
    for (int j = 0; j < 4; ++j) CHECK(r->plans[1][j].has_value() == (j == 1));
    CHECK(r->alpha[1] == 0.0);
    CHECK(r->fallback_reason[1] == "none");
    // Agents 2 and 3 plan everyone (joint); agent 2's own plan has no first control, so it
    // braked, but its result is still reported.
    for (int i : {2, 3}) {
      CAPTURE(i);
      REQUIRE(r->plans[i].size() == 4);
      for (int j = 0; j < 4; ++j) {
        REQUIRE(r->plans[i][j].has_value());
        CHECK(bitwise_equal(r->plans[i][j]->states[0], r->step.states[j]));
      }
      CHECK(r->alpha[i] == i + 0.5);
      CHECK(r->fallback_reason[i] == (k % 2 == 1 ? "iteration_limit" : "none"));
      REQUIRE(r->step.ego_plans[i].has_value());
      CHECK(same_trajectory(r->step.ego_plans[i], r->plans[i][i]));
    }
    CHECK(r->step.plan_status[2] == "error");
    CHECK(r->step.plan_status[3] == (k % 2 == 1 ? "fallback_iterate" : "solved"));
    CHECK(r->step.controls[3].has_value());
    CHECK((*r->step.controls[3])(0) == doctest::Approx(0.3));
  }
  const SimResult result = live.result();
  for (const SimStep& s : result.log) {
    for (const auto& p : s.ego_plans) CHECK_FALSE(p.has_value());
  }
  CHECK(result.agents[2].failed_plans == 4);
  CHECK(result.agents[3].fallbacks == 2);
}

TEST_CASE("session with real planners: RAPID reports the joint plan, reactive its own; = run()") {
  auto track = rapid::test::track_named("oval");
  std::vector<SimAgent> agents(2);
  agents[0].spec.id = "rapid";
  agents[0].planner = PlannerKind::rapid;
  agents[1].spec.id = "reactive";
  agents[1].planner = PlannerKind::reactive;
  SimOptions sim;
  sim.max_steps = 4;
  const double s0 = track->start_s() + 3.0;
  sim.initial_states = std::vector<Eigen::VectorXd>{rapid::test::car(*track, s0, 0.3, 1.5),
                                                    rapid::test::car(*track, s0 - 1.0, -0.3, 1.5)};
  auto created = SimSession::create(track, agents, PlannerOptions{}, sim);
  REQUIRE(created.ok());
  SimSession live = std::move(created).value();
  const std::vector<SimStepReport> reports = step_to_end(live);
  REQUIRE(reports.size() == 4);
  for (const SimStepReport& r : reports) {
    CAPTURE(r.index);
    REQUIRE(r.plans[0].size() == 2);
    CHECK(r.plans[0][0].has_value());
    CHECK(r.plans[0][1].has_value());  // the equilibrium includes the opponent
    REQUIRE(r.plans[1].size() == 2);
    CHECK_FALSE(r.plans[1][0].has_value());
    CHECK(r.plans[1][1].has_value());
    CHECK(std::isfinite(r.alpha[0]));
    CHECK(r.alpha[1] == 0.0);
    CHECK_FALSE(r.fallback_reason[0].empty());
  }
  auto whole = Simulator::create(track, agents, PlannerOptions{}, sim);
  REQUIRE(whole.ok());
  check_same_result(live.result(), whole->run());
}

TEST_CASE("default step budget: the distance to the finish at half the slowest v_max, >= 600") {
  auto tenth = rapid::io::load_track_file(std::string(RAPID_TEST_DATA_DIR) + "/circuit_tenth.csv");
  REQUIRE(tenth.ok());
  auto track = std::make_shared<const Track>(std::move(tenth).value());
  std::vector<AgentSpec> agents(3);
  for (int i = 0; i < 3; ++i) {
    agents[i].id = "a" + std::to_string(i);
    agents[i].limits = default_limits(ModelKind::dubins);
  }
  agents[2].limits.v_max = 2.0;  // the slowest sets the pace
  const auto x0 = grid_states(*track, agents, GridOptions{}, 1);
  // The rear slot is 0.5 + 2 * 1.2 m behind the start line; the finish is one lap on.
  const double distance = track->length() + 0.5 + 2.4;
  const int expected = static_cast<int>(std::ceil(distance / (0.5 * 2.0) / 0.1));
  CHECK(default_max_steps(*track, agents, x0, 0.1) == expected);
  CHECK(default_max_steps(*track, agents, x0, 0.05) == doctest::Approx(2 * expected).epsilon(1e-3));
  auto laps = track->spec();
  laps.laps = 2;
  auto two = Track::build(laps);
  REQUIRE(two.ok());
  CHECK(default_max_steps(*two, agents, x0, 0.1) ==
        static_cast<int>(std::ceil((distance + track->length()) / (0.5 * 2.0) / 0.1)));
  // Short tracks keep 600.
  auto hairpin = builtin_track("hairpin");
  REQUIRE(hairpin.ok());
  CHECK(default_max_steps(*hairpin, agents, grid_states(*hairpin, agents, GridOptions{}, 1), 0.1) ==
        kMinBudgetSteps);
  // A session fills it in; an explicit one stays.
  std::vector<SimAgent> sim_agents;
  for (const auto& a : agents) sim_agents.push_back(SimAgent{a, PlannerKind::reactive});
  auto session = SimSession::create(track, sim_agents, PlannerOptions{}, SimOptions{});
  REQUIRE(session.ok());
  CHECK(session->sim_options().max_steps == expected);
  SimOptions fixed;
  fixed.max_steps = 7;
  auto session7 = SimSession::create(track, sim_agents, PlannerOptions{}, fixed);
  REQUIRE(session7.ok());
  CHECK(session7->sim_options().max_steps == 7);
}

TEST_CASE("a race on a full-size circuit (TUM convention) finishes within the default budget") {
  // A 400 m stretch of the 7.2 km generated circuit (points every 5 m, half-widths 4.5-7 m)
  // through its 20 m hairpin and the kinks after it, as an open track; full-size speeds (8 m/s).
  // The whole lap is too long for a unit test (docs/tracks.md has its figures).
  auto full = rapid::io::load_track_file(std::string(RAPID_TEST_DATA_DIR) + "/circuit_7km.csv");
  REQUIRE(full.ok());
  TrackSpec part;
  part.name = "stretch";
  for (int k = 220; k <= 300; ++k) part.points.push_back(full->spec().points[k]);
  auto built = Track::build(part);
  REQUIRE_MESSAGE(built.ok(), (built.ok() ? "" : built.error().message));
  auto track = std::make_shared<const Track>(std::move(built).value());
  CHECK(track->length() == doctest::Approx(400).epsilon(0.01));
  CHECK(track->min_radius_of_curvature() < 25);  // the hairpin is in it
  std::vector<SimAgent> agents(2);
  for (int i = 0; i < 2; ++i) {
    agents[i].spec.id = "a" + std::to_string(i);
    agents[i].spec.limits = default_limits(ModelKind::dubins);
    agents[i].spec.limits.v_max = 8.0;
    agents[i].planner = i == 0 ? PlannerKind::rapid : PlannerKind::reactive;
  }
  auto sim = Simulator::create(track, agents, PlannerOptions{}, SimOptions{});
  REQUIRE(sim.ok());
  const SimResult r = sim->run();
  CHECK(!r.stalled);
  for (const auto& a : r.agents) {
    CHECK(a.finished);
    CHECK(a.collisions == 0);
  }
  CHECK(r.steps < *sim->sim_options().max_steps);
}

// ---- The realistic plant (race_plant.hpp): mocap noise, latency, waypoint lag ----

namespace {

std::vector<SimAgent> quad_agents(int n) {
  std::vector<SimAgent> agents(n);
  for (int k = 0; k < n; ++k) {
    agents[k].spec = AgentSpec{"q" + std::to_string(k), ModelKind::quadrotor,
                               default_limits(ModelKind::quadrotor)};
    agents[k].planner = PlannerKind::reactive;
  }
  return agents;
}

ControlLaw quad_velocity(double vx, double vy) {
  return [=](const PlanRequest&, int) {
    Eigen::VectorXd u = Eigen::VectorXd::Zero(6);
    u << vx, vy, 0, 0, 0, 0;
    return u;
  };
}

SimOptions realistic(double lag, double noise, double latency, int steps) {
  SimOptions sim;
  sim.max_steps = steps;
  sim.seed = 5;
  sim.plant.kind = PlantKind::realistic;
  sim.plant.lag_tau_s = lag;
  sim.plant.noise_std_m = noise;
  sim.plant.latency_s = latency;
  return sim;
}

}  // namespace

TEST_CASE("realistic plant: every planner is given the same seeded noisy snapshot, logged") {
  auto track = straight_track(60, 1.5, 1.5);
  std::vector<std::shared_ptr<std::vector<PlanRequest>>> requests;
  const SimOptions sim = realistic(0.1, 0.01, 0.02, 20);
  Simulator s =
      make_sim(track, quad_agents(3), sim, fake_factory(quad_velocity(1.0, 0.0), &requests));
  const SimResult r = s.run();
  REQUIRE(requests.size() == 3);
  for (const auto& log : requests) REQUIRE(log->size() == 20);
  double worst_noise = 0;
  for (int k = 0; k < 20; ++k) {
    CAPTURE(k);
    REQUIRE(r.log[k].observed.size() == 3);
    for (int j = 0; j < 3; ++j) {
      // The same snapshot for the three planners, the ego's own state included, as logged.
      CHECK(bitwise_equal(*(*requests[0])[k].states[j], r.log[k].observed[j]));
      CHECK(bitwise_equal(*(*requests[1])[k].states[j], r.log[k].observed[j]));
      CHECK(bitwise_equal(*(*requests[2])[k].states[j], r.log[k].observed[j]));
      worst_noise = std::max(
          worst_noise, (r.log[k].observed[j].head<2>() - r.log[k].states[j].head<2>()).norm());
      // Attitude is not measured with noise; only positions are.
      CHECK(r.log[k].observed[j].tail<3>() == r.log[k].states[j].tail<3>());
    }
    CHECK((*requests[0])[k].stamp == doctest::Approx(0.1 * k));
  }
  CHECK(worst_noise > 0.001);  // the noise is there ...
  CHECK(worst_noise < 0.1);    // ... at the mocap's scale (latency 0.02-0.03 s at 1 m/s included)
  // Seeded: the same race again, bit for bit; another seed, another mocap.
  const SimResult again = s.run();
  for (int k = 0; k < 20; ++k)
    for (int j = 0; j < 3; ++j)
      CHECK(bitwise_equal(again.log[k].observed[j], r.log[k].observed[j]));
  SimOptions other = sim;
  other.seed = 6;
  const SimResult r6 =
      make_sim(track, quad_agents(3), other, fake_factory(quad_velocity(1.0, 0.0))).run();
  CHECK_FALSE(bitwise_equal(r6.log[3].observed[0], r.log[3].observed[0]));
  // The ideal plant logs no separate observation (the planners saw `states`).
  SimOptions ideal = sim;
  ideal.plant = PlantOptions{};
  std::vector<std::shared_ptr<std::vector<PlanRequest>>> ideal_requests;
  const SimResult ri =
      make_sim(track, quad_agents(3), ideal, fake_factory(quad_velocity(1.0, 0.0), &ideal_requests))
          .run();
  CHECK(ri.log[4].observed.empty());
  CHECK(bitwise_equal(*(*ideal_requests[1])[4].states[2], ri.log[4].states[2]));
}

TEST_CASE("realistic plant: the waypoint lag and the mocap latency are applied") {
  auto track = straight_track(60, 1.5, 1.5);
  SUBCASE("lag: each step the drone covers 1 - exp(-dt / tau) of the way to its waypoint") {
    const SimResult r = make_sim(track, quad_agents(1), realistic(0.1, 0.0, 0.0, 5),
                                 fake_factory(quad_velocity(1.0, 0.0)))
                            .run();
    // The first waypoint is 0.1 m ahead of the start; after one step (tau = dt) the drone is
    // 1 - 1/e of the way there.
    CHECK(r.log[1].states[0](0) - r.log[0].states[0](0) ==
          doctest::Approx(0.1 * (1 - std::exp(-1.0))).epsilon(1e-9));
    CHECK(r.log[1].states[0](1) == doctest::Approx(r.log[0].states[0](1)).epsilon(1e-12));
  }
  SUBCASE("latency: a pose 0.15 s old shows the drone where it was a step and a half ago") {
    // No lag: a drone jumps to its waypoint within the plant's first 5 ms substep, so the
    // position 0.15 s before step k (k >= 2) is the true state of step k - 1.
    const SimResult r = make_sim(track, quad_agents(2), realistic(0.0, 0.0, 0.15, 8),
                                 fake_factory(quad_velocity(1.0, 0.0)))
                            .run();
    for (int k = 2; k < 8; ++k) {
      CAPTURE(k);
      for (int j = 0; j < 2; ++j) {
        CHECK(r.log[k].observed[j](0) == doctest::Approx(r.log[k - 1].states[j](0)).epsilon(1e-12));
      }
    }
    // A waypoint 0.1 m ahead of a position one step old is where the drone already is every
    // other step: from step 2 on it moves in every second step only (latency costs speed).
    CHECK(r.log[8].states[0](0) - r.log[2].states[0](0) == doctest::Approx(0.3).epsilon(1e-9));
  }
  SUBCASE("no lag, noise or latency: the ideal race") {
    const auto law = quad_velocity(1.2, 0.3);
    SimOptions ideal;
    ideal.max_steps = 12;
    const SimResult a = make_sim(track, quad_agents(2), ideal, fake_factory(law)).run();
    const SimResult b =
        make_sim(track, quad_agents(2), realistic(0.0, 0.0, 0.0, 12), fake_factory(law)).run();
    for (int k = 0; k <= 12; ++k)
      for (int j = 0; j < 2; ++j)
        CHECK((a.log[k].states[j] - b.log[k].states[j]).lpNorm<Eigen::Infinity>() < 1e-12);
  }
}

TEST_CASE("realistic plant: finite differences of the observed positions carry the mocap noise") {
  // Hovering drones (u = 0): the velocity reactive MPC estimates from two consecutive snapshots
  // (PlannerBase::predict: (p_k - p_{k-1}) / (stamp_k - stamp_{k-1})) is pure mocap noise, of std
  // sqrt(2) * noise / dt per axis. A slow drone (tau 10 s) so that it hardly chases its waypoint,
  // which is where it was seen, noise included (with no lag it would jump there each step and
  // the differences would be noise / dt).
  auto track = straight_track(60, 1.5, 1.5);
  std::vector<std::shared_ptr<std::vector<PlanRequest>>> requests;
  const double noise = 0.01;
  make_sim(track, quad_agents(2), realistic(10.0, noise, 0.0, 400),
           fake_factory(quad_velocity(0.0, 0.0), &requests))
      .run();
  const auto& seen = *requests[0];
  double sum = 0, sum2 = 0;
  int n = 0;
  for (std::size_t k = 1; k < seen.size(); ++k) {
    const double dt = seen[k].stamp - seen[k - 1].stamp;
    REQUIRE(dt == doctest::Approx(0.1));
    const double v = ((*seen[k].states[1])(0) - (*seen[k - 1].states[1])(0)) / dt;
    sum += v;
    sum2 += v * v;
    ++n;
  }
  const double mean = sum / n, std = std::sqrt(sum2 / n - mean * mean);
  CHECK(std::abs(mean) < 0.03);
  CHECK(std == doctest::Approx(std::sqrt(2.0) * noise / 0.1).epsilon(0.15));
}

TEST_CASE("realistic plant: quadrotors only, bad parameters are field errors") {
  auto track = straight_track(60, 1.5, 1.5);
  auto cars = SimSession::create(track, dubins_agents(2), PlannerOptions{},
                                 realistic(0.1, 0.0, 0.0, 5), fake_factory(constant(0, 0)));
  REQUIRE_FALSE(cars.ok());
  CHECK(cars.error().field == "plant");
  SimOptions bad = realistic(-0.1, 0.0, 0.0, 5);
  auto lag = SimSession::create(track, quad_agents(2), PlannerOptions{}, bad,
                                fake_factory(quad_velocity(0, 0)));
  REQUIRE_FALSE(lag.ok());
  CHECK(lag.error().field == "plant.lag_tau_s");
  bad = realistic(0.1, 0.0, 0.0, 5);
  bad.plant.dropout = 1.0;
  auto drop = SimSession::create(track, quad_agents(2), PlannerOptions{}, bad,
                                 fake_factory(quad_velocity(0, 0)));
  REQUIRE_FALSE(drop.ok());
  CHECK(drop.error().field == "plant.dropout");
}
