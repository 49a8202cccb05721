// RAPID's equilibrium selection (PlannerOptions::equilibrium, docs/equilibrium.md): the rule that
// picks the executed candidate (lowest J^ego among the kept, ties toward the warm start, then
// toward lower P, none kept -> today's plan), the hold-the-line start, and the planner that
// applies it: in a constructed duel it executes a candidate that is not the potential minimiser;
// in a seeded race it never executes a soft plan, leaves the warm start alone, is deterministic,
// and with one start plans exactly what the potential planner plans.
#include <doctest/doctest.h>

#include <algorithm>
#include <map>
#include <memory>
#include <optional>
#include <vector>

#include "equilibrium_selection.hpp"
#include "rapid/io/options_json.hpp"
#include "rapid/sim/builtin_tracks.hpp"
#include "rapid/sim/simulator.hpp"
#include "rapid/solver/dynamics.hpp"
#include "rapid/solver/planner.hpp"
#include "support/scene.hpp"

using namespace rapid::solver;
using namespace rapid::solver::detail;
using rapid::test::car;
using rapid::test::track_named;

namespace {

EquilibriumCandidate candidate(EquilibriumStart start, bool kept, double potential,
                               double ego_cost) {
  EquilibriumCandidate c;
  c.start = start;
  c.converged = kept;
  c.certified = kept;
  c.kept = kept;
  c.potential = potential;
  c.ego_cost = ego_cost;
  return c;
}

constexpr auto kWarm = EquilibriumStart::warm;
constexpr auto kHold = EquilibriumStart::hold_line;
constexpr auto kCold = EquilibriumStart::cold;

}  // namespace

TEST_CASE("the rule executes the kept candidate with the lowest J^ego, not the lowest P") {
  // Warm has the lowest P; hold_line is better for the ego by 0.2 m.
  const std::vector<EquilibriumCandidate> c = {candidate(kWarm, true, -5.0, -2.0),
                                               candidate(kHold, true, -4.9, -2.2),
                                               candidate(kCold, true, -4.95, -2.1)};
  CHECK(choose_candidate(c) == 1);
}

TEST_CASE("ties within 1e-3 of J^ego go to the warm start, then to lower P") {
  SUBCASE("warm within the tie band wins over a slightly better candidate") {
    const std::vector<EquilibriumCandidate> c = {candidate(kWarm, true, -4.0, -2.0),
                                                 candidate(kHold, true, -5.0, -2.0009)};
    CHECK(choose_candidate(c) == 0);
  }
  SUBCASE("just outside the band the better candidate wins") {
    const std::vector<EquilibriumCandidate> c = {candidate(kWarm, true, -4.0, -2.0),
                                                 candidate(kHold, true, -5.0, -2.0011)};
    CHECK(choose_candidate(c) == 1);
  }
  SUBCASE("without the warm start in the band: lower P") {
    const std::vector<EquilibriumCandidate> c = {candidate(kWarm, false, -9.0, -9.0),
                                                 candidate(kHold, true, -3.0, -2.0),
                                                 candidate(kCold, true, -4.0, -2.0005)};
    CHECK(choose_candidate(c) == 2);
  }
  SUBCASE("the band is measured from the best, not chained") {
    // hold_line is within 1e-3 of cold and warm within 1e-3 of hold_line, but not of cold.
    const std::vector<EquilibriumCandidate> c = {candidate(kWarm, true, -1.0, -2.0),
                                                 candidate(kHold, true, -3.0, -2.0008),
                                                 candidate(kCold, true, -2.0, -2.0016)};
    CHECK(choose_candidate(c) == 1);
  }
}

TEST_CASE("a candidate that is not kept is never executed; none kept gives -1") {
  // A soft or unconverged solve, or one that failed its certificate, is not kept however good.
  std::vector<EquilibriumCandidate> c = {candidate(kWarm, false, -9.0, -9.0),
                                         candidate(kHold, true, -1.0, -1.0)};
  CHECK(choose_candidate(c) == 1);
  c[1].kept = false;
  CHECK(choose_candidate(c) == -1);
  CHECK(choose_candidate({}) == -1);
}

