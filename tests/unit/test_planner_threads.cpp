// Planners on different threads at the same time give bit-identical answers to the same planners
// run alone (issue 14's real-time point, for the plan path with the ipm solver: no global or
// static mutable state between planners). Also built and run under ThreadSanitizer
// (scripts/test_tsan.sh). Ipopt is not used here: with solver = ipm no planner calls it.
#include <doctest/doctest.h>

#include <cstdint>
#include <cstring>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "rapid/sim/builtin_tracks.hpp"
#include "rapid/sim/simulator.hpp"
#include "rapid/solver/dynamics.hpp"
#include "rapid/solver/planner.hpp"

using namespace rapid::solver;

namespace {

struct Scenario {
  std::string track;
  ModelKind model;
  std::vector<PlannerKind> planners;  // one per agent, each agent its own ego
};

// Every bit of what the planners answered in a closed loop: per step and agent the status,
// reason, iterations, the solver's status (as its characters), every number of every returned
// plan and the certificate's gaps.
std::vector<std::uint64_t> run(const Scenario& sc, int steps) {
  std::vector<std::uint64_t> out;
  auto put = [&](double v) {
    std::uint64_t b;
    std::memcpy(&b, &v, sizeof b);
    out.push_back(b);
  };
  RaceSetup setup;
  auto track = rapid::sim::builtin_track(sc.track);
  if (!track) return {};
  setup.track = std::make_shared<const Track>(std::move(track).value());
  for (std::size_t i = 0; i < sc.planners.size(); ++i) {
    AgentSpec a;
    a.id = "a" + std::to_string(i);
    a.model = sc.model;
    a.limits = default_limits(sc.model);
    setup.agents.push_back(a);
  }
  setup.options.solver = SolverKind::ipm;
  std::vector<Eigen::VectorXd> x =
      rapid::sim::grid_states(*setup.track, setup.agents, rapid::sim::GridOptions{}, 1);
  std::vector<std::unique_ptr<Planner>> planners;
  for (std::size_t i = 0; i < sc.planners.size(); ++i) {
    auto p = make_planner(sc.planners[i], setup, static_cast<int>(i));
    if (!p) return {};
    planners.push_back(std::move(p).value());
  }
  const auto model = make_dynamics(sc.model);
  for (int k = 0; k < steps; ++k) {
    PlanRequest r;
    r.stamp = k * setup.options.dt;
    r.states.assign(x.begin(), x.end());
    std::vector<Eigen::VectorXd> next = x;
    for (std::size_t i = 0; i < planners.size(); ++i) {
      r.certify = sc.planners[i] == PlannerKind::rapid && k % 4 == 0;
      auto res = planners[i]->plan(r);
      if (!res || !res->plans[i]) return {};
      put(static_cast<double>(res->status));
      put(static_cast<double>(res->reason));
      put(res->iterations);
      for (char c : res->solver_status) put(c);
      for (const auto& plan : res->plans) {
        if (!plan) continue;
        for (const auto& s : plan->states)
          for (int c = 0; c < s.size(); ++c) put(s[c]);
        for (const auto& u : plan->controls)
          for (int c = 0; c < u.size(); ++c) put(u[c]);
      }
      if (res->certificate) {
        put(res->certificate->nash_gap_warm);
        put(res->certificate->nash_gap_cold);
      }
      const Eigen::VectorXd& u = res->plans[i]->controls.at(0);
      model->step(x[i].data(), u.data(), setup.options.dt, next[i].data());
    }
    x = next;
  }
  return out;
}

}  // namespace

TEST_CASE("planners on four threads at once answer bit for bit as alone") {
  const std::vector<Scenario> scenarios = {
      {"oval", ModelKind::dubins, {PlannerKind::rapid, PlannerKind::rapid, PlannerKind::rapid}},
      {"hairpin", ModelKind::dubins, {PlannerKind::rapid, PlannerKind::seibr}},
      {"hairpin", ModelKind::quadrotor, {PlannerKind::rapid, PlannerKind::reactive}},
      {"narrow", ModelKind::dubins,
       {PlannerKind::reactive, PlannerKind::seibr, PlannerKind::reactive}},
  };
  const int steps = 12;
  std::vector<std::vector<std::uint64_t>> alone;
  for (const auto& sc : scenarios) {
    alone.push_back(run(sc, steps));
    CAPTURE(sc.track);
    REQUIRE_FALSE(alone.back().empty());  // every plan() answered with a plan
  }
  // Each scenario on its own thread, all at once; then every thread running every scenario in
  // its own order, so that the same planner kinds solve on several threads at the same time.
  for (int round = 0; round < 2; ++round) {
    CAPTURE(round);
    std::vector<std::vector<std::vector<std::uint64_t>>> got(scenarios.size());
    std::vector<std::thread> threads;
    for (std::size_t t = 0; t < scenarios.size(); ++t) {
      threads.emplace_back([&, t] {
        if (round == 0) {
          got[t].push_back(run(scenarios[t], steps));
        } else {
          for (std::size_t j = 0; j < scenarios.size(); ++j)
            got[t].push_back(run(scenarios[(t + j) % scenarios.size()], steps));
        }
      });
    }
    for (auto& th : threads) th.join();
    for (std::size_t t = 0; t < scenarios.size(); ++t) {
      for (std::size_t j = 0; j < got[t].size(); ++j) {
        const std::size_t s = round == 0 ? t : (t + j) % scenarios.size();
        CAPTURE(t);
        CAPTURE(scenarios[s].track);
        CHECK(got[t][j].size() == alone[s].size());
        CHECK(got[t][j] == alone[s]);
      }
    }
  }
}
