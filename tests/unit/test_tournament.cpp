// Tournaments (sim/tournament.hpp): start sampling, determinism, race subsets, races on threads
// and the choice of threads or processes, the blame rule, the JSON mapping and the CLI. Short
// races (few starts, small max_steps, or a handful of whole ones with ipm) keep the file fast.
#include "rapid/sim/tournament.hpp"

#include <doctest/doctest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "rapid/io/tournament_json.hpp"
#include "rapid/sim/builtin_tracks.hpp"
#include "support/run_cli.hpp"

namespace fs = std::filesystem;
using nlohmann::json;
using namespace rapid::solver;
using namespace rapid::sim;

namespace {

std::shared_ptr<const Track> track_named(const std::string& name) {
  auto t = builtin_track(name);
  REQUIRE(t.ok());
  return std::make_shared<const Track>(std::move(t).value());
}

TournamentOptions short_options(PlannerKind ego, PlannerKind opponent, int starts) {
  TournamentOptions o;
  o.ego = ego;
  o.opponent = opponent;
  o.starts = starts;
  o.seed = 7;
  o.max_steps = 40;
  return o;
}

// Everything but solve times.
void check_same_records(const RaceRecord& a, const RaceRecord& b) {
  CHECK(a.race == b.race);
  CHECK(a.seed == b.seed);
  CHECK(a.ego == b.ego);
  CHECK(a.planners == b.planners);
  CHECK(a.v_max == b.v_max);
  REQUIRE(a.initial_states.size() == b.initial_states.size());
  for (std::size_t i = 0; i < a.initial_states.size(); ++i) {
    CHECK(a.initial_states[i] == b.initial_states[i]);
  }
  CHECK(a.initial_s == b.initial_s);
  CHECK(a.winner == b.winner);
  CHECK(a.order == b.order);
  CHECK(a.finish_time == b.finish_time);
  CHECK(a.fallbacks == b.fallbacks);
  CHECK(a.failed_plans == b.failed_plans);
  CHECK(a.offtrack_steps == b.offtrack_steps);
  CHECK(a.clamped_controls == b.clamped_controls);
  CHECK(a.steps == b.steps);
  CHECK(a.stalled == b.stalled);
  REQUIRE(a.collisions.size() == b.collisions.size());
  for (std::size_t k = 0; k < a.collisions.size(); ++k) {
    CHECK(a.collisions[k].step == b.collisions[k].step);
    CHECK(a.collisions[k].distance == b.collisions[k].distance);
    CHECK(a.collisions[k].caused_by == b.collisions[k].caused_by);
  }
  for (std::size_t i = 0; i < a.solve_ms.size(); ++i) {
    CHECK(a.solve_ms[i].size() == b.solve_ms[i].size());  // same number of plans
  }
}

double arc_of(const Track& track, const Eigen::VectorXd& x) {
  return track.locate(x(0), x(1)).s;
}

}  // namespace

TEST_CASE("sampling: distances in [1.0, 1.5] m, on the track, the leader ahead in arc length") {
  for (const char* name : {"hairpin", "narrow", "oval", "lab", "lab_narrow"}) {
    const auto track = track_named(name);
    for (int agents : {2, 3}) {
      CAPTURE(name);
      CAPTURE(agents);
      for (int race = 0; race < 40; ++race) {
        std::mt19937_64 rng(race_seed(7, race));
        StartSampling sampling;
        auto starts = sample_starts(*track, ModelKind::dubins, agents, 0.15, sampling, rng);
        REQUIRE(starts.ok());
        REQUIRE(starts->size() == static_cast<std::size_t>(agents));
        std::vector<double> s;
        for (const auto& x : *starts) {
          REQUIRE(x.size() == 4);
          CHECK(x(2) == doctest::Approx(sampling.speed));
          const TrackFrame f = track->locate(x(0), x(1));
          // On the track with the body and the margin inside both edges.
          CHECK(f.e <= f.w_left - 0.15 - sampling.lateral_margin + 1e-6);
          CHECK(f.e >= -(f.w_right - 0.15 - sampling.lateral_margin) - 1e-6);
          CHECK(std::abs(std::remainder(x(3) - track->heading(f.s), 2 * M_PI)) < 1e-6);
          double arc = f.s;
          if (track->closed() && arc > 0.5 * track->length()) arc -= track->length();
          s.push_back(arc);
        }
        const double lead = s[0] - track->start_s();
        CHECK(lead >= sampling.leader_s_min - 1e-6);
        CHECK(lead <= sampling.leader_s_max + 1e-6);
        for (int k = 1; k < agents; ++k) {
          CHECK(s[k] < s[k - 1]);  // behind the slot ahead
          const double d = ((*starts)[k].head<2>() - (*starts)[k - 1].head<2>()).norm();
          CHECK(d >= 1.0 - 1e-9);
          CHECK(d <= 1.5 + 1e-9);
        }
        if (agents == 3) {
          CHECK(((*starts)[2].head<2>() - (*starts)[0].head<2>()).norm() >= 1.0 - 1e-9);
        }
      }
    }
  }
}