namespace {

struct StepLog {
  PlanResult ego;
  std::vector<Eigen::VectorXd> states;
};

// Two Dubins cars with the model's default limits on `track`, planner options `o`.
RaceSetup two_cars(std::shared_ptr<const Track> track, const char* first, const char* second,
                   const PlannerOptions& o) {
  RaceSetup setup;
  setup.track = std::move(track);
  setup.options = o;
  for (const char* id : {first, second}) {
    AgentSpec a;
    a.id = id;
    a.limits = default_limits(ModelKind::dubins);
    setup.agents.push_back(a);
  }
  return setup;
}

// A seeded two-car race on the hairpin: the RAPID ego (options `o`) starts behind a reactive MPC
// opponent that is 0.1 m/s slower; both planners' first controls are applied each step.
std::vector<StepLog> race(const PlannerOptions& o, int steps) {
  auto track = track_named("hairpin");
  RaceSetup setup = two_cars(track, "front", "ego", o);
  setup.agents[0].limits.v_max = 2.4;
  setup.agents[1].limits.v_max = 2.5;
  auto ego = make_planner(PlannerKind::rapid, setup, 1);
  auto front = make_planner(PlannerKind::reactive, setup, 0);
  REQUIRE(ego.ok());
  REQUIRE(front.ok());
  std::vector<Eigen::VectorXd> x = {car(*track, track->start_s() + 1.3, 0.3, 1.0),
                                    car(*track, track->start_s() + 0.1, -0.2, 1.0)};
  auto model = make_dynamics(ModelKind::dubins);
  std::vector<StepLog> out;
  for (int k = 0; k < steps; ++k) {
    PlanRequest r;
    r.stamp = k * o.dt;
    for (const auto& s : x) r.states.emplace_back(s);
    auto re = ego.value()->plan(r);
    auto rf = front.value()->plan(r);
    REQUIRE(re.ok());
    REQUIRE(rf.ok());
    out.push_back({*re, x});
    std::vector<Eigen::VectorXd> next = x;
    model->step(x[0].data(), rf->plans[0]->controls[0].data(), o.dt, next[0].data());
    model->step(x[1].data(), re->plans[1]->controls[0].data(), o.dt, next[1].data());
    x = next;
  }
  return out;
}

PlannerOptions ego_best(int starts) {
  PlannerOptions o;
  o.equilibrium = EquilibriumSelection::ego_best;
  o.equilibrium_starts = starts;
  return o;
}

}  // namespace

TEST_CASE("a constructed duel: the hold-the-line candidate is better for the ego, not for P") {
  // The ego (2.4 m/s cap) 0.55 m ahead of a faster opponent on its line, on the hairpin's first
  // straight; no warm start yet, so the warm start is the cold guess. Holding the line is an
  // equilibrium with a higher potential but a lower J^ego than the one P's solve finds.
  auto track = track_named("hairpin");
  RaceSetup setup = two_cars(track, "ego", "opp", ego_best(3));
  setup.agents[0].limits.v_max = 2.4;
  PlanRequest r;
  r.states = {car(*track, 10.1, 0.0, 2.3), car(*track, 10.1 - 0.55, 0.0, 2.5)};
  auto planner = make_planner(PlannerKind::rapid, setup, 0);
  auto res = planner.value()->plan(r);
  REQUIRE(res.ok());
  REQUIRE(res->equilibrium.has_value());
  const EquilibriumChoice& e = *res->equilibrium;
  REQUIRE(e.candidates.size() == 3);
  const EquilibriumCandidate& warm = e.candidates[0];
  const EquilibriumCandidate& hold = e.candidates[1];
  REQUIRE(warm.start == EquilibriumStart::warm);
  REQUIRE(hold.start == EquilibriumStart::hold_line);
  REQUIRE(warm.kept);
  REQUIRE(hold.kept);
  MESSAGE("warm: P " << warm.potential << ", J^ego " << warm.ego_cost << "; hold_line: P "
                     << hold.potential << ", J^ego " << hold.ego_cost);
  CHECK(hold.potential > warm.potential + 1e-6);                // not the potential minimiser ...
  CHECK(hold.ego_cost < warm.ego_cost - kEgoCostTieTolerance);  // ... but better for the ego
  CHECK(e.chosen == EquilibriumStart::hold_line);
  CHECK(e.kept == 3);
  CHECK(res->status == PlanStatus::solved);
  CHECK(e.ms > 0);

  // The potential planner executes the warm start's plan; ego_best a different one.
  RaceSetup paper = setup;
  paper.options = PlannerOptions{};
  auto potential = make_planner(PlannerKind::rapid, paper, 0);
  auto rp = potential.value()->plan(r);
  REQUIRE(rp.ok());
  CHECK_FALSE(rp->equilibrium.has_value());
  double diff = 0;
  for (int t = 0; t <= setup.options.horizon; ++t)
    diff = std::max(diff, (rp->plans[0]->states[t] - res->plans[0]->states[t]).norm());
  CHECK(diff > 1e-3);
}

