// The equilibrium certificate. On the benchmark scenarios (RAPID self-play from the grid on the
// oval with 2, 3 and 5 agents, and on the hairpin with 2), every converged joint plan must be a
// local generalized Nash equilibrium: no agent's best response, started at the joint plan, gains
// more than kNashGapTolerance, and each best response converges with a small KKT residual. The
// cold-start gap (a best response from scratch may find another local optimum: the collision set
// is not convex) is reported, not asserted. A negative control checks that the certificate does
// detect a plan that is not an equilibrium.
#include <doctest/doctest.h>

#include "certificate.hpp"
#include "ocp_tnlp.hpp"
#include "rapid/sim/builtin_tracks.hpp"
#include "rapid/sim/simulator.hpp"
#include "rapid/solver/planner.hpp"
#include "solve_runner.hpp"
#include "support/scene.hpp"

using namespace rapid::solver;
using namespace rapid::sim;

namespace {

using rapid::test::track_named;

struct Scenario {
  std::string track;
  int agents;
};

}  // namespace

TEST_CASE("converged joint plans of the benchmark scenarios are certified equilibria") {
  for (const Scenario sc :
       {Scenario{"oval", 2}, Scenario{"oval", 3}, Scenario{"oval", 5}, Scenario{"hairpin", 2}}) {
    CAPTURE(sc.track);
    CAPTURE(sc.agents);
    auto track = track_named(sc.track);
    RaceSetup setup;
    setup.track = track;
    for (int i = 0; i < sc.agents; ++i) {
      AgentSpec a;
      a.id = "a" + std::to_string(i);
      a.limits.v_max = 2.5 - 0.1 * (i % 2);
      setup.agents.push_back(a);
    }
    auto states = grid_states(*track, setup.agents, GridOptions{}, 1);
    auto planner = make_planner(PlannerKind::rapid, setup, 0);
    REQUIRE(planner.ok());
    auto model = make_dynamics(ModelKind::dubins);
    int certified = 0;
    for (int step = 0; step < 16; ++step) {
      PlanRequest r;
      r.stamp = step * setup.options.dt;
      r.certify = step % 5 == 0;
      for (const auto& x : states) r.states.emplace_back(x);
      auto res = planner.value()->plan(r);
      REQUIRE(res.ok());
      if (r.certify && res->status == PlanStatus::solved) {
        REQUIRE(res->certificate.has_value());
        const Certificate& c = *res->certificate;
        CHECK(c.agents.size() == static_cast<size_t>(sc.agents));
        for (const auto& br : c.agents) {
          CAPTURE(br.agent);
          CHECK(br.warm_converged);
          CHECK(br.warm_kkt < 1e-6);
          CHECK(br.warm_gain < kNashGapTolerance);
        }
        CHECK(c.nash_gap_warm < kNashGapTolerance);
        MESSAGE(sc.track << " N=" << sc.agents << " step " << step << ": warm gap "
                         << c.nash_gap_warm << ", cold gap " << c.nash_gap_cold << " (alpha "
                         << c.alpha << ")");
        ++certified;
      }
      for (int i = 0; i < sc.agents; ++i) {
        REQUIRE(res->plans[i].has_value());
        Eigen::VectorXd next(4);
        model->step(states[i].data(), res->plans[i]->controls[0].data(), setup.options.dt,
                    next.data());
        states[i] = next;
      }
    }
    CHECK(certified >= 2);
  }
}

TEST_CASE("per-pair attraction: the certificate checks the costs actually optimised") {
  // Three cars on the oval's straight: 0 and 1 side by side 0.35 m apart (above d_min, inside
  // d_min + safety_margin, so with attract_inside_margin = false that pair gets no attraction),
  // 2 ahead.
  auto track = track_named("oval");
  const double s0 = track->start_s() + 2.0;
  for (const bool attract : {true, false}) {
    {
      CAPTURE(attract);
      RaceSetup setup;
      setup.track = track;
      for (int i = 0; i < 3; ++i) {
        AgentSpec a;
        a.id = "a" + std::to_string(i);
        a.limits.v_max = 2.4 + 0.05 * i;
        setup.agents.push_back(a);
      }
      setup.options.alpha_active = 0.3;
      setup.options.safety_margin = 0.1;  // 0.35 m: inside 0.4 m, whose margin row can be met
      setup.options.attract_inside_margin = attract;
      auto planner = make_planner(PlannerKind::rapid, setup, 0);
      REQUIRE(planner.ok());
      PlanRequest r;
      r.certify = true;
      r.states = {rapid::test::car(*track, s0, 0.175, 2.0),
                  rapid::test::car(*track, s0, -0.175, 2.0),
                  rapid::test::car(*track, s0 + 1.0, 0.0, 2.0)};
      auto res = planner.value()->plan(r);
      REQUIRE(res.ok());
      REQUIRE(res->status == PlanStatus::solved);
      REQUIRE(res->certificate.has_value());
      const Certificate& c = *res->certificate;
      for (const auto& br : c.agents) {
        CAPTURE(br.agent);
        CHECK(br.warm_converged);
        CHECK(br.warm_gain < kNashGapTolerance);
      }
      CHECK(c.nash_gap_warm < kNashGapTolerance);
    }
  }
}