TEST_CASE("sampling: a race's starts depend on (seed, race) only; a too narrow track is an Error") {
  const auto track = track_named("hairpin");
  std::mt19937_64 a(race_seed(7, 3)), b(race_seed(7, 3)), c(race_seed(7, 4));
  const auto sa = sample_starts(*track, ModelKind::quadrotor, 2, 0.15, {}, a);
  const auto sb = sample_starts(*track, ModelKind::quadrotor, 2, 0.15, {}, b);
  const auto sc = sample_starts(*track, ModelKind::quadrotor, 2, 0.15, {}, c);
  REQUIRE((sa.ok() && sb.ok() && sc.ok()));
  CHECK((*sa)[0] == (*sb)[0]);
  CHECK((*sa)[1] == (*sb)[1]);
  CHECK((*sa)[0] != (*sc)[0]);
  CHECK((*sa)[0].size() == 6);
  CHECK((*sa)[0](2) == kGridAltitude);
  CHECK(race_seed(7, 0) != race_seed(8, 0));

  StartSampling wide;
  wide.lateral_margin = 0.9;  // nothing of the 1 m half-width is left
  wide.max_draws = 20;
  std::mt19937_64 rng(1);
  CHECK_FALSE(sample_starts(*track, ModelKind::dubins, 2, 0.15, wide, rng).ok());
}

TEST_CASE("races: the ego is ahead in exactly half of them; speeds go by starting position") {
  const auto track = track_named("hairpin");
  TournamentOptions o = short_options(PlannerKind::reactive, PlannerKind::reactive, 4);
  o.max_steps = 5;
  auto t = run_tournament(track, o);
  REQUIRE(t.ok());
  REQUIRE(t->races.size() == 4);
  CHECK(t->defend_chances == 2);
  CHECK(t->overtake_chances == 2);
  CHECK(t->options.v_max_by_position == std::vector<double>{2.4, 2.5});
  for (const RaceRecord& r : t->races) {
    CHECK(r.ego == r.race % 2);  // even races: ego ahead
    CHECK(r.v_max == std::vector<double>{2.4, 2.5});
    CHECK(r.initial_s[0] > r.initial_s[1]);  // agent 0 leads
    CHECK(arc_of(*track, r.initial_states[0]) > arc_of(*track, r.initial_states[1]));
    CHECK(r.planners.size() == 2);
  }
  CHECK(default_speeds(ModelKind::quadrotor, 2) == std::vector<double>{1.5, 1.8});
  CHECK(default_speeds(ModelKind::dubins, 3) == std::vector<double>{1.5, 1.65, 1.8});
}

TEST_CASE("determinism: same seed, same races; any subset of races gives the same records") {
  const auto track = track_named("hairpin");
  const TournamentOptions o = short_options(PlannerKind::rapid, PlannerKind::reactive, 4);
  auto first = run_tournament(track, o);
  auto second = run_tournament(track, o);
  REQUIRE((first.ok() && second.ok()));
  REQUIRE(first->races.size() == 4);
  for (int k = 0; k < 4; ++k) check_same_records(first->races[k], second->races[k]);
  CHECK(first->ego_wins == second->ego_wins);
  CHECK(first->collisions == second->collisions);

  // What --jobs 2 does: races {0, 2} and {1, 3} apart, merged.
  auto even = run_races(track, o, {0, 2});
  auto odd = run_races(track, o, {3, 1});
  REQUIRE((even.ok() && odd.ok()));
  check_same_records((*even)[0], first->races[0]);
  check_same_records((*even)[1], first->races[2]);
  check_same_records((*odd)[0], first->races[3]);
  check_same_records((*odd)[1], first->races[1]);
  // Records survive the worker processes' JSON round trip bitwise.
  auto parsed = rapid::io::parse_race_records(rapid::io::race_records_json(first->races));
  REQUIRE(parsed.ok());
  REQUIRE(parsed->size() == 4);
  for (int k = 0; k < 4; ++k) {
    check_same_records((*parsed)[k], first->races[k]);
    CHECK((*parsed)[k].solve_ms == first->races[k].solve_ms);
  }
  CHECK_FALSE(rapid::io::parse_race_records("[{\"race\": 1}]").ok());
}

namespace {
// The tournament's JSON without what may differ between runs: solve times and the machine block.
json records_json(const Track& track, const TournamentResult& t) {
  rapid::io::TournamentJsonOptions j;
  j.include_machine = false;
  json d = json::parse(rapid::io::tournament_json(track, t, j));
  d.erase("solve_ms");
  for (json& r : d["races"]) r.erase("solve_ms");
  return d;
}
}  // namespace