TEST_CASE("in a closed-loop race every executed candidate is kept and best for the ego") {
  const std::vector<StepLog> log = race(ego_best(3), 40);
  int kept_total = 0;
  for (size_t k = 0; k < log.size(); ++k) {
    CAPTURE(k);
    const PlanResult& r = log[k].ego;
    REQUIRE(r.equilibrium.has_value());
    const EquilibriumChoice& e = *r.equilibrium;
    kept_total += e.kept;
    const int chosen = choose_candidate(e.candidates);
    if (chosen < 0) {
      CHECK(e.chosen == EquilibriumStart::none);
      continue;
    }
    const EquilibriumCandidate& c = e.candidates[chosen];
    CHECK(e.chosen == c.start);
    CHECK(c.kept);
    CHECK(c.converged);
    CHECK(c.nash_gap_warm <= kNashGapTolerance);
    CHECK(r.status == PlanStatus::solved);  // a soft plan is never a candidate
    for (const auto& d : e.candidates) {
      if (d.kept) CHECK(c.ego_cost <= d.ego_cost + kEgoCostTieTolerance);
    }
  }
  MESSAGE(kept_total << " candidates kept over " << log.size() << " steps");
  CHECK(kept_total > static_cast<int>(log.size()));
}

TEST_CASE("the other starts' solves leave the warm start alone") {
  // While ego_best keeps executing the warm candidate, its plans are bit for bit those of one
  // start: the hold-the-line and cold solves (and the certificates) change nothing of the next
  // step's warm start.
  const std::vector<StepLog> three = race(ego_best(3), 40);
  const std::vector<StepLog> one = race(ego_best(1), 40);
  int compared = 0;
  for (size_t k = 0; k < three.size(); ++k) {
    CAPTURE(k);
    if (three[k].ego.equilibrium->chosen != EquilibriumStart::warm) break;
    CHECK(three[k].states == one[k].states);
    CHECK(three[k].ego.plans[1]->controls == one[k].ego.plans[1]->controls);
    CHECK(three[k].ego.plans[0]->controls == one[k].ego.plans[0]->controls);
    ++compared;
  }
  MESSAGE(compared << " steps compared");
  CHECK(compared >= 20);
}

TEST_CASE("one start plans exactly what the potential planner plans") {
  PlannerOptions potential;
  const std::vector<StepLog> a = race(potential, 25);
  const std::vector<StepLog> b = race(ego_best(1), 25);
  REQUIRE(a.size() == b.size());
  for (size_t k = 0; k < a.size(); ++k) {
    CAPTURE(k);
    CHECK_FALSE(a[k].ego.equilibrium.has_value());
    REQUIRE(b[k].ego.equilibrium.has_value());
    CHECK(b[k].ego.equilibrium->candidates.size() == 1);
    CHECK(a[k].states == b[k].states);
    CHECK(a[k].ego.plans[1]->controls == b[k].ego.plans[1]->controls);
  }
}

TEST_CASE("the selection is deterministic") {
  const std::vector<StepLog> a = race(ego_best(3), 25);
  const std::vector<StepLog> b = race(ego_best(3), 25);
  for (size_t k = 0; k < a.size(); ++k) {
    CAPTURE(k);
    CHECK(a[k].states == b[k].states);
    CHECK(a[k].ego.equilibrium->chosen == b[k].ego.equilibrium->chosen);
    CHECK(a[k].ego.plans[1]->controls == b[k].ego.plans[1]->controls);
    REQUIRE(a[k].ego.equilibrium->candidates.size() == b[k].ego.equilibrium->candidates.size());
    for (size_t i = 0; i < a[k].ego.equilibrium->candidates.size(); ++i) {
      CHECK(a[k].ego.equilibrium->candidates[i].ego_cost ==
            b[k].ego.equilibrium->candidates[i].ego_cost);
    }
  }
}

