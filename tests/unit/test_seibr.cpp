// SE-IBR, the baseline (docs/seibr.md): its best responses satisfy their own constraints, the
// rounds converge on simple scenes, and the sensitivity term has the right sign: a faster
// follower pressing on the ego's tail makes the ego move toward it (blocking), and without the
// term (alpha_s = 0) it does not.
#include <doctest/doctest.h>

#include "rapid/sim/builtin_tracks.hpp"
#include "rapid/solver/planner.hpp"
#include "support/scene.hpp"

using namespace rapid::solver;
using namespace rapid::sim;

namespace {

std::shared_ptr<const Track> oval() {
  return rapid::test::track_named("oval");
}
using rapid::test::car;

RaceSetup two_cars(std::shared_ptr<const Track> track, double alpha_s) {
  RaceSetup setup;
  setup.track = std::move(track);
  AgentSpec ego, follower;
  ego.id = "ego";
  ego.limits.v_max = 2.0;
  follower.id = "follower";
  follower.limits.v_max = 2.5;
  setup.agents = {ego, follower};
  setup.options.seibr_alpha_s = alpha_s;
  setup.options.seibr_max_rounds = 10;
  // The scenarios below are laid out for a 0.1 m margin (the follower 0.45 m behind: just outside
  // d_min + margin, so its constraint becomes active in the plan, not in the snapshot).
  setup.options.safety_margin = 0.1;
  return setup;
}

double offset_at_end(const Track& track, const Trajectory& plan, double s0) {
  double s = s0;
  double e = 0;
  for (const auto& x : plan.states) {
    const TrackFrame f = track.project(x[0], x[1], s);
    s = f.s;
    e = f.e;
  }
  return e;
}

}  // namespace

TEST_CASE("SE-IBR best responses satisfy their own constraints and the rounds converge") {
  auto track = oval();
  const RaceSetup setup = two_cars(track, 1.0);
  auto planner = make_planner(PlannerKind::seibr, setup, 0);
  REQUIRE(planner.ok());
  PlanRequest r;
  r.states = {car(*track, 5.0, 0.1, 2.0), car(*track, 4.55, 0.0, 2.5)};
  auto res = planner.value()->plan(r);
  REQUIRE(res.ok());
  CHECK(res->status == PlanStatus::solved);
  CHECK(res->converged_rounds);
  CHECK(res->rounds < setup.options.seibr_max_rounds);
  REQUIRE(res->plans[0].has_value());
  REQUIRE(res->plans[1].has_value());  // the follower's own best response (the model of it)
  auto model = make_dynamics(ModelKind::dubins);
  for (int i = 0; i < 2; ++i) {
    const Trajectory& p = *res->plans[i];
    const AgentLimits& lim = setup.agents[i].limits;
    double s = i == 0 ? 5.0 : 4.55;
    for (int t = 0; t < setup.options.horizon; ++t) {
      Eigen::VectorXd next(4);
      model->step(p.states[t].data(), p.controls[t].data(), setup.options.dt, next.data());
      CHECK((next - p.states[t + 1]).norm() < 1e-6);
      CHECK(p.controls[t][0] >= lim.a_min - 1e-6);
      CHECK(p.controls[t][0] <= lim.a_max + 1e-6);
      CHECK(std::abs(p.controls[t][1]) <= lim.omega_max + 1e-6);
      CHECK(p.states[t + 1][2] <= lim.v_max + 1e-6);
      const TrackFrame f = track->project(p.states[t + 1][0], p.states[t + 1][1], s);
      s = f.s;
      if (t + 1 >= 2) {
        CHECK(f.w_left - f.e >= lim.radius - 1e-6);
        CHECK(f.w_right + f.e >= lim.radius - 1e-6);
      }
    }
  }
  // The ego's best response keeps d_min from the follower's plan (its half-planes are a
  // linearisation at the previous iterate, so a converged round leaves them consistent).
  for (int t = 2; t <= setup.options.horizon; ++t) {
    const Eigen::Vector2d a = res->plans[0]->states[t].head<2>();
    const Eigen::Vector2d b = res->plans[1]->states[t].head<2>();
    CHECK((a - b).norm() >= setup.options.d_min - 1e-3);
  }
}

TEST_CASE("the sensitivity term makes the ego press toward a follower on its tail") {
  auto track = oval();
  double with_term = 0, without = 0;
  for (double alpha_s : {1.0, 0.0}) {
    CAPTURE(alpha_s);
    auto planner = make_planner(PlannerKind::seibr, two_cars(track, alpha_s), 0);
    REQUIRE(planner.ok());
    PlanRequest r;
    // The follower 0.45 m behind, 0.1 m to the ego's right, 0.5 m/s faster: its collision
    // constraint with the ego is active in its own best response.
    r.states = {car(*track, 5.0, 0.1, 2.0), car(*track, 4.55, 0.0, 2.5)};
    auto res = planner.value()->plan(r);
    REQUIRE(res.ok());
    REQUIRE(res->status == PlanStatus::solved);
    const double e = offset_at_end(*track, *res->plans[0], 5.0);
    (alpha_s > 0 ? with_term : without) = e;
  }
  MESSAGE("ego's lateral offset at the horizon: " << with_term << " m with the term, " << without
                                                  << " m without");
  CHECK(std::abs(without - 0.1) < 0.02);  // without the term it holds its line
  CHECK(with_term < without - 0.05);      // with it, it moves across toward the follower
}

TEST_CASE("SE-IBR races a closed loop without errors and is deterministic") {
  auto track = oval();
  const RaceSetup setup = two_cars(track, 1.0);
  auto model = make_dynamics(ModelKind::dubins);
  std::vector<std::vector<Eigen::VectorXd>> runs;
  for (int run = 0; run < 2; ++run) {
    auto ego = make_planner(PlannerKind::seibr, setup, 0);
    auto opp = make_planner(PlannerKind::reactive, setup, 1);
    REQUIRE(ego.ok());
    REQUIRE(opp.ok());
    std::vector<Eigen::VectorXd> x = {car(*track, 3.0, 0.3, 1.5), car(*track, 2.0, -0.3, 1.5)};
    std::vector<Eigen::VectorXd> trace;
    for (int k = 0; k < 25; ++k) {
      PlanRequest r;
      r.stamp = k * setup.options.dt;
      r.states = {x[0], x[1]};
      auto a = ego.value()->plan(r);
      auto b = opp.value()->plan(r);
      REQUIRE(a.ok());
      REQUIRE(b.ok());
      for (int i = 0; i < 2; ++i) {
        const auto& plan = i == 0 ? a->plans[0] : b->plans[1];
        REQUIRE(plan.has_value());
        Eigen::VectorXd next(4);
        model->step(x[i].data(), plan->controls[0].data(), setup.options.dt, next.data());
        x[i] = next;
      }
      CHECK((x[0].head<2>() - x[1].head<2>()).norm() >= setup.options.d_min);
      trace.push_back(x[0]);
    }
    runs.push_back(trace);
  }
  for (size_t k = 0; k < runs[0].size(); ++k) CHECK(runs[0][k] == runs[1][k]);
}