TEST_CASE("threads: races on 3 threads give the records of one thread, merged by race index") {
  // Whole races (no max_steps), so agents finish and overtake; no safety margin, so they collide
  // (events with their culprits); SE-IBR's rounds of best responses and three-agent races.
  struct Case {
    const char* track;
    PlannerKind ego, opponent;
    int agents;
  };
  int shared = 0;  // over both cases: which one has a collision without a culprit moves with
                   // the solver's rounding (hairpin had some until the W^T W Riccati update)
  for (const Case& c : {Case{"hairpin", PlannerKind::rapid, PlannerKind::seibr, 2},
                        Case{"narrow", PlannerKind::rapid, PlannerKind::reactive, 3}}) {
    CAPTURE(c.track);
    const auto track = track_named(c.track);
    TournamentOptions o = short_options(c.ego, c.opponent, 6);
    o.agents = c.agents;
    o.max_steps.reset();
    o.planner.safety_margin = 0;
    REQUIRE(runs_on_threads(o));
    auto one = run_tournament(track, o, {}, 1);
    std::vector<int> seen;
    auto three = run_tournament(
        track, o, [&](int done, int total) { seen.push_back(done * 100 + total); }, 3);
    REQUIRE((one.ok() && three.ok()));
    REQUIRE(three->races.size() == 6);
    for (int k = 0; k < 6; ++k) {
      CAPTURE(k);
      CHECK(three->races[k].race == k);
      check_same_records(three->races[k], one->races[k]);
    }
    CHECK(records_json(*track, *three) == records_json(*track, *one));
    // Progress calls one at a time, done counting up to the total.
    CHECK(seen == std::vector<int>{106, 206, 306, 406, 506, 606});
    // What the comparison covers: races run to a finish, collisions with and without a culprit.
    int finished = 0, blamed = 0;
    for (const RaceRecord& r : one->races) {
      finished += r.winner.has_value();
      for (const RaceCollision& e : r.collisions) blamed += e.caused_by.has_value();
    }
    CHECK(finished == 6);
    CHECK(blamed > 0);
    shared += one->shared_collisions;
  }
  CHECK(shared > 0);

  // Records in the order given, as run_races.
  const auto track = track_named("hairpin");
  const TournamentOptions o = short_options(PlannerKind::rapid, PlannerKind::reactive, 6);
  auto alone = run_races(track, o, {5, 0, 3, 2});
  auto threaded = run_races_parallel(track, o, {5, 0, 3, 2}, 2);
  REQUIRE((alone.ok() && threaded.ok()));
  REQUIRE(threaded->size() == 4);
  for (std::size_t i = 0; i < 4; ++i) check_same_records((*threaded)[i], (*alone)[i]);

  // Ipopt planners are not run on threads; bad thread counts are field errors.
  TournamentOptions ipopt = o;
  ipopt.planner.solver = SolverKind::ipopt;
  auto refused = run_races_parallel(track, ipopt, {0, 1}, 2);
  REQUIRE_FALSE(refused.ok());
  CHECK(refused.error().field == "solver");
  auto zero = run_races_parallel(track, o, {0, 1}, 0);
  REQUIRE_FALSE(zero.ok());
  CHECK(zero.error().field == "threads");
  // A failing race stops the run with its Error, on threads as on one.
  TournamentOptions narrow_starts = o;
  narrow_starts.sampling.lateral_margin = 0.9;  // nothing of the 1 m half-width is left
  narrow_starts.sampling.max_draws = 5;
  auto failed = run_races_parallel(track, narrow_starts, {0, 1, 2}, 2);
  REQUIRE_FALSE(failed.ok());
  CHECK(failed.error().field == "track");
}

TEST_CASE("parallelism: threads unless a planner of any run solves with Ipopt") {
  TournamentOptions ipm = short_options(PlannerKind::rapid, PlannerKind::seibr, 4);
  REQUIRE(ipm.planner.solver == SolverKind::ipm);  // the default
  TournamentOptions ipopt = ipm;
  ipopt.planner.solver = SolverKind::ipopt;
  CHECK(runs_on_threads(ipm));
  CHECK_FALSE(runs_on_threads(ipopt));
  CHECK(thread_safe(SolverKind::ipm));
  CHECK_FALSE(thread_safe(SolverKind::ipopt));

  CHECK(choose_parallelism({ipm}, 1) == Parallelism::none);
  CHECK(choose_parallelism({ipopt}, 1) == Parallelism::none);
  CHECK(choose_parallelism({ipm}, 2) == Parallelism::threads);
  CHECK(choose_parallelism({ipopt}, 2) == Parallelism::processes);
  // --baseline-ego: one choice for both runs.
  TournamentOptions baseline = ipm;
  baseline.ego = PlannerKind::reactive;
  CHECK(choose_parallelism({ipm, baseline}, 3) == Parallelism::threads);
  TournamentOptions baseline_ipopt = ipopt;
  baseline_ipopt.ego = PlannerKind::reactive;
  CHECK(choose_parallelism({ipm, baseline_ipopt}, 3) == Parallelism::processes);
  CHECK(std::string(to_string(Parallelism::threads)) == "threads");
  CHECK(std::string(to_string(Parallelism::processes)) == "processes");
  CHECK(std::string(to_string(Parallelism::none)) == "none");
}