TEST_CASE("an overlapping snapshot has no candidate: today's soft plan, chosen none") {
  auto track = track_named("oval");
  RaceSetup setup = two_cars(track, "a", "b", ego_best(3));
  RaceSetup potential = setup;
  potential.options = PlannerOptions{};
  PlanRequest r;
  r.states = {car(*track, 2.0, 0.0, 1.0), car(*track, 2.1, 0.0, 1.0)};  // 0.1 m < d_min
  auto p = make_planner(PlannerKind::rapid, setup, 0);
  auto q = make_planner(PlannerKind::rapid, potential, 0);
  auto rp = p.value()->plan(r);
  auto rq = q.value()->plan(r);
  REQUIRE(rp.ok());
  REQUIRE(rq.ok());
  CHECK(rp->status != PlanStatus::solved);
  REQUIRE(rp->equilibrium.has_value());
  CHECK(rp->equilibrium->chosen == EquilibriumStart::none);
  CHECK(rp->equilibrium->kept == 0);
  CHECK(rp->equilibrium->candidates.empty());
  CHECK(rp->status == rq->status);
  CHECK(rp->plans[0]->controls == rq->plans[0]->controls);
}

namespace {

// Two Dubins cars on the oval: the ego at (s0, e_ego), the opponent at (s0 + ds, e_opp).
OcpProblem duel(const Track& track, const Dynamics& model, double s0, double e_ego, double ds,
                double e_opp) {
  OcpProblem p;
  p.T = 5;
  p.dt = 0.1;
  p.track = &track;
  for (auto [s, e] : {std::pair{s0, e_ego}, std::pair{s0 + ds, e_opp}}) {
    OcpAgent a;
    a.id = static_cast<int>(p.agents.size());
    a.model = &model;
    a.limits = default_limits(ModelKind::dubins);
    a.x0 = car(track, s, e, 2.0);
    a.s_hint.assign(p.T + 1, s);
    p.agents.push_back(a);
  }
  return p;
}

}  // namespace

TEST_CASE("hold_line_start: the ego covers the line of an opponent behind, keeps its own else") {
  auto track = track_named("oval");
  auto model = make_dynamics(ModelKind::dubins);
  const double s0 = 3.0, gap = 0.5;
  SUBCASE("opponent behind: the ego takes its line, the opponent waits behind at the gap") {
    const OcpProblem p = duel(*track, *model, s0, 0.2, -0.8, -0.1);
    const OcpSolution start = hold_line_start(p, 0, gap, 3.0);
    REQUIRE(start.agents.size() == 2);
    double s = s0;
    for (int t = 1; t <= p.T; ++t) {
      CAPTURE(t);
      const auto& xe = start.agents[0].x[t];
      const auto& xo = start.agents[1].x[t];
      const TrackFrame fe = track->project(xe[0], xe[1], s);
      s = fe.s;
      CHECK(fe.e == doctest::Approx(-0.1).epsilon(1e-6));
      CHECK(xe[3] == doctest::Approx(track->heading(fe.s)).epsilon(1e-9));
      const TrackFrame fo = track->project(xo[0], xo[1], s - gap);
      CHECK(fo.e == doctest::Approx(-0.1).epsilon(1e-6));
      CHECK(fo.s == doctest::Approx(fe.s - gap).epsilon(1e-6));
    }
  }
  SUBCASE("opponent ahead: the ego keeps its line, the opponent beside it on its own side") {
    const OcpProblem p = duel(*track, *model, s0, 0.2, 0.4, -0.1);
    const OcpSolution start = hold_line_start(p, 0, gap, 3.0);
    double s = s0;
    for (int t = 1; t <= p.T; ++t) {
      CAPTURE(t);
      const auto& xe = start.agents[0].x[t];
      const auto& xo = start.agents[1].x[t];
      const TrackFrame fe = track->project(xe[0], xe[1], s);
      s = fe.s;
      CHECK(fe.e == doctest::Approx(0.2).epsilon(1e-6));
      const TrackFrame fo = track->project(xo[0], xo[1], s);
      CHECK(fo.s == doctest::Approx(fe.s).epsilon(1e-6));
      CHECK(fo.e == doctest::Approx(0.2 - gap).epsilon(1e-6));
    }
  }
  SUBCASE("an opponent out of reach keeps its cold guess") {
    const OcpProblem p = duel(*track, *model, s0, 0.2, -5.0, -0.1);
    const OcpSolution start = hold_line_start(p, 0, gap, 3.0);
    const OcpSolution cold = cold_start(p);
    for (int t = 0; t <= p.T; ++t) CHECK(start.agents[1].x[t] == cold.agents[1].x[t]);
    const TrackFrame fe = track->project(start.agents[0].x[3][0], start.agents[0].x[3][1], s0);
    CHECK(fe.e == doctest::Approx(0.2).epsilon(1e-6));
  }
}

