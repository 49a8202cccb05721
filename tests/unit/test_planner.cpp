// The planners' public contract (planner.hpp), for RAPID and reactive MPC: bad input is an Error
// naming the field; a solved plan is consistent with the model, the bounds, the track and d_min;
// absent agents are left out; warm starts help and reset() forgets them; infeasible snapshots and
// budgets give flagged fallbacks; results are deterministic; quadrotors race planar; progress on
// closed tracks is unwrapped. Nothing here asserts on wall time.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "fallback.hpp"
#include "rapid/sim/builtin_tracks.hpp"
#include "rapid/sim/simulator.hpp"
#include "rapid/solver/dynamics.hpp"
#include "rapid/solver/planner.hpp"

using namespace rapid::solver;
using namespace rapid::sim;

namespace {

constexpr double kTol = 1e-6;
const PlannerKind kKinds[] = {PlannerKind::rapid, PlannerKind::reactive};

std::shared_ptr<const Track> builtin(const std::string& name) {
  static std::map<std::string, std::shared_ptr<const Track>> cache;  // build() of the oval: ~19 ms
  auto it = cache.find(name);
  if (it != cache.end()) return it->second;
  auto t = builtin_track(name);
  REQUIRE(t.ok());
  auto track = std::make_shared<const Track>(std::move(t).value());
  cache[name] = track;
  return track;
}

// A Dubins car at arc length s, lateral offset e (+ left), heading along the track.
Eigen::VectorXd car(const Track& track, double s, double e, double v) {
  const Eigen::Vector2d p = track.position(s) + e * track.normal(s);
  Eigen::VectorXd x(4);
  x << p.x(), p.y(), v, track.heading(s);
  return x;
}

// A quadrotor at (s, e), at the grid altitude, level, yawed along the track.
Eigen::VectorXd quad(const Track& track, double s, double e) {
  const Eigen::Vector2d p = track.position(s) + e * track.normal(s);
  Eigen::VectorXd x(6);
  x << p.x(), p.y(), kGridAltitude, 0.0, 0.0, track.heading(s);
  return x;
}

AgentSpec agent(const std::string& id, ModelKind model = ModelKind::dubins) {
  AgentSpec a;
  a.id = id;
  a.model = model;
  a.limits = default_limits(model);
  return a;
}

RaceSetup setup_of(const std::string& track, int n, ModelKind model = ModelKind::dubins) {
  RaceSetup setup;
  setup.track = builtin(track);
  for (int i = 0; i < n; ++i) setup.agents.push_back(agent("a" + std::to_string(i), model));
  return setup;
}

PlanRequest request_of(const std::vector<std::optional<Eigen::VectorXd>>& states,
                       double stamp = 0) {
  PlanRequest r;
  r.stamp = stamp;
  r.states = states;
  return r;
}

std::unique_ptr<Planner> planner_of(PlannerKind kind, const RaceSetup& setup, int ego) {
  auto p = make_planner(kind, setup, ego);
  REQUIRE(p.ok());
  return std::move(p).value();
}

// The Error of a plan() call that must fail.
Error plan_error(Planner& planner, const PlanRequest& request) {
  auto r = planner.plan(request);
  REQUIRE_FALSE(r.ok());
  return r.error();
}

// Every structural and physical property a returned trajectory must have (fallbacks included):
// sizes, the snapshot as states[0], dynamic consistency and the control and speed bounds.
void check_consistent(const Trajectory& traj, const Eigen::VectorXd& x0, const AgentSpec& spec,
                      const PlannerOptions& o) {
  const auto model = make_dynamics(spec.model);
  const AgentLimits& lim = spec.limits;
  REQUIRE(traj.states.size() == static_cast<size_t>(o.horizon + 1));
  REQUIRE(traj.controls.size() == static_cast<size_t>(o.horizon));
  REQUIRE(traj.states[0].size() == x0.size());
  CHECK((traj.states[0].array() == x0.array()).all());
  for (int t = 0; t < o.horizon; ++t) {
    CAPTURE(t);
    REQUIRE(traj.states[t + 1].size() == model->nx());
    REQUIRE(traj.controls[t].size() == model->nu());
    Eigen::VectorXd next(model->nx());
    model->step(traj.states[t].data(), traj.controls[t].data(), o.dt, next.data());
    CHECK((next - traj.states[t + 1]).cwiseAbs().maxCoeff() <= kTol);
    const Eigen::VectorXd& u = traj.controls[t];
    if (spec.model == ModelKind::dubins) {
      CHECK(u[0] >= lim.a_min - kTol);
      CHECK(u[0] <= lim.a_max + kTol);
      CHECK(std::abs(u[1]) <= lim.omega_max + kTol);
      CHECK(traj.states[t + 1][2] <= lim.v_max + kTol);
      CHECK(traj.states[t + 1][2] >= lim.v_min - kTol);
    } else {
      CHECK(std::hypot(u[0], u[1]) <= lim.v_max + kTol);
      for (int c = 2; c < u.size(); ++c) CHECK(std::abs(u[c]) <= 1e-9);
    }
  }
}

// The track margin: |e| keeps the body radius inside both edges where the controls reach.
void check_on_track(const Trajectory& traj, const AgentSpec& spec, const Track& track, double s0) {
  const auto model = make_dynamics(spec.model);
  double s = s0;
  for (size_t t = 1; t < traj.states.size(); ++t) {
    CAPTURE(t);
    const Eigen::VectorXd& x = traj.states[t];
    const TrackFrame fr = track.project(x[0], x[1], s);
    s = fr.s;
    if (static_cast<int>(t) < model->position_lag()) continue;
    CHECK(fr.converged);
    CHECK(fr.w_left - fr.e >= spec.limits.radius - kTol);
    CHECK(fr.w_right + fr.e >= spec.limits.radius - kTol);
  }
}

// Pairwise centre distances of every planned trajectory, where the controls reach (t >= lag).
void check_separated(const PlanResult& result, const RaceSetup& setup) {
  for (size_t a = 0; a < result.plans.size(); ++a) {
    for (size_t b = a + 1; b < result.plans.size(); ++b) {
      if (!result.plans[a] || !result.plans[b]) continue;
      const int lag = std::min(make_dynamics(setup.agents[a].model)->position_lag(),
                               make_dynamics(setup.agents[b].model)->position_lag());
      for (int t = std::max(1, lag); t <= setup.options.horizon; ++t) {
        CAPTURE(a);
        CAPTURE(b);
        CAPTURE(t);
        const Eigen::VectorXd& xa = result.plans[a]->states[t];
        const Eigen::VectorXd& xb = result.plans[b]->states[t];
        CHECK(std::hypot(xa[0] - xb[0], xa[1] - xb[1]) >= setup.options.d_min - kTol);
      }
    }
  }
}

// All checks of a converged plan.
void check_solved(const PlanResult& result, const RaceSetup& setup, const PlanRequest& request,
                  PlannerKind kind) {
  const Track& track = *setup.track;
  CHECK(result.status == PlanStatus::solved);
  CHECK_FALSE(result.fallback);
  CHECK(result.reason == FallbackReason::none);
  REQUIRE(result.plans.size() == setup.agents.size());
  REQUIRE(result.progress.size() == setup.agents.size());
  for (size_t i = 0; i < setup.agents.size(); ++i) {
    CAPTURE(i);
    const bool present = request.states[i].has_value();
    CHECK(result.progress[i].has_value() == present);
    const bool planned =
        present && (kind == PlannerKind::rapid || static_cast<int>(i) == result.ego);
    REQUIRE(result.plans[i].has_value() == planned);
    if (!planned) continue;
    check_consistent(*result.plans[i], *request.states[i], setup.agents[i], setup.options);
    check_on_track(*result.plans[i], setup.agents[i], track, result.progress[i]->s);
  }
  if (kind == PlannerKind::rapid) check_separated(result, setup);
  CHECK(result.plan_violation <= kTol);
}

bool same_bits(const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
  return a.size() == b.size() &&
         std::memcmp(a.data(), b.data(), sizeof(double) * static_cast<size_t>(a.size())) == 0;
}

// Bitwise equality of everything a plan returns except its wall times.
void check_identical(const PlanResult& a, const PlanResult& b) {
  CHECK(a.status == b.status);
  CHECK(a.reason == b.reason);
  CHECK(a.iterations == b.iterations);
  CHECK(a.solver_status == b.solver_status);
  CHECK(std::memcmp(&a.alpha, &b.alpha, sizeof(double)) == 0);
  REQUIRE(a.plans.size() == b.plans.size());
  for (size_t i = 0; i < a.plans.size(); ++i) {
    CAPTURE(i);
    REQUIRE(a.plans[i].has_value() == b.plans[i].has_value());
    if (!a.plans[i]) continue;
    REQUIRE(a.plans[i]->states.size() == b.plans[i]->states.size());
    REQUIRE(a.plans[i]->controls.size() == b.plans[i]->controls.size());
    for (size_t t = 0; t < a.plans[i]->states.size(); ++t)
      CHECK(same_bits(a.plans[i]->states[t], b.plans[i]->states[t]));
    for (size_t t = 0; t < a.plans[i]->controls.size(); ++t)
      CHECK(same_bits(a.plans[i]->controls[t], b.plans[i]->controls[t]));
  }
  REQUIRE(a.progress.size() == b.progress.size());
  for (size_t i = 0; i < a.progress.size(); ++i) {
    REQUIRE(a.progress[i].has_value() == b.progress[i].has_value());
    if (!a.progress[i]) continue;
    CHECK(std::memcmp(&a.progress[i]->s, &b.progress[i]->s, sizeof(double)) == 0);
    CHECK(a.progress[i]->lap == b.progress[i]->lap);
  }
}

// A closed loop where every agent has its own planner of `kind` and applies the first control of
// its own plan to the true dynamics. Returns every request and every agent's result.
struct Loop {
  std::vector<PlanRequest> requests;
  std::vector<std::vector<PlanResult>> results;  // [step][agent]
  std::vector<Eigen::VectorXd> final_states;
};

Loop run_loop(std::vector<std::unique_ptr<Planner>>& planners, const RaceSetup& setup,
              std::vector<Eigen::VectorXd> x, int steps, double stamp0 = 0) {
  Loop loop;
  const double dt = setup.options.dt;
  for (int k = 0; k < steps; ++k) {
    PlanRequest r = request_of({x.begin(), x.end()}, stamp0 + k * dt);
    std::vector<PlanResult> step;
    std::vector<Eigen::VectorXd> next = x;
    for (size_t i = 0; i < planners.size(); ++i) {
      auto res = planners[i]->plan(r);
      REQUIRE(res.ok());
      REQUIRE(res->plans[i].has_value());
      const Eigen::VectorXd& u = res->plans[i]->controls.at(0);
      make_dynamics(setup.agents[i].model)->step(x[i].data(), u.data(), dt, next[i].data());
      step.push_back(std::move(res).value());
    }
    loop.requests.push_back(std::move(r));
    loop.results.push_back(std::move(step));
    x = next;
  }
  loop.final_states = x;
  return loop;
}

std::vector<std::unique_ptr<Planner>> planners_of(PlannerKind kind, const RaceSetup& setup) {
  std::vector<std::unique_ptr<Planner>> out;
  for (size_t i = 0; i < setup.agents.size(); ++i)
    out.push_back(planner_of(kind, setup, static_cast<int>(i)));
  return out;
}

bool near(double a, double b, double tol) {
  return std::abs(a - b) <= tol;
}

bool is_fallback_status(PlanStatus s) {
  return s == PlanStatus::solved_relaxed || s == PlanStatus::fallback_shifted ||
         s == PlanStatus::fallback_brake || s == PlanStatus::fallback_iterate;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// 1. Bad input

TEST_CASE("plan: malformed requests are an Error naming the field") {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  RaceSetup setup = setup_of("oval", 2);
  setup.agents[1] = agent("q", ModelKind::quadrotor);
  const Track& track = *setup.track;
  const Eigen::VectorXd x0 = car(track, 2.0, 0.35, 1.0);
  const Eigen::VectorXd x1 = quad(track, 0.5, -0.35);
  for (PlannerKind kind : kKinds) {
    const std::string name = to_string(kind);
    CAPTURE(name);
    auto p = planner_of(kind, setup, 0);

    SUBCASE("wrong number of states") {
      for (auto states : {std::vector<std::optional<Eigen::VectorXd>>{x0},
                          std::vector<std::optional<Eigen::VectorXd>>{x0, x1, x1},
                          std::vector<std::optional<Eigen::VectorXd>>{}}) {
        const Error e = plan_error(*p, request_of(states));
        CHECK(e.field == "states");
        CHECK(e.code == ErrorCode::invalid_argument);
        CHECK_FALSE(e.message.empty());
      }
    }
    SUBCASE("wrong state size") {
      // Agent 1 is a quadrotor (6 entries): a Dubins-sized state is wrong.
      const Error e = plan_error(*p, request_of({x0, car(track, 0.5, -0.35, 1.0)}));
      CHECK(e.field == "states[1]");
      CHECK(e.code == ErrorCode::invalid_argument);
      const Error e0 = plan_error(*p, request_of({Eigen::VectorXd::Zero(3), x1}));
      CHECK(e0.field == "states[0]");
    }
    SUBCASE("non-finite entries") {
      Eigen::VectorXd bad0 = x0;
      bad0[2] = nan;
      CHECK(plan_error(*p, request_of({bad0, x1})).field == "states[0][2]");
      Eigen::VectorXd bad1 = x1;
      bad1[5] = inf;
      CHECK(plan_error(*p, request_of({x0, bad1})).field == "states[1][5]");
      bad1 = x1;
      bad1[0] = -inf;
      const Error e = plan_error(*p, request_of({x0, bad1}));
      CHECK(e.field == "states[1][0]");
      CHECK(e.code == ErrorCode::invalid_argument);
    }
    SUBCASE("the ego's state is missing") {
      CHECK(plan_error(*p, request_of({std::nullopt, x1})).field == "states[0]");
      auto p1 = planner_of(kind, setup, 1);
      CHECK(plan_error(*p1, request_of({x0, std::nullopt})).field == "states[1]");
    }
    SUBCASE("non-finite stamp") {
      for (double stamp : {nan, inf, -inf}) {
        CAPTURE(stamp);
        CHECK(plan_error(*p, request_of({x0, x1}, stamp)).field == "stamp");
      }
    }
    SUBCASE("negative or non-finite deadline, max_iterations below 1") {
      for (double d : {-1.0, -1e-9, nan, inf}) {
        CAPTURE(d);
        PlanRequest r = request_of({x0, x1});
        r.deadline_ms = d;
        const Error e = plan_error(*p, r);
        CHECK(e.field == "deadline_ms");
        CHECK(e.code == ErrorCode::out_of_range);
      }
      PlanRequest r = request_of({x0, x1});
      r.max_iterations = 0;
      CHECK(plan_error(*p, r).field == "max_iterations");
    }
    // Bad requests leave the planner usable: a good request afterwards solves.
    PlanRequest good = request_of({x0, x1});
    auto ok = p->plan(good);
    REQUIRE(ok.ok());
    CHECK(ok->plans[0].has_value());
  }
}

TEST_CASE("make_planner: an invalid RaceSetup is an Error naming the field") {
  for (PlannerKind kind : kKinds) {
    const std::string name = to_string(kind);
    CAPTURE(name);
    auto field_of = [&](const RaceSetup& s, int ego = 0) {
      auto p = make_planner(kind, s, ego);
      REQUIRE_FALSE(p.ok());
      CHECK_FALSE(p.error().message.empty());
      return p.error().field;
    };
    RaceSetup s = setup_of("oval", 2);
    {
      RaceSetup b = s;
      b.options.horizon = 0;
      CHECK(field_of(b) == "horizon");
    }
    {
      RaceSetup b = s;
      b.options.dt = -0.1;
      CHECK(field_of(b) == "dt");
    }
    {
      RaceSetup b = s;
      b.options.d_min = 0;
      CHECK(field_of(b) == "d_min");
    }
    {
      RaceSetup b = s;
      b.agents[1].id = b.agents[0].id;
      CHECK(field_of(b) == "agents[1].id");
    }
    {
      RaceSetup b = s;
      b.agents.clear();
      CHECK(field_of(b) == "agents");
    }
    {
      RaceSetup b = s;
      b.agents[1].limits.v_max = -1;
      CHECK(field_of(b) == "agents[1].v_max");
    }
    {
      RaceSetup b = s;
      b.track.reset();
      CHECK(field_of(b) == "track");
    }
    {
      RaceSetup b = s;
      for (int i = 2; i < 33; ++i) b.agents.push_back(agent("a" + std::to_string(i)));
      CHECK(field_of(b) == "agents");  // at most 32
    }
    CHECK(field_of(s, 2) == "ego");
    CHECK(field_of(s, -1) == "ego");
    CHECK(make_planner(kind, s, 1).ok());
  }
  CHECK(make_planner(PlannerKind::seibr, setup_of("oval", 2), 0).ok());
}

TEST_CASE("PlannerOptions::validate lists every bad field at once") {
  CHECK(PlannerOptions{}.validate().empty());
  PlannerOptions o;
  o.horizon = 0;
  o.dt = -0.1;
  o.d_min = 0;
  o.max_iterations = 0;
  o.tolerance = std::numeric_limits<double>::quiet_NaN();
  const auto errors = o.validate();
  std::set<std::string> fields;
  for (const Error& e : errors) {
    fields.insert(e.field);
    CHECK(e.code == ErrorCode::out_of_range);
    CHECK_FALSE(e.message.empty());
  }
  CHECK(errors.size() == 5);
  CHECK(fields == std::set<std::string>{"horizon", "dt", "d_min", "max_iterations", "tolerance"});

  // RaceSetup::validate adds the agents' and the race's own errors to the options' ones.
  RaceSetup s = setup_of("oval", 2);
  s.options = o;
  s.agents[1].id = s.agents[0].id;
  s.agents[0].limits.radius = -1;
  std::set<std::string> all;
  for (const Error& e : s.validate()) all.insert(e.field);
  CHECK(all == std::set<std::string>{"horizon", "dt", "d_min", "max_iterations", "tolerance",
                                     "agents[0].radius", "agents[1].id"});
}

// ---------------------------------------------------------------------------------------------
// 2. Converged plans

TEST_CASE("a converged plan is consistent, within bounds, on the track and separated") {
  struct Scene {
    const char* track;
    double s0, e0, v0, s1, e1, v1;
  };
  // Side by side on the oval's straight; close behind on the hairpin's approach and in its turn.
  const Scene scenes[] = {
      {"oval", 2.0, 0.35, 1.0, 1.2, -0.35, 1.0},
      {"oval", 9.0, 0.0, 2.0, 8.4, 0.3, 2.2},  // entering the first semicircle
      {"hairpin", 4.0, 0.3, 1.5, 3.2, -0.3, 1.5},
      {"hairpin", 11.5, 0.0, 1.2, 10.8, 0.2, 1.2},  // in the hairpin
  };
  for (PlannerKind kind : kKinds) {
    for (const Scene& sc : scenes) {
      const std::string name = std::string(to_string(kind)) + " " + sc.track;
      CAPTURE(name);
      CAPTURE(sc.s0);
      RaceSetup setup = setup_of(sc.track, 2);
      const Track& track = *setup.track;
      const PlanRequest r =
          request_of({car(track, sc.s0, sc.e0, sc.v0), car(track, sc.s1, sc.e1, sc.v1)});
      for (int ego : {0, 1}) {
        CAPTURE(ego);
        auto p = planner_of(kind, setup, ego);
        auto res = p->plan(r);
        REQUIRE(res.ok());
        CHECK(res->ego == ego);
        CHECK(res->iterations > 0);
        check_solved(*res, setup, r, kind);
        // Progress is the projection of each agent's state.
        CHECK(near(res->progress[0]->s, sc.s0, 1e-4));
        CHECK(near(res->progress[1]->s, sc.s1, 1e-4));
        CHECK(near(res->progress[0]->e, sc.e0, 1e-4));
        CHECK(near(res->progress[1]->e, sc.e1, 1e-4));
        if (kind == PlannerKind::reactive) CHECK(res->alpha == 0);
      }
    }
  }
}

TEST_CASE("a converged plan with three agents: RAPID plans all, reactive the ego only") {
  RaceSetup setup = setup_of("oval", 3);
  const Track& track = *setup.track;
  const PlanRequest r = request_of(
      {car(track, 3.0, 0.0, 1.5), car(track, 2.2, 0.4, 1.5), car(track, 2.2, -0.4, 1.5)});
  for (PlannerKind kind : kKinds) {
    const std::string name = to_string(kind);
    CAPTURE(name);
    auto p = planner_of(kind, setup, 1);
    auto res = p->plan(r);
    REQUIRE(res.ok());
    check_solved(*res, setup, r, kind);
    // Three agents within 1 m of each other: Algorithm 1 switches the attraction on.
    if (kind == PlannerKind::rapid) CHECK(res->alpha == setup.options.alpha_active);
  }
}

// ---------------------------------------------------------------------------------------------
// 3. Absent agents

TEST_CASE("absent agents are left out of the problem") {
  RaceSetup setup = setup_of("oval", 3);
  const Track& track = *setup.track;
  const Eigen::VectorXd x0 = car(track, 3.0, 0.3, 1.5), x1 = car(track, 3.0, -0.4, 1.5),
                        x2 = car(track, 2.2, -0.3, 1.5);
  for (PlannerKind kind : kKinds) {
    const std::string name = to_string(kind);
    CAPTURE(name);
    SUBCASE("absent from the first request") {
      auto p = planner_of(kind, setup, 0);
      const PlanRequest r = request_of({x0, std::nullopt, x2});
      auto res = p->plan(r);
      REQUIRE(res.ok());
      check_solved(*res, setup, r, kind);
      CHECK_FALSE(res->plans[1].has_value());
      CHECK_FALSE(res->progress[1].has_value());
      CHECK(res->plans[2].has_value() == (kind == PlannerKind::rapid));
    }
    SUBCASE("leaving and coming back after warm solves") {
      // The warm start was built with all three; agent 1 then leaves and comes back.
      auto p = planner_of(kind, setup, 2);
      const std::vector<std::vector<std::optional<Eigen::VectorXd>>> seq = {
          {x0, x1, x2}, {x0, std::nullopt, x2}, {std::nullopt, std::nullopt, x2}, {x0, x1, x2}};
      for (size_t k = 0; k < seq.size(); ++k) {
        CAPTURE(k);
        const PlanRequest r = request_of(seq[k], 0.1 * static_cast<double>(k));
        auto res = p->plan(r);
        REQUIRE(res.ok());
        check_solved(*res, setup, r, kind);
      }
    }
  }
}

// ---------------------------------------------------------------------------------------------
// 4. Warm start and reset

TEST_CASE("warm starts take fewer iterations; reset() makes the next solve cold") {
  RaceSetup setup = setup_of("oval", 2);
  const Track& track = *setup.track;
  // Side by side into the first semicircle (it starts at s = 7.5). On the straight at v_max a cold
  // solve is as cheap as a warm one (measured: 5 against 6-7 iterations); the curve is where the
  // warm start earns its keep.
  const std::vector<Eigen::VectorXd> x = {car(track, 10.0, 0.35, 1.5), car(track, 9.1, -0.35, 1.5)};
  for (PlannerKind kind : kKinds) {
    const std::string name = to_string(kind);
    CAPTURE(name);
    auto planners = planners_of(kind, setup);
    const int steps = 20;
    Loop loop = run_loop(planners, setup, x, steps);
    for (int i : {0, 1}) {
      CAPTURE(i);
      const int cold = loop.results[0][i].iterations;
      double warm = 0;
      for (int k = 1; k < steps; ++k) {
        CHECK(loop.results[k][i].status == PlanStatus::solved);
        warm += loop.results[k][i].iterations;
      }
      warm /= steps - 1;
      CAPTURE(cold);
      CAPTURE(warm);
      CHECK(warm < cold);
    }
    // The control experiment: the same loop with warm starts off takes more iterations per step.
    {
      RaceSetup cold_setup = setup;
      cold_setup.options.warm_start = false;
      auto cold_planners = planners_of(kind, cold_setup);
      const Loop cold_loop = run_loop(cold_planners, cold_setup, x, steps);
      double warm_total = 0, cold_total = 0;
      for (int k = 1; k < steps; ++k) {
        warm_total += loop.results[k][0].iterations;
        cold_total += cold_loop.results[k][0].iterations;
      }
      CAPTURE(warm_total);
      CAPTURE(cold_total);
      CHECK(warm_total < cold_total);
      check_identical(cold_loop.results[0][0], loop.results[0][0]);  // both start cold
    }
    // After reset() the next solve is exactly a fresh planner's: replaying the first request
    // repeats the first cold solve bit for bit (same iterations), and a later request gives what
    // a fresh planner gives from it.
    for (int i : {0, 1}) {
      CAPTURE(i);
      planners[i]->reset();
      auto again = planners[i]->plan(loop.requests[0]);
      REQUIRE(again.ok());
      check_identical(*again, loop.results[0][i]);
      CHECK(again->iterations == loop.results[0][i].iterations);
    }
    const PlanRequest next =
        request_of({loop.final_states.begin(), loop.final_states.end()}, steps * setup.options.dt);
    planners[0]->reset();
    auto reset_res = planners[0]->plan(next);
    auto fresh_res = planner_of(kind, setup, 0)->plan(next);
    REQUIRE(reset_res.ok());
    REQUIRE(fresh_res.ok());
    check_identical(*reset_res, *fresh_res);
  }
}

TEST_CASE("a snapshot far from where the last plan put an agent starts that agent cold") {
  // A client that restarts its race from the grid (bench_load's episodes, a reset in the lab)
  // after many warm steps: the shifted plan is metres away from the snapshot. With ipm that
  // start was declared infeasible (and the cold-dual soft retry from the same primal start
  // failed too: fallback_shifted); a fresh planner solves the same snapshot at once.
  RaceSetup setup = setup_of("hairpin", 2);
  const Track& track = *setup.track;
  const std::vector<Eigen::VectorXd> grid = {car(track, 1.0, 0.35, 1.0),
                                             car(track, -0.2, -0.35, 1.0)};
  for (PlannerKind kind : kKinds) {
    const std::string name = to_string(kind);
    CAPTURE(name);
    auto planners = planners_of(kind, setup);
    const Loop loop = run_loop(planners, setup, grid, 60);
    const double moved = (loop.final_states[0].head<2>() - grid[0].head<2>()).norm();
    REQUIRE(moved > 5.0);  // far along the track: the warm start is no start for the grid
    const PlanRequest back = request_of({grid.begin(), grid.end()}, 60 * setup.options.dt);
    auto res = planners[0]->plan(back);
    REQUIRE(res.ok());
    CHECK(res->status == PlanStatus::solved);
    CHECK_FALSE(res->fallback);
  }
}

// ---------------------------------------------------------------------------------------------
// 5. Infeasible snapshots and budgets give flagged fallbacks

TEST_CASE("overlapping agents give a flagged fallback, never an Error") {
  RaceSetup setup = setup_of("oval", 2);
  const Track& track = *setup.track;
  // 0.1 m apart side by side (d_min 0.3): no control separates them by t = 2.
  const PlanRequest r = request_of({car(track, 2.0, 0.05, 1.0), car(track, 2.0, -0.05, 1.0)});
  for (PlannerKind kind : kKinds) {
    const std::string name = to_string(kind);
    CAPTURE(name);
    for (int ego : {0, 1}) {
      CAPTURE(ego);
      auto p = planner_of(kind, setup, ego);
      auto res = p->plan(r);
      REQUIRE(res.ok());
      REQUIRE(res->plans[ego].has_value());
      check_consistent(*res->plans[ego], *r.states[ego], setup.agents[ego], setup.options);
      CHECK(res->fallback == (res->status != PlanStatus::solved));
      if (res->status == PlanStatus::solved) {
        check_separated(*res, setup);
      } else {
        // A fallback (or any relaxed status a planner may add) is flagged and explained by the
        // snapshot itself.
        CHECK(res->fallback);
        CHECK(res->reason == FallbackReason::infeasible_start);
      }
    }
  }
}

TEST_CASE("an agent slightly off the track gives a safe plan or a flagged fallback") {
  RaceSetup setup = setup_of("oval", 2);
  const Track& track = *setup.track;
  for (double e : {track.width_left(2.0) + 0.1, -(track.width_right(2.0) + 0.1)}) {
    CAPTURE(e);
    const PlanRequest r = request_of({car(track, 2.0, e, 1.0), car(track, -3.0, 0.0, 1.0)});
    for (PlannerKind kind : kKinds) {
      const std::string name = to_string(kind);
      CAPTURE(name);
      // Ego 0 is the one off the track; ego 1 (on the track, 5 m behind) sees it in its race.
      for (int ego : {0, 1}) {
        CAPTURE(ego);
        auto p = planner_of(kind, setup, ego);
        auto res = p->plan(r);
        REQUIRE(res.ok());
        REQUIRE(res->plans[ego].has_value());
        check_consistent(*res->plans[ego], *r.states[ego], setup.agents[ego], setup.options);
        CHECK(near(res->progress[0]->e, e, 1e-4));
        if (res->status == PlanStatus::solved) {
          CHECK_FALSE(res->fallback);
          check_on_track(*res->plans[ego], setup.agents[ego], track, res->progress[ego]->s);
        } else {
          CHECK(res->fallback);
          CHECK(is_fallback_status(res->status));
          CHECK(res->reason != FallbackReason::none);
        }
        if (ego == 0 && res->fallback) CHECK(res->reason == FallbackReason::infeasible_start);
      }
    }
  }
}

TEST_CASE("a 0.001 ms deadline gives a fallback with reason time_limit") {
  RaceSetup setup = setup_of("oval", 2);
  const Track& track = *setup.track;
  const PlanRequest base = request_of({car(track, 2.0, 0.35, 1.0), car(track, 1.0, -0.35, 1.0)});
  for (PlannerKind kind : kKinds) {
    const std::string name = to_string(kind);
    CAPTURE(name);
    SUBCASE("per request") {
      auto p = planner_of(kind, setup, 0);
      PlanRequest r = base;
      r.deadline_ms = 0.001;
      auto res = p->plan(r);
      REQUIRE(res.ok());
      CHECK(res->fallback);
      CHECK(is_fallback_status(res->status));
      CHECK(res->reason == FallbackReason::time_limit);
      REQUIRE(res->plans[0].has_value());
      check_consistent(*res->plans[0], *r.states[0], setup.agents[0], setup.options);
      // The override is for this call only: the next one (no deadline) solves.
      auto again = p->plan(base);
      REQUIRE(again.ok());
      check_solved(*again, setup, base, kind);
    }
    SUBCASE("from the options") {
      RaceSetup s = setup;
      s.options.deadline_ms = 0.001;
      auto p = planner_of(kind, s, 0);
      auto res = p->plan(base);
      REQUIRE(res.ok());
      CHECK(res->fallback);
      CHECK(res->reason == FallbackReason::time_limit);
    }
  }
}

TEST_CASE("max_iterations = 1 gives a fallback with reason iteration_limit") {
  RaceSetup setup = setup_of("oval", 2);
  const Track& track = *setup.track;
  const PlanRequest base = request_of({car(track, 2.0, 0.35, 1.0), car(track, 1.0, -0.35, 1.0)});
  for (PlannerKind kind : kKinds) {
    const std::string name = to_string(kind);
    CAPTURE(name);
    auto p = planner_of(kind, setup, 0);
    PlanRequest r = base;
    r.max_iterations = 1;
    auto res = p->plan(r);
    REQUIRE(res.ok());
    CHECK(res->fallback);
    CHECK(is_fallback_status(res->status));
    CHECK(res->reason == FallbackReason::iteration_limit);
    // Out of iterations, the soft problem is tried once more under the same cap.
    CHECK(res->retried);
    CHECK(res->iterations <= 2);
    REQUIRE(res->plans[0].has_value());
    check_consistent(*res->plans[0], *r.states[0], setup.agents[0], setup.options);
    if (res->status == PlanStatus::fallback_iterate) CHECK(res->plan_violation <= kTol);
  }
}

TEST_CASE("after warm solves a cut-short solve falls back on the previous plan, not the brake") {
  RaceSetup setup = setup_of("oval", 2);
  const Track& track = *setup.track;
  const std::vector<Eigen::VectorXd> x = {car(track, 2.0, 0.35, 1.5), car(track, 1.0, -0.35, 1.5)};
  for (PlannerKind kind : kKinds) {
    const std::string name = to_string(kind);
    CAPTURE(name);
    for (bool by_deadline : {true, false}) {
      CAPTURE(by_deadline);
      auto planners = planners_of(kind, setup);
      const Loop loop = run_loop(planners, setup, x, 3);
      PlanRequest r =
          request_of({loop.final_states.begin(), loop.final_states.end()}, 3 * setup.options.dt);
      if (by_deadline) {
        r.deadline_ms = 0.001;
      } else {
        r.max_iterations = 1;
      }
      auto res = planners[0]->plan(r);
      REQUIRE(res.ok());
      CHECK(res->fallback);
      CHECK(res->reason ==
            (by_deadline ? FallbackReason::time_limit : FallbackReason::iteration_limit));
      CAPTURE(std::string(to_string(res->status)));
      CAPTURE(res->plan_violation);
      CHECK((res->status == PlanStatus::fallback_shifted ||
             res->status == PlanStatus::fallback_iterate));
      const Trajectory& plan = *res->plans[0];
      check_consistent(plan, *r.states[0], setup.agents[0], setup.options);
      CHECK(res->plan_violation <= kTol);
      if (res->status == PlanStatus::fallback_shifted) {
        // The previous plan's controls, one step on, re-simulated from the new snapshot.
        const Trajectory& prev = *loop.results.back()[0].plans[0];
        for (int t = 0; t + 1 < setup.options.horizon; ++t)
          CHECK(same_bits(plan.controls[t], prev.controls[t + 1]));
      }
    }
  }
}

// A request's deadline_ms was once only checked to be finite and >= 0; 1e13 ms then overflowed
// the steady_clock arithmetic and timed out at once. It is now held to the option's range.
TEST_CASE("a huge request deadline is a long budget, not an instant time limit") {
  RaceSetup setup = setup_of("oval", 2);
  const Track& track = *setup.track;
  for (PlannerKind kind : kKinds) {
    const std::string name = to_string(kind);
    CAPTURE(name);
    PlanRequest r = request_of({car(track, 2.0, 0.35, 1.0), car(track, 1.0, -0.35, 1.0)});
    r.deadline_ms = 1e13;  // ~317 years
    auto res = planner_of(kind, setup, 0)->plan(r);
    if (!res.ok()) {
      CHECK(res.error().field == "deadline_ms");
    } else {
      CHECK(res->status == PlanStatus::solved);
      CHECK(res->reason != FallbackReason::time_limit);
    }
  }
}

// ---------------------------------------------------------------------------------------------
// 6. The brake fallback

TEST_CASE("an agent beyond an edge gets a flagged plan that steers it back (soft margins)") {
  RaceSetup setup = setup_of("oval", 2);
  const Track& track = *setup.track;
  const double e = track.width_left(2.0) + 0.1;
  const PlanRequest r = request_of({car(track, 2.0, e, 1.0), car(track, -3.0, 0.0, 1.0)});
  for (PlannerKind kind : kKinds) {
    const std::string name = to_string(kind);
    CAPTURE(name);
    auto res = planner_of(kind, setup, 0)->plan(r);
    REQUIRE(res.ok());
    CHECK(res->status == PlanStatus::solved_relaxed);
    CHECK(res->fallback);
    CHECK(res->reason == FallbackReason::infeasible_start);
    const Trajectory& plan = *res->plans[0];
    check_consistent(plan, *r.states[0], setup.agents[0], setup.options);
    const TrackFrame end = track.project(plan.states.back()[0], plan.states.back()[1], 2.0);
    CHECK(end.e < e - 0.01);         // heading back onto the asphalt
    CHECK(res->plan_violation > 0);  // and honest about still being off it
  }
}

TEST_CASE("track_margin: plans keep it inside the edges; a snapshot within it is not off track") {
  // Two quadrotors on the oval, the ego 0.5 of the margin inside radius + margin from the left
  // edge: on the track (radius met) but inside the planners' margin. It is planned as a hard
  // problem (not the soft retry of a violating snapshot) and every planned position from t = 1
  // keeps radius + margin; without the margin the same plan may use the band.
  for (PlannerKind kind : kKinds) {
    const std::string name = to_string(kind);
    CAPTURE(name);
    RaceSetup setup = setup_of("oval", 2, ModelKind::quadrotor);
    setup.options.track_margin = 0.05;
    const Track& track = *setup.track;
    const double radius = setup.agents[0].limits.radius;
    const double e0 = track.width_left(2.0) - radius - 0.025;
    const PlanRequest r = request_of({quad(track, 2.0, e0), quad(track, -1.0, -0.3)});
    auto res = planner_of(kind, setup, 0)->plan(r);
    REQUIRE(res.ok());
    CHECK(res->status == PlanStatus::solved);
    const Trajectory& plan = *res->plans[0];
    double s = 2.0, closest = 1e9;
    for (size_t t = 1; t < plan.states.size(); ++t) {
      const TrackFrame f = track.project(plan.states[t][0], plan.states[t][1], s);
      s = f.s;
      closest = std::min({closest, f.w_left - f.e, f.w_right + f.e});
    }
    CHECK(closest >= radius + 0.05 - kTol);
    CHECK(res->plan_violation <= kTol);  // the solver's own tolerance (~1e-8), not the band
  }
  PlannerOptions bad;
  bad.track_margin = -0.01;
  const auto errors = bad.validate();
  REQUIRE(errors.size() == 1);
  CHECK(errors[0].field == "track_margin");
}

// The brake plan itself (the last resort when nothing else is usable).
TEST_CASE("the brake fallback decelerates at a_min down to v_min") {
  RaceSetup setup = setup_of("oval", 2);
  const Track& track = *setup.track;
  auto model = make_dynamics(ModelKind::dubins);
  for (double v_min : {0.0, 0.5}) {
    CAPTURE(v_min);
    AgentLimits lim = setup.agents[0].limits;
    lim.v_min = v_min;
    const Eigen::VectorXd x0 = car(track, 2.0, 0.3, 1.0);
    const Trajectory plan =
        detail::brake_plan(track, *model, lim, x0, 2.0, setup.options.horizon, setup.options.dt);
    AgentSpec spec = setup.agents[0];
    spec.limits = lim;
    check_consistent(plan, x0, spec, setup.options);
    for (size_t t = 0; t + 1 < plan.states.size(); ++t) {
      CAPTURE(t);
      const double v = plan.states[t][2], vn = plan.states[t + 1][2];
      CHECK(vn <= v);
      CHECK(vn >= lim.v_min - 1e-12);
      // Full braking while a whole step of it stays above v_min.
      if (v + lim.a_min * setup.options.dt >= lim.v_min) CHECK(plan.controls[t][0] == lim.a_min);
    }
    CHECK(near(plan.states.back()[2], lim.v_min, 1e-12));
  }
}

TEST_CASE("the brake fallback of a quadrotor hovers in place") {
  RaceSetup setup = setup_of("oval", 2, ModelKind::quadrotor);
  const Track& track = *setup.track;
  auto model = make_dynamics(ModelKind::quadrotor);
  const Eigen::VectorXd x0 = quad(track, 2.0, 0.2);
  const Trajectory plan = detail::brake_plan(track, *model, setup.agents[0].limits, x0, 2.0,
                                             setup.options.horizon, setup.options.dt);
  check_consistent(plan, x0, setup.agents[0], setup.options);
  for (const auto& u : plan.controls) CHECK(u.cwiseAbs().maxCoeff() == 0.0);
  for (const auto& x : plan.states) CHECK(same_bits(x, x0));
}

// ---------------------------------------------------------------------------------------------
// 7. Determinism

TEST_CASE("two fresh planners fed the same requests return bitwise-identical plans") {
  RaceSetup setup = setup_of("hairpin", 2);
  const Track& track = *setup.track;
  const std::vector<Eigen::VectorXd> x = {car(track, 4.0, 0.3, 1.5), car(track, 3.0, -0.3, 1.6)};
  for (PlannerKind kind : kKinds) {
    const std::string name = to_string(kind);
    CAPTURE(name);
    auto planners = planners_of(kind, setup);
    const Loop loop = run_loop(planners, setup, x, 10);
    for (int ego : {0, 1}) {
      CAPTURE(ego);
      auto fresh = planner_of(kind, setup, ego);
      for (size_t k = 0; k < loop.requests.size(); ++k) {
        CAPTURE(k);
        auto res = fresh->plan(loop.requests[k]);
        REQUIRE(res.ok());
        check_identical(*res, loop.results[k][ego]);
      }
    }
  }
}

// ---------------------------------------------------------------------------------------------
// 8. Quadrotors

TEST_CASE("quadrotors race planar: speed bound, zero vz and rates, constant altitude") {
  RaceSetup setup = setup_of("oval", 2, ModelKind::quadrotor);
  const Track& track = *setup.track;
  const std::vector<Eigen::VectorXd> x = {quad(track, 2.0, 0.35), quad(track, 1.0, -0.35)};
  for (PlannerKind kind : kKinds) {
    const std::string name = to_string(kind);
    CAPTURE(name);
    auto planners = planners_of(kind, setup);
    const Loop loop = run_loop(planners, setup, x, 8);
    double fastest = 0;
    for (size_t k = 0; k < loop.results.size(); ++k) {
      CAPTURE(k);
      for (int ego : {0, 1}) {
        CAPTURE(ego);
        const PlanResult& res = loop.results[k][ego];
        check_solved(res, setup, loop.requests[k], kind);
        for (const auto& plan : res.plans) {
          if (!plan) continue;
          for (const auto& u : plan->controls) {
            fastest = std::max(fastest, std::hypot(u[0], u[1]));
            CHECK(std::hypot(u[0], u[1]) <= setup.agents[ego].limits.v_max + kTol);
            for (int c = 2; c < 6; ++c) CHECK(u[c] == 0.0);
          }
          for (const auto& s : plan->states) {
            CHECK(s[2] == kGridAltitude);
            CHECK(s[3] == 0.0);
            CHECK(s[4] == 0.0);
          }
        }
      }
    }
    // They do race: close to the speed bound.
    CHECK(fastest > 0.9 * setup.agents[0].limits.v_max);
    for (const auto& s : loop.final_states) CHECK(s[2] == kGridAltitude);
  }
}

TEST_CASE("a mixed race: a Dubins car and a quadrotor in one problem") {
  RaceSetup setup = setup_of("oval", 2);
  setup.agents[1] = agent("q", ModelKind::quadrotor);
  const Track& track = *setup.track;
  const PlanRequest r = request_of({car(track, 2.0, 0.35, 1.5), quad(track, 1.2, -0.35)});
  for (PlannerKind kind : kKinds) {
    const std::string name = to_string(kind);
    CAPTURE(name);
    for (int ego : {0, 1}) {
      CAPTURE(ego);
      auto res = planner_of(kind, setup, ego)->plan(r);
      REQUIRE(res.ok());
      check_solved(*res, setup, r, kind);
    }
  }
}

// ---------------------------------------------------------------------------------------------
// 9. Progress on closed tracks

TEST_CASE("closed track: behind the start line progress is negative, lap -1, then continuous") {
  RaceSetup setup = setup_of("oval", 1);
  const Track& track = *setup.track;
  const double L = track.length();
  REQUIRE(track.closed());
  for (PlannerKind kind : kKinds) {
    const std::string name = to_string(kind);
    CAPTURE(name);
    auto planners = planners_of(kind, setup);
    // 0.5 m behind the line at 2 m/s: across it within a few steps.
    const Eigen::VectorXd x0 = car(track, track.start_s() - 0.5, 0.0, 2.0);
    const Loop loop = run_loop(planners, setup, {x0}, 12);
    const Progress first = *loop.results[0][0].progress[0];
    CHECK(near(first.s, track.start_s() - 0.5, 1e-4));
    CHECK(first.s < track.start_s());
    // planner.hpp: "completed laps since the start line"; the code: floor((s - start_s) / L).
    CHECK(first.lap == -1);
    double prev = first.s;
    bool crossed = false;
    for (size_t k = 0; k < loop.results.size(); ++k) {
      CAPTURE(k);
      const Progress p = *loop.results[k][0].progress[0];
      CHECK(p.lap == static_cast<int>(std::floor((p.s - track.start_s()) / L)));
      if (k > 0) {
        CHECK(p.s > prev);
        CHECK(p.s - prev < 0.5);  // at most v_max * dt = 0.25 m a step: no jump by L
      }
      if (p.s >= track.start_s()) {
        crossed = true;
        CHECK(p.lap == 0);
      }
      prev = p.s;
    }
    CHECK(crossed);
  }
}

TEST_CASE("closed track with the start line away from the seam: lap counts from start_s") {
  TrackSpec spec = builtin_track_spec("oval");
  spec.start_s = 10.0;
  auto built = Track::build(spec);
  REQUIRE(built.ok());
  RaceSetup setup;
  setup.track = std::make_shared<const Track>(std::move(built).value());
  setup.agents = {agent("a"), agent("b")};
  const Track& track = *setup.track;
  const double L = track.length();
  // One just behind the start line, one just after the seam (s = 0) but well behind the line.
  const PlanRequest r =
      request_of({car(track, track.start_s() - 0.3, 0.3, 1.0), car(track, 0.5, -0.3, 1.0)});
  for (PlannerKind kind : kKinds) {
    const std::string name = to_string(kind);
    CAPTURE(name);
    auto res = planner_of(kind, setup, 0)->plan(r);
    REQUIRE(res.ok());
    for (int i : {0, 1}) {
      CAPTURE(i);
      const Progress p = *res->progress[i];
      CHECK(p.s < track.start_s());
      CHECK(p.s > track.start_s() - L / 2);  // the representative within half a lap of the line
      CHECK(p.lap == static_cast<int>(std::floor((p.s - track.start_s()) / L)));
      CHECK(p.lap == -1);
    }
    CHECK(near(res->progress[0]->s, 9.7, 1e-4));
    CHECK(near(res->progress[1]->s, 0.5, 1e-4));
    CHECK(near(res->progress[0]->e, 0.3, 1e-4));
    CHECK(near(res->progress[1]->e, -0.3, 1e-4));
  }
}

TEST_CASE("open track: lap is always 0") {
  RaceSetup setup = setup_of("hairpin", 1);
  const Track& track = *setup.track;
  const PlanRequest r = request_of({car(track, track.start_s() - 1.0, 0.0, 1.0)});
  for (PlannerKind kind : kKinds) {
    auto res = planner_of(kind, setup, 0)->plan(r);
    REQUIRE(res.ok());
    CHECK(res->progress[0]->lap == 0);
    CHECK(near(res->progress[0]->s, track.start_s() - 1.0, 1e-4));
  }
}