TEST_CASE("blame: the agent closing in faster caused the collision; equal closing is shared") {
  const double dt = 0.1;
  // a drives into b, which stands still.
  CHECK(collision_culprit(0, {0.0, 0.0}, {0.2, 0.0}, 1, {0.45, 0.0}, {0.45, 0.0}, dt) == 0);
  // b moves laterally into a's lane while a drives straight alongside: b closes, a does not.
  CHECK(collision_culprit(0, {0.0, 0.0}, {0.25, 0.0}, 1, {0.0, 0.5}, {0.25, 0.2}, dt) == 1);
  // A follower rear-ends a slower leader: the follower (larger closing speed) caused it.
  CHECK(collision_culprit(0, {1.0, 0.0}, {1.2, 0.0}, 1, {0.7, 0.0}, {0.95, 0.0}, dt) == 1);
  // Head on at the same speed: shared.
  CHECK_FALSE(
      collision_culprit(0, {0.0, 0.0}, {0.1, 0.0}, 1, {0.4, 0.0}, {0.3, 0.0}, dt).has_value());

  // The rule as applied to a race's collision events, through record_outcome.
  SimResult r;
  r.agents.resize(2);
  SimStep s0, s1;
  s0.states = {Eigen::Vector4d(0.0, 0.0, 2.0, 0.0), Eigen::Vector4d(0.45, 0.0, 0.0, 0.0)};
  s1.states = {Eigen::Vector4d(0.2, 0.0, 2.0, 0.0), Eigen::Vector4d(0.45, 0.0, 0.0, 0.0)};
  r.log = {s0, s1};
  r.collisions.push_back(CollisionEvent{1, 0.1, 0, 1, 0.25, Eigen::Vector2d(0.3, 0.0)});
  RaceRecord record;
  record.ego = 1;
  record.planners = {PlannerKind::reactive, PlannerKind::rapid};
  record_outcome(r, dt, &record);
  REQUIRE(record.collisions.size() == 1);
  CHECK(record.collisions[0].caused_by == 0);
  TournamentOptions o;
  const TournamentResult t = summarize_tournament(o, {record});
  CHECK(t.collisions == 1);
  CHECK(t.ego_collisions == 1);
  CHECK(t.ego_collisions_caused == 0);
  CHECK(t.opponent_collisions_caused == 1);
}

TEST_CASE("blame: an event in which the pair separates continues the contact before it") {
  const double dt = 0.1;
  auto race = [&](const std::vector<double>& x0, const std::vector<double>& x1,
                  const std::vector<int>& events) {
    SimResult r;
    r.agents.resize(2);
    for (size_t k = 0; k < x0.size(); ++k) {
      SimStep s;
      s.states = {Eigen::Vector4d(x0[k], 0.0, 0.0, 0.0), Eigen::Vector4d(x1[k], 0.0, 0.0, 0.0)};
      r.log.push_back(s);
    }
    for (int k : events) {
      const double d = x0[k] - x1[k];
      r.collisions.push_back(CollisionEvent{k, k * dt, 0, 1, d, Eigen::Vector2d(x1[k], 0.0)});
    }
    RaceRecord record;
    record.ego = 1;
    record.planners = {PlannerKind::reactive, PlannerKind::rapid};
    record_outcome(r, dt, &record);
    REQUIRE(record.collisions.size() == events.size());
    return record;
  };
  // Agent 1 (behind, 2 m/s) runs into agent 0 (0.5 m/s) at step 1; then agent 0 pulls away at
  // 2.3 and 2.1 m/s while agent 1 drives on at 2 m/s, still overlapping. The closing-speed rule
  // alone would blame agent 1 at every step (it moves towards agent 0); the distance grows, so
  // steps 2 and 3 inherit step 1's culprit.
  const RaceRecord rear =
      race({0.60, 0.65, 0.88, 1.09, 1.40}, {0.20, 0.40, 0.60, 0.80, 1.00}, {1, 2, 3});
  CHECK(rear.collisions[0].caused_by == 1);  // closing in: the follower
  CHECK(rear.collisions[1].caused_by == 1);  // separating: inherited
  CHECK(rear.collisions[2].caused_by == 1);
  // Overlapping from the start and separating: nothing brought them together in the race.
  const RaceRecord start = race({0.40, 0.65, 0.95}, {0.20, 0.40, 0.60}, {0, 1});
  CHECK_FALSE(start.collisions[0].caused_by.has_value());
  CHECK_FALSE(start.collisions[1].caused_by.has_value());
}

TEST_CASE("three agents: the ego starts 1st, 2nd, 3rd in turn; ego_first_by_start sums up") {
  const auto track = track_named("narrow");
  TournamentOptions o = short_options(PlannerKind::reactive, PlannerKind::reactive, 6);
  o.agents = 3;
  o.model = ModelKind::quadrotor;
  o.max_steps = 5;
  auto t = run_tournament(track, o);
  REQUIRE(t.ok());
  REQUIRE(t->races.size() == 6);
  for (const RaceRecord& r : t->races) {
    CHECK(r.ego == r.race % 3);
    CHECK(r.v_max == std::vector<double>{1.5, 1.65, 1.8});
    CHECK(r.initial_s[0] > r.initial_s[1]);
    CHECK(r.initial_s[1] > r.initial_s[2]);
  }
  REQUIRE(t->ego_first_by_start.size() == 3);
  int races = 0;
  for (const auto& [wins, n] : t->ego_first_by_start) {
    CHECK(n == 2);
    CHECK(wins <= n);
    races += n;
  }
  CHECK(races == t->starts);
  CHECK(t->defend_chances == 2);
  CHECK(t->overtake_chances == 4);
}