TEST_CASE("agent_cost weighs each other agent by its own weight") {
  using namespace rapid::solver::detail;
  auto track = track_named("oval");
  const double s = track->start_s() + 1.0;
  std::vector<std::vector<Eigen::Vector2d>> pos(3);
  for (int j = 0; j < 3; ++j) {
    for (int t = 0; t <= 2; ++t)
      pos[j].push_back(track->position(s + 0.2 * t) + 0.5 * j * track->normal(s + 0.2 * t));
  }
  const double progress = -track->project(pos[0][2].x(), pos[0][2].y(), s + 0.4).s;
  double d1 = 0, d2 = 0;  // sum over t = 0, 1 of squared distances to agents 1 and 2
  for (int t = 0; t < 2; ++t) {
    d1 += (pos[0][t] - pos[1][t]).squaredNorm();
    d2 += (pos[0][t] - pos[2][t]).squaredNorm();
  }
  CHECK(agent_cost(*track, 0, pos, std::vector<double>{9.0, 0.0, 0.2}, s + 0.4) ==
        doctest::Approx(progress + 0.2 * d2));
  CHECK(agent_cost(*track, 0, pos, 0.3, s + 0.4) == doctest::Approx(progress + 0.3 * (d1 + d2)));
}

TEST_CASE("the certificate detects a joint plan that is not an equilibrium") {
  using namespace rapid::solver::detail;
  auto track = track_named("oval");
  auto model = make_dynamics(ModelKind::dubins);
  OcpProblem p;
  p.T = 5;
  p.dt = 0.1;
  p.track = track.get();
  for (int i = 0; i < 2; ++i) {
    OcpAgent a;
    a.id = i;
    a.model = model.get();
    const double s = track->start_s() + 3.0 - 1.0 * i;
    const Eigen::Vector2d pos = track->position(s) + (i ? -0.3 : 0.3) * track->normal(s);
    a.x0 = Eigen::Vector4d(pos.x(), pos.y(), 2.0, track->heading(s));
    a.s_hint.assign(p.T + 1, s);
    for (int t = 0; t <= p.T; ++t) a.s_hint[t] = s + 0.2 * t;
    p.agents.push_back(a);
  }
  const double alpha = 0.1;
  for (int t = 1; t < p.T; ++t) p.pair_costs.push_back({0, {false, 1}, t, alpha});
  for (int t = 2; t <= p.T; ++t) p.collisions.push_back({0, {false, 1}, t, 0.35});
  // Either solver: the certificate's best responses run the planner's solver.
  for (SolverKind kind : {SolverKind::ipopt, SolverKind::ipm}) {
    CAPTURE(std::string(to_string(kind)));
    Ipopt::SmartPtr<OcpTnlp> tnlp = new OcpTnlp(p);
    OcpSolution start;
    start.T = p.T;
    for (const auto& a : p.agents) start.agents.push_back(cold_guess(*track, a, p.T, p.dt));
    tnlp->set_start(start);
    SolveRunner runner(kind);
    SolveSettings s;
    s.max_iterations = 200;
    s.tolerance = 1e-8;
    REQUIRE(runner.solve(tnlp, s).ok());
    const OcpSolution solution = tnlp->solution();
    const Certificate good = certify(p, solution, alpha, runner, CertifySettings{});
    CHECK(good.nash_gap_warm < kNashGapTolerance);
    for (const auto& a : good.agents) {
      CHECK(a.warm_converged);
      CHECK(a.cold_converged);
    }

    // Agent 0 brakes instead of racing: the others' part is unchanged, so agent 0 alone can gain.
    OcpSolution bad = solution;
    auto& part = bad.agents[0];
    for (int t = 0; t < p.T; ++t) {
      part.u[t][0] = -2.0;
      part.u[t][1] = 0.0;
      model->step(part.x[t].data(), part.u[t].data(), p.dt, part.x[t + 1].data());
    }
    bad.has_duals = false;
    const Certificate cert = certify(p, bad, alpha, runner, CertifySettings{});
    CHECK(cert.agents[0].warm_gain > 0.1);  // braking for 0.5 s loses more than 10 cm of progress
    CHECK(cert.nash_gap_warm > kNashGapTolerance);
    CHECK(cert.agents[1].warm_gain < 0.5);  // agent 1 only gains what the changed attraction gives
  }
}