namespace {

// A RAPID planner whose selection report is scripted (the plans are the real planner's): what the
// simulator counts from PlanResult::equilibrium.
class ScriptedChoice final : public Planner {
 public:
  ScriptedChoice(std::unique_ptr<Planner> inner, std::vector<EquilibriumStart> script)
      : inner_(std::move(inner)), script_(std::move(script)) {}
  PlannerKind kind() const override { return inner_->kind(); }
  int ego() const override { return inner_->ego(); }
  void reset() override {
    inner_->reset();
    k_ = 0;
  }
  Result<PlanResult> plan(const PlanRequest& request) override {
    auto r = inner_->plan(request);
    if (r.ok() && k_ < script_.size()) {
      EquilibriumChoice c;
      c.chosen = script_[k_++];
      c.ms = 1.0;
      r.value().equilibrium = c;
    }
    return r;
  }

 private:
  std::unique_ptr<Planner> inner_;
  std::vector<EquilibriumStart> script_;
  size_t k_ = 0;
};

}  // namespace

TEST_CASE("the simulator counts executed starts and switches between them step to step") {
  auto track = track_named("oval");
  std::vector<rapid::sim::SimAgent> agents(2);
  for (int i = 0; i < 2; ++i) {
    agents[i].spec.id = "a" + std::to_string(i);
    agents[i].spec.limits = default_limits(ModelKind::dubins);
  }
  const std::vector<EquilibriumStart> script = {kWarm, kWarm, kHold, kHold, EquilibriumStart::none,
                                                kWarm, kCold, kWarm};
  rapid::sim::SimOptions sim;
  sim.max_steps = 12;  // the script covers the first 8 plans; later ones report no selection
  rapid::sim::PlannerFactory factory = [&](PlannerKind kind, const RaceSetup& setup,
                                           int ego) -> Result<std::unique_ptr<Planner>> {
    auto inner = make_planner(kind, setup, ego);
    if (!inner.ok()) return inner.error();
    if (ego == 1) return std::unique_ptr<Planner>(std::move(inner).value());
    return std::unique_ptr<Planner>(
        std::make_unique<ScriptedChoice>(std::move(inner).value(), script));
  };
  auto simulator =
      rapid::sim::Simulator::create(track, agents, PlannerOptions{}, sim, std::move(factory));
  REQUIRE(simulator.ok());
  const rapid::sim::SimResult result = simulator.value().run();
  REQUIRE(result.steps == 12);
  const auto& a = result.agents[0];
  CHECK(a.selections == 8);
  CHECK(a.chosen_starts[static_cast<int>(EquilibriumStart::none)] == 1);
  CHECK(a.chosen_starts[static_cast<int>(kWarm)] == 4);
  CHECK(a.chosen_starts[static_cast<int>(kHold)] == 2);
  CHECK(a.chosen_starts[static_cast<int>(kCold)] == 1);
  // warm warm | hold hold | none | warm | cold | warm: 5 switches.
  CHECK(a.selection_switches == 5);
  CHECK(a.selection_ms_samples.size() == 8);
  CHECK(result.agents[1].selections == 0);
  REQUIRE(result.log.size() == 13);
  CHECK(result.log[2].equilibrium[0] == kHold);
  CHECK_FALSE(result.log[9].equilibrium[0].has_value());
  CHECK_FALSE(result.log[2].equilibrium[1].has_value());
}

TEST_CASE("equilibrium options: validated, and read and written by the one field table") {
  PlannerOptions o;
  o.equilibrium_starts = 0;
  auto errors = o.validate();
  REQUIRE(errors.size() == 1);
  CHECK(errors[0].field == "equilibrium_starts");
  o.equilibrium_starts = 4;
  CHECK(o.validate().size() == 1);
  o.equilibrium_starts = 3;
  o.equilibrium = EquilibriumSelection::ego_best;
  CHECK(o.validate().empty());

  const nlohmann::json j = rapid::io::planner_options_json(o);
  CHECK(j.at("equilibrium") == "ego_best");
  CHECK(j.at("equilibrium_starts") == 3);
  PlannerOptions back;
  CHECK_FALSE(rapid::io::read_planner_options(j, "planner", &back).has_value());
  CHECK(back.equilibrium == EquilibriumSelection::ego_best);
  CHECK(back.equilibrium_starts == 3);

  auto bad =
      rapid::io::read_planner_options(nlohmann::json{{"equilibrium", "nash"}}, "planner", &back);
  REQUIRE(bad.has_value());
  CHECK(bad->field == "planner.equilibrium");
  CHECK(bad->message.find("potential, ego_best") != std::string::npos);
}