TEST_CASE("bad options are field errors") {
  TournamentOptions o;
  o.starts = 0;
  o.agents = 4;
  o.v_max_by_position = {2.0};
  o.planner.horizon = 0;
  o.plant.kind = PlantKind::realistic;  // with the default model, dubins
  o.plant.latency_s = -0.01;
  const auto errors = validate(o);
  auto has = [&](const std::string& field) {
    for (const auto& e : errors) {
      if (e.field == field) return true;
    }
    return false;
  };
  CHECK(has("starts"));
  CHECK(has("agents"));
  CHECK(has("v_max_by_position"));
  CHECK(has("horizon"));
  CHECK(has("plant"));
  CHECK(has("plant.latency_s"));
  CHECK_FALSE(run_tournament(track_named("hairpin"), o).ok());
}

TEST_CASE("tournament JSON: the documented keys with their types") {
  const auto track = track_named("hairpin");
  TournamentOptions o = short_options(PlannerKind::reactive, PlannerKind::reactive, 2);
  o.max_steps = 10;
  auto t = run_tournament(track, o);
  REQUIRE(t.ok());
  const json d = json::parse(rapid::io::tournament_json(*track, *t));
  CHECK(d["schema"] == "rapid.tournament/1");
  for (const char* key :
       {"starts", "ego_wins", "opponent_wins", "overtakes", "overtake_chances", "defends",
        "defend_chances", "collisions", "ego_collisions", "ego_collisions_caused",
        "ego_offtrack_steps", "ego_fallbacks", "opponent_fallbacks", "no_winner"}) {
    CAPTURE(key);
    CHECK(d[key].is_number_integer());
  }
  CHECK(d["starts"] == 2);
  for (const char* who : {"ego", "opponent"}) {
    for (const char* stat : {"mean", "std", "median", "p90", "max"}) {
      CAPTURE(who);
      CAPTURE(stat);
      CHECK(d["solve_ms"][who][stat].is_number());
    }
  }
  REQUIRE(d["ego_first_by_start"].is_array());
  CHECK(d["ego_first_by_start"].size() == 2);
  CHECK(d["ego_first_by_start"][0].size() == 2);
  REQUIRE(d["races"].is_array());
  REQUIRE(d["races"].size() == 2);
  const json& r = d["races"][0];
  CHECK(r["initial_states"].is_array());
  CHECK(r["initial_states"][0].size() == 4);
  CHECK(r["ego_ahead"].is_boolean());
  CHECK((r["winner"].is_null() || r["winner"].is_number_integer()));
  CHECK(r["finish_time"].is_array());
  CHECK(r["collisions"].is_array());
  CHECK(r["fallbacks"].is_array());
  CHECK(r["planners"][0] == "reactive");
}

