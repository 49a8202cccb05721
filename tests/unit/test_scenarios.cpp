// Scripted interaction scenarios with asserted outcomes (docs/scenarios.md describes them).
//
// blocking: on the oval's first straight a slower RAPID ego (v_max 2.0 m/s) is 1.2 m ahead of a
//   faster reactive follower (v_max 2.5 m/s) on the other side of the track (ego e = +0.4 m,
//   follower e = -0.4 m). The ego's plan must move across toward the follower's line; with the
//   attraction switched off (alpha = 0) it must not (the control experiment).
// overtaking: a RAPID ego (v_max 2.5 m/s) starts 1.2 m behind a slower reactive agent
//   (v_max 1.5 m/s) on the oval; it must be ahead in arc length within 20 m of its own travel,
//   without a collision or an off-track step.
#include <doctest/doctest.h>

#include "rapid/sim/builtin_tracks.hpp"
#include "rapid/sim/simulator.hpp"
#include "rapid/solver/planner.hpp"
#include "support/scene.hpp"

using namespace rapid::solver;
using namespace rapid::sim;

namespace {

std::shared_ptr<const Track> oval() {
  return rapid::test::track_named("oval");
}
using rapid::test::car;

AgentSpec agent(const std::string& id, double v_max) {
  AgentSpec a;
  a.id = id;
  a.limits.v_max = v_max;
  return a;
}

// Lateral offsets of a planned trajectory.
std::vector<double> offsets(const Track& track, const Trajectory& traj, double s0) {
  std::vector<double> e;
  double s = s0;
  for (const auto& x : traj.states) {
    const TrackFrame f = track.project(x[0], x[1], s);
    s = f.s;
    e.push_back(f.e);
  }
  return e;
}

}  // namespace

TEST_CASE("blocking: a slower RAPID ego ahead moves across toward a faster follower's line") {
  auto track = oval();
  const double s_ego = track->start_s() + 5.0, s_fol = s_ego - 1.2;
  for (double alpha : {0.1, 0.0}) {
    CAPTURE(alpha);
    RaceSetup setup;
    setup.track = track;
    setup.agents = {agent("ego", 2.0), agent("follower", 2.5)};
    setup.options.alpha_active = alpha;
    auto planner = make_planner(PlannerKind::rapid, setup, 0);
    REQUIRE(planner.ok());
    PlanRequest r;
    r.states = {car(*track, s_ego, 0.4, 2.0), car(*track, s_fol, -0.4, 2.4)};
    auto res = planner.value()->plan(r);
    REQUIRE(res.ok());
    REQUIRE(res->status == PlanStatus::solved);
    CHECK(res->alpha == doctest::Approx(alpha));  // close enough for Algorithm 1's active branch
    const auto e = offsets(*track, *res->plans[0], s_ego);
    if (alpha > 0) {
      CHECK(e.back() < 0.4 - 0.1);  // at least 10 cm toward the follower within the horizon
      for (size_t t = 1; t < e.size(); ++t) CHECK(e[t] <= e[t - 1] + 1e-4);  // monotone
    } else {
      CHECK(std::abs(e.back() - 0.4) < 0.02);  // without the attraction it holds its line
    }
  }
}

TEST_CASE("blocking holds in closed loop: the ego's line converges toward the follower's") {
  auto track = oval();
  const double s_ego = track->start_s() + 5.0;
  std::vector<SimAgent> agents(2);
  agents[0].spec = agent("ego", 2.0);
  agents[0].planner = PlannerKind::rapid;
  agents[1].spec = agent("follower", 2.5);
  agents[1].planner = PlannerKind::reactive;
  SimOptions so;
  so.max_steps = 15;
  so.initial_states = std::vector<Eigen::VectorXd>{car(*track, s_ego, 0.4, 2.0),
                                                   car(*track, s_ego - 1.2, -0.4, 2.4)};
  auto sim = Simulator::create(track, agents, PlannerOptions{}, so);
  REQUIRE(sim.ok());
  const SimResult res = sim->run();
  CHECK(res.collisions.empty());
  double s = s_ego;
  double gap_start = 0.8, gap_end = 0;
  for (size_t k = 0; k < res.log.size(); ++k) {
    const auto& x = res.log[k].states;
    const TrackFrame fe = track->project(x[0][0], x[0][1], s);
    s = fe.s;
    const TrackFrame ff = track->locate(x[1][0], x[1][1]);
    gap_end = fe.e - ff.e;
  }
  MESSAGE("lateral gap ego - follower: start " << gap_start << " m, end " << gap_end << " m");
  CHECK(gap_end < gap_start - 0.3);
  CHECK(res.agents[0].fallbacks == 0);
}

TEST_CASE("overtaking: a faster RAPID ego behind a slower reactive agent passes it cleanly") {
  auto track = oval();
  const double s_opp = track->start_s() + 3.0;
  std::vector<SimAgent> agents(2);
  agents[0].spec = agent("ego", 2.5);
  agents[0].planner = PlannerKind::rapid;
  agents[1].spec = agent("slow", 1.5);
  agents[1].planner = PlannerKind::reactive;
  SimOptions so;
  so.max_steps = 100;
  so.initial_states = std::vector<Eigen::VectorXd>{car(*track, s_opp - 1.2, -0.2, 1.5),
                                                   car(*track, s_opp, 0.2, 1.5)};
  auto sim = Simulator::create(track, agents, PlannerOptions{}, so);
  REQUIRE(sim.ok());
  const SimResult res = sim->run();
  CHECK(res.collisions.empty());
  CHECK(res.agents[0].offtrack_steps == 0);
  CHECK(res.agents[1].offtrack_steps == 0);
  // First step at which the ego is ahead in arc length, and how far it had travelled by then.
  double se = s_opp - 1.2, so_ = s_opp;
  std::optional<double> passed_after;
  for (const auto& step : res.log) {
    se = track->project(step.states[0][0], step.states[0][1], se).s;
    so_ = track->project(step.states[1][0], step.states[1][1], so_).s;
    if (!passed_after && se > so_ + 0.3) passed_after = se - (s_opp - 1.2);
  }
  REQUIRE(passed_after.has_value());
  MESSAGE("ego ahead by 0.3 m after " << *passed_after << " m of travel");
  CHECK(*passed_after < 20.0);
}