TEST_CASE("tournament options JSON: every field round trips, bad fields are named") {
  // Every field off its default (doubles with no short decimal form), so a field the writer or
  // the reader drops shows.
  TournamentOptions o;
  o.ego = PlannerKind::seibr;
  o.opponent = PlannerKind::rapid;
  o.model = ModelKind::quadrotor;
  o.agents = 3;
  o.starts = 13;
  o.seed = 18446744073709551557ULL;  // beyond int64
  o.v_max_by_position = {1.0 / 3.0, 1.65, 2.0 / 7.0};
  o.max_steps = 123;
  PlannerOptions& p = o.planner;
  p.horizon = 7;
  p.dt = 0.1 + 1e-12;
  p.d_min = 0.31;
  p.safety_margin = 0.17;
  p.track_margin = 0.015;
  p.alpha_active = 0.3;
  p.alpha_inactive = 0.01;
  p.active_threshold_m2 = 3.5;
  p.attract_inside_margin = false;
  p.deadline_ms = 12.5;
  p.solver = SolverKind::ipopt;
  p.max_iterations = 41;
  p.tolerance = 3e-7;
  p.warm_start = false;
  p.collision_prune_margin = 0.7;
  p.seibr_max_rounds = 5;
  p.seibr_tolerance = 0.02;
  p.seibr_alpha_s = 1.5;
  p.seibr_neighbourhood = 2.5;
  p.equilibrium = EquilibriumSelection::ego_best;
  p.equilibrium_starts = 3;
  StartSampling& s = o.sampling;
  s.leader_s_min = 0.25;
  s.leader_s_max = std::nextafter(1.0, 2.0);
  s.distance_min = 0.9;
  s.distance_max = 1.6;
  s.lateral_margin = 0.15;
  s.speed = 0.7;
  s.max_draws = 77;
  o.plant.kind = PlantKind::realistic;
  o.plant.lag_tau_s = 0.1 / 3.0;
  o.plant.noise_std_m = 0.0017;
  o.plant.latency_s = 0.02 + 1e-13;
  o.plant.dropout = 0.013;

  // Through text, as the worker gets it.
  auto back = rapid::io::parse_tournament_options(
      json::parse(rapid::io::tournament_options_json(o).dump()));
  REQUIRE(back.ok());
  const TournamentOptions& b = *back;
  CHECK(b.ego == o.ego);
  CHECK(b.opponent == o.opponent);
  CHECK(b.model == o.model);
  CHECK(b.agents == o.agents);
  CHECK(b.starts == o.starts);
  CHECK(b.seed == o.seed);
  CHECK(b.v_max_by_position == o.v_max_by_position);  // bitwise
  CHECK(b.max_steps == o.max_steps);
  const PlannerOptions& q = b.planner;
  CHECK(q.horizon == p.horizon);
  CHECK(q.dt == p.dt);
  CHECK(q.d_min == p.d_min);
  CHECK(q.safety_margin == p.safety_margin);
  CHECK(q.track_margin == p.track_margin);
  CHECK(q.alpha_active == p.alpha_active);
  CHECK(q.alpha_inactive == p.alpha_inactive);
  CHECK(q.active_threshold_m2 == p.active_threshold_m2);
  CHECK(q.attract_inside_margin == p.attract_inside_margin);
  CHECK(q.deadline_ms == p.deadline_ms);
  CHECK(q.solver == p.solver);
  CHECK(q.max_iterations == p.max_iterations);
  CHECK(q.tolerance == p.tolerance);
  CHECK(q.warm_start == p.warm_start);
  CHECK(q.collision_prune_margin == p.collision_prune_margin);
  CHECK(q.seibr_max_rounds == p.seibr_max_rounds);
  CHECK(q.seibr_tolerance == p.seibr_tolerance);
  CHECK(q.seibr_alpha_s == p.seibr_alpha_s);
  CHECK(q.seibr_neighbourhood == p.seibr_neighbourhood);
  CHECK(q.equilibrium == p.equilibrium);
  CHECK(q.equilibrium_starts == p.equilibrium_starts);
  CHECK(b.sampling.leader_s_min == s.leader_s_min);
  CHECK(b.sampling.leader_s_max == s.leader_s_max);
  CHECK(b.sampling.distance_min == s.distance_min);
  CHECK(b.sampling.distance_max == s.distance_max);
  CHECK(b.sampling.lateral_margin == s.lateral_margin);
  CHECK(b.sampling.speed == s.speed);
  CHECK(b.sampling.max_draws == s.max_draws);
  CHECK(b.plant.kind == o.plant.kind);
  for (const PlantNumber& n : kPlantNumbers) CHECK(b.plant.*n.member == o.plant.*n.member);
  CHECK(rapid::io::tournament_options_json(o)["plant"].size() == 5);
  // The writer writes every key the reader knows: nothing is left at a default by omission.
  CHECK(rapid::io::tournament_options_json(o)["planner"].size() == 21);

  // Unset max_steps stays unset; an empty object is the defaults.
  TournamentOptions d;
  auto d2 = rapid::io::parse_tournament_options(rapid::io::tournament_options_json(d));
  REQUIRE(d2.ok());
  CHECK_FALSE(d2->max_steps.has_value());
  CHECK(rapid::io::parse_tournament_options(json::object()).ok());

  auto field_of = [](const char* text) {
    auto r = rapid::io::parse_tournament_options(json::parse(text));
    REQUIRE_FALSE(r.ok());
    return r.error().field;
  };
  CHECK(field_of(R"({"planner": {"horizon": "five"}})") == "planner.horizon");
  CHECK(field_of(R"({"planner": {"horizon": 2.5}})") == "planner.horizon");
  CHECK(field_of(R"({"planner": {"solver": "mumps"}})") == "planner.solver");
  CHECK(field_of(R"({"planner": {"bogus": 1}})") == "planner.bogus");
  CHECK(field_of(R"({"planner": 5})") == "planner");
  CHECK(field_of(R"({"sampling": {"speed": true}})") == "sampling.speed");
  CHECK(field_of(R"({"sampling": {"max_draws": 1e12}})") == "sampling.max_draws");
  CHECK(field_of(R"({"v_max_by_position": [1.5, "x"]})") == "v_max_by_position[1]");
  CHECK(field_of(R"({"seed": -1})") == "seed");
  CHECK(field_of(R"({"ego": "nobody"})") == "ego");
  CHECK(field_of(R"({"model": "car"})") == "model");
  CHECK(field_of(R"({"starts": "many"})") == "starts");
  CHECK(field_of(R"({"bogus": 1})") == "bogus");
  CHECK(field_of(R"({"plant": {"kind": "wobbly"}})") == "plant.kind");
  CHECK(field_of(R"({"plant": {"lag_tau_s": "slow"}})") == "plant.lag_tau_s");
  CHECK(field_of(R"({"plant": {"bogus": 1}})") == "plant.bogus");
  auto solver_error =
      rapid::io::parse_tournament_options(json::parse(R"({"planner": {"solver": "mumps"}})"));
  CHECK(solver_error.error().code == ErrorCode::out_of_range);
  CHECK(solver_error.error().message.find("mumps") != std::string::npos);
}

using rapid::test::run_cli;
using rapid::test::slurp;

TEST_CASE("rapid tournament: table, JSON, --jobs 2 gives the same races, bad flags exit 2") {
  const fs::path dir = fs::temp_directory_path();
  const std::string tag = std::to_string(::getpid());
  const fs::path j1 = dir / ("rapid_tour_1_" + tag + ".json");
  const fs::path j2 = dir / ("rapid_tour_2_" + tag + ".json");
  std::string out, err;
  const std::string base =
      "tournament --track hairpin --ego rapid --opponent reactive --starts 4 --seed 7 "
      "--max-steps 30 --json ";
  REQUIRE(run_cli(base + j1.string(), &out, &err) == 0);
  CHECK(out.find("wins") != std::string::npos);
  CHECK(out.find("overtakes") != std::string::npos);
  CHECK(err.find("race 4/4") != std::string::npos);  // not a TTY: plain progress lines
  REQUIRE(run_cli(base + j2.string() + " --jobs 2", &out, &err) == 0);
  json a = json::parse(slurp(j1)), b = json::parse(slurp(j2));
  CHECK(a["machine"]["parallelism"] == "none");
  CHECK(b["machine"]["parallelism"] == "threads");  // ipm, the default solver
  CHECK(b["machine"]["jobs"] == 2);
  for (json* d : {&a, &b}) {
    d->erase("solve_ms");
    d->erase("machine");
    for (json& r : (*d)["races"]) r.erase("solve_ms");
  }
  CHECK(a == b);
  CHECK(a["starts"] == 4);
  CHECK(a["ego_wins"].is_number_integer());

  // With Ipopt, --jobs runs worker processes, and their merged records are one process's.
  const std::string ipopt =
      "tournament --track hairpin --ego rapid --opponent reactive --starts 3 --seed 7 "
      "--max-steps 8 --solver ipopt --json ";
  REQUIRE(run_cli(ipopt + j1.string(), &out, &err) == 0);
  REQUIRE(run_cli(ipopt + j2.string() + " --jobs 2", &out, &err) == 0);
  json c = json::parse(slurp(j1)), d = json::parse(slurp(j2));
  fs::remove(j1);
  fs::remove(j2);
  CHECK(d["machine"]["parallelism"] == "processes");
  CHECK(c["options"]["solver"] == "ipopt");
  for (json* x : {&c, &d}) {
    x->erase("solve_ms");
    x->erase("machine");
    for (json& r : (*x)["races"]) r.erase("solve_ms");
  }
  CHECK(c == d);

  // --processes: the same worker processes with ipm; progress comes from their RaceDone events.
  const fs::path j3 = dir / ("rapid_tour_3_" + tag + ".json");
  REQUIRE(run_cli(base + j3.string() + " --jobs 2 --processes", &out, &err) == 0);
  CHECK(err.find("race 4/4") != std::string::npos);
  json e = json::parse(slurp(j3));
  fs::remove(j3);
  CHECK(e["machine"]["parallelism"] == "processes");
  e.erase("solve_ms");
  e.erase("machine");
  for (json& r : e["races"]) r.erase("solve_ms");
  CHECK(a == e);

  CHECK(run_cli("tournament --ego bogus --starts 1", &out, &err) == 2);
  CHECK(err.find("--ego") != std::string::npos);
  CHECK(run_cli("tournament --agents 4 --starts 1", &out, &err) == 2);
  CHECK(run_cli("tournament --starts 0", &out, &err) == 2);
  CHECK(err.find("--starts") != std::string::npos);
  CHECK(run_cli("tournament --track no_such_track --starts 1", &out, &err) == 2);
  CHECK(run_cli("tournament --vmax-middle 1.6 --starts 1", &out, &err) == 2);

  // --race K re-runs one race with the same starts.
  REQUIRE(run_cli("tournament --track hairpin --ego rapid --opponent reactive --seed 7 "
                  "--max-steps 30 --race 1",
                  &out, &err) == 0);
  CHECK(out.find("race 1 of seed 7") != std::string::npos);
  const json& r1 = a["races"][1];
  char start[64];
  std::snprintf(start, sizeof start, "start s %.3f", r1["initial_s"][0].get<double>());
  CHECK(out.find(start) != std::string::npos);
}

TEST_CASE("rapid tournament --plant realistic: recorded, seeded per race, the same in workers") {
  const fs::path dir = fs::temp_directory_path();
  const std::string tag = std::to_string(::getpid());
  const fs::path j1 = dir / ("rapid_tour_p1_" + tag + ".json");
  const fs::path j2 = dir / ("rapid_tour_p2_" + tag + ".json");
  const fs::path j3 = dir / ("rapid_tour_p3_" + tag + ".json");
  std::string out, err;
  const std::string common =
      "tournament --track lab --model quadrotor --ego rapid --opponent reactive --starts 3 "
      "--seed 7 --max-steps 25 ";
  const std::string base = common + "--plant realistic --plant-noise-std-m 0.004 --json ";
  REQUIRE(run_cli(base + j1.string(), &out, &err) == 0);
  CHECK(out.find("plant: realistic") != std::string::npos);
  REQUIRE(run_cli(base + j2.string() + " --jobs 2 --processes", &out, &err) == 0);
  REQUIRE(run_cli(common + "--plant ideal --json " + j3.string(), &out, &err) == 0);
  json a = json::parse(slurp(j1)), b = json::parse(slurp(j2)), c = json::parse(slurp(j3));
  fs::remove(j1);
  fs::remove(j2);
  fs::remove(j3);
  CHECK(a["plant"]["kind"] == "realistic");
  CHECK(a["plant"]["noise_std_m"] == 0.004);
  CHECK(c["plant"]["kind"] == "ideal");
  for (json* d : {&a, &b, &c}) {
    d->erase("solve_ms");
    d->erase("machine");
    for (json& r : (*d)["races"]) r.erase("solve_ms");
  }
  CHECK(a == b);  // the workers got the plant and drew the same mocap
  CHECK(a["races"][0]["initial_states"] == c["races"][0]["initial_states"]);  // same starts ...
  CHECK(a["races"] != c["races"]);                                            // ... another race
  CHECK(run_cli("tournament --plant wobbly --starts 1", &out, &err) == 2);
  CHECK(err.find("--plant") != std::string::npos);
  CHECK(run_cli("tournament --plant realistic --starts 1", &out, &err) == 2);  // Dubins
  CHECK(err.find("quadrotor") != std::string::npos);
}

TEST_CASE("rapid tournament --jobs 2 with Ipopt: a worker that dies is an error naming it") {
  // Kill one of the tournament's worker processes (children of the CLI) while it runs its races:
  // the command fails at once (the other worker is stopped), names the worker, and does not
  // retry. Whole races with Ipopt: seconds each, so the kill lands before they end.
  const fs::path dir = fs::temp_directory_path();
  const std::string tag = std::to_string(::getpid());
  const fs::path err_path = dir / ("rapid_tour_kill_err_" + tag);
  const fs::path code_path = dir / ("rapid_tour_kill_code_" + tag);
  const std::string script =
      std::string("'") + RAPID_CLI +
      "' tournament --track hairpin --starts 4 --seed 7 --solver ipopt --jobs 2 >/dev/null 2>'" +
      err_path.string() +
      "' & p=$!; c=; for i in $(seq 1 400); do c=$(pgrep -P $p | head -n 1); [ -n \"$c\" ] && "
      "break; sleep 0.05; done; sleep 0.2; kill -9 $c; wait $p; echo $? >'" +
      code_path.string() + "'";
  REQUIRE(std::system(script.c_str()) >= 0);
  const std::string err = slurp(err_path), code = slurp(code_path);
  fs::remove(err_path);
  fs::remove(code_path);
  CAPTURE(err);
  CHECK(code == "1\n");  // kExitRuntime
  CHECK(err.find("worker 1 of 2") != std::string::npos);
  CHECK(err.find("died") != std::string::npos);
  CHECK(err.find("races 0, 2") != std::string::npos);
}

TEST_CASE("rapid tournament --baseline-ego: every start again with only the ego swapped") {
  const fs::path dir = fs::temp_directory_path();
  const fs::path j = dir / ("rapid_tour_baseline_" + std::to_string(::getpid()) + ".json");
  std::string out, err;
  REQUIRE(run_cli("tournament --track hairpin --ego rapid --baseline-ego reactive --opponent "
                  "reactive --starts 4 --seed 11 --max-steps 40 --jobs 2 --json " +
                      j.string(),
                  &out, &err) == 0);
  CHECK(out.find("baseline: the same starts") != std::string::npos);
  CHECK(out.find("same starts, who finished first") != std::string::npos);
  const json d = json::parse(slurp(j));
  fs::remove(j);
  REQUIRE(d.contains("baseline"));
  const json& b = d["baseline"];
  for (const auto& [key, value] : d.items()) {
    if (key == "baseline" || key == "pairs") continue;
    CAPTURE(key);
    CHECK(b.contains(key));  // the same keys
  }
  CHECK(d["ego"] == "rapid");
  CHECK(b["ego"] == "reactive");
  CHECK(b["opponent"] == d["opponent"]);
  REQUIRE(d["races"].size() == 4);
  REQUIRE(b["races"].size() == 4);
  int wins = 0, baseline_wins = 0;
  for (std::size_t k = 0; k < 4; ++k) {
    const json &x = d["races"][k], &y = b["races"][k];
    CAPTURE(k);
    CHECK(x["initial_states"] == y["initial_states"]);  // the same starts
    CHECK(x["ego"] == y["ego"]);
    CHECK(x["planners"][x["ego"].get<int>()] == "rapid");
    CHECK(y["planners"][y["ego"].get<int>()] == "reactive");
    const json& p = d["pairs"]["per_start"][k];
    CHECK(p["race"] == x["race"]);
    CHECK(p["ego_won"] == x["ego_won"]);
    CHECK(p["baseline_won"] == y["ego_won"]);
    wins += x["ego_won"].get<bool>();
    baseline_wins += y["ego_won"].get<bool>();
  }
  const json& pr = d["pairs"];
  CHECK(pr["both"].get<int>() + pr["ego_only"].get<int>() == wins);
  CHECK(pr["both"].get<int>() + pr["baseline_only"].get<int>() == baseline_wins);
  CHECK(pr["both"].get<int>() + pr["ego_only"].get<int>() + pr["baseline_only"].get<int>() +
            pr["neither"].get<int>() ==
        4);
  CHECK(wins == d["ego_wins"].get<int>());
  CHECK(baseline_wins == b["ego_wins"].get<int>());

  CHECK(run_cli("tournament --ego rapid --baseline-ego rapid --starts 1", &out, &err) == 2);
  CHECK(err.find("--baseline-ego") != std::string::npos);
  CHECK(run_cli("tournament --baseline-ego bogus --starts 1", &out, &err) == 2);
}
