#pragma once
// Tournaments: many seeded races of an ego planner against opponents, the paper's Table I protocol
// (two agents, random starts around the start line, leader 2.4 m/s, follower 2.5 m/s), its
// hardware Table III (quadrotors, 1.5 / 1.8 m/s) and Table IV (three agents on `narrow`, 1.5 /
// 1.65 / 1.8 m/s, the ego starting 1st, 2nd and 3rd in a third of the races each).
//
// Race k (0-based) is reproducible on its own: its random starts come from a std::mt19937_64
// seeded with race_seed(seed, k), and nothing is shared between races, so any subset of races
// (run_races) gives the same records as the whole tournament, and so do races run on several
// threads at once (run_races_parallel) when every planner's solver is thread-safe (ipm, the
// default). Debian's Ipopt 3.11 calls MUMPS without a lock and MUMPS is not thread-safe (two
// races in two threads abort in DMUMPS_LOAD_INIT): with --solver ipopt the CLI's --jobs runs
// subsets in worker processes instead and merges them with summarize_tournament
// (choose_parallelism decides).
// Races use iteration caps only (deadline_ms is forced to 0): the result does not depend on the
// machine's load either.
//
// Start sampling (positions p = position(s) + e * normal(s), heading along the tangent, Dubins
// speed `speed`, quadrotors at rest at kGridAltitude):
//   slot 0 (the leader): s uniform in start_s + [leader_s_min, leader_s_max];
//   every slot: e uniform in [-(w_right(s) - r - lateral_margin), w_left(s) - r - lateral_margin];
//   slot k > 0: a target distance d uniform in [distance_min, distance_max] and e as above; s is
//     found behind slot k - 1 (s_k < s_{k-1}) so that |p_k - p_{k-1}| = d (bisection on the arc
//     length gap, which is monotone on the track's scale);
//   the whole draw is rejected and redrawn when a slot is off the track (its global projection
//     is not the s it was placed at, or |e| is outside its bound), an open track has no room
//     (s < kOpenTrackRoom), a distance is outside [distance_min, distance_max], or two slots are
//     closer than distance_min (three agents: pairwise >= 1.0 m, consecutive within [1.0, 1.5]).
// Slots are the race order: agent 0 starts in front. The ego takes slot k % agents in race k (two
// agents: even races ahead, odd races behind); the others run the opponent planner.
//
// Blame (collision_culprit): at a collision event between a and b, each agent's velocity over the
// step that led to it (finite difference of positions, step - 1 to step) is projected on the unit
// vector towards the other; the agent with the larger closing component caused it. Within
// kBlameTieTolerance of each other neither is blamed (a shared collision). An event over whose
// step the pair did not close in (their distance grew or held) continues a contact: it inherits
// the culprit of the pair's previous event when that is at most kBlameContactGap steps earlier,
// else it is shared (a follower driving on behind a leader it is separating from is not blamed).
#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <random>
#include <vector>

#include "rapid/sim/simulator.hpp"
#include "rapid/sim/stats.hpp"
#include "rapid/solver/agent.hpp"
#include "rapid/solver/error.hpp"
#include "rapid/solver/options.hpp"
#include "rapid/solver/planner.hpp"
#include "rapid/solver/track.hpp"

namespace rapid::sim {

// Open tracks: no slot closer than this to the first centerline point [m].
inline constexpr double kOpenTrackRoom = 0.2;
// Closing speeds closer than this are a shared collision [m/s].
inline constexpr double kBlameTieTolerance = 1e-3;
inline constexpr int kBlameContactGap = 2;  // [steps]

struct StartSampling {
  double leader_s_min = 0.0;  // leader's arc length window, relative to the start line [m]
  double leader_s_max = 1.0;
  double distance_min = 1.0;    // consecutive slots' centre distance [m] (the paper: [1.0, 1.5])
  double distance_max = 1.5;    // also the pairwise minimum is distance_min
  double lateral_margin = 0.1;  // kept between an agent's body and the edge [m]
  double speed = 1.0;           // initial speed (Dubins) [m/s]
  int max_draws = 1000;         // rejected draws before giving up (an Error: track too narrow)
};

struct TournamentOptions {
  solver::PlannerKind ego = solver::PlannerKind::rapid;
  solver::PlannerKind opponent = solver::PlannerKind::reactive;
  solver::ModelKind model = solver::ModelKind::dubins;
  int agents = 2;  // 2 (Tables I, III) or 3 (Table IV)
  int starts = 50;
  std::uint64_t seed = 7;
  // Speed bound by starting position (front first), one per agent. Empty: default_speeds().
  std::vector<double> v_max_by_position;
  solver::PlannerOptions planner;  // deadline_ms is ignored (0: iteration caps only)
  std::optional<int> max_steps;    // per race; unset: default_max_steps() of each race
  StartSampling sampling;
  // Every race's plant (race_plant.hpp; realistic: quadrotors only). Each race's mocap is seeded
  // from its race seed.
  PlantOptions plant;
};

// The paper's speed bounds by starting position: two agents 2.4 / 2.5 (Dubins, Table I) or
// 1.5 / 1.8 (quadrotor, Table III); three agents 1.5 / 1.65 / 1.8 (Table IV), any model.
std::vector<double> default_speeds(solver::ModelKind model, int agents);

// Every field error at once (field names as the struct's: "starts", "v_max_by_position", ...;
// planner options unprefixed, as PlannerOptions::validate names them).
std::vector<solver::Error> validate(const TournamentOptions& options);

// Seed of race k's generator: splitmix64 of seed and k, so neighbouring seeds and races are
// unrelated streams.
std::uint64_t race_seed(std::uint64_t seed, int race);

// The ego's starting slot in race k (0 = in front): k % agents.
int ego_slot(int race, int agents);

// Initial states of one race (race order, slot 0 in front), drawn from `rng` as described above.
solver::Result<std::vector<Eigen::VectorXd>> sample_starts(const solver::Track& track,
                                                           solver::ModelKind model, int agents,
                                                           double radius,
                                                           const StartSampling& sampling,
                                                           std::mt19937_64& rng);

// Blame rule: which of a, b caused the collision (a or b), nullopt when shared. Positions before
// (step - 1) and at the event, planar.
std::optional<int> collision_culprit(int a, const Eigen::Vector2d& a_before,
                                     const Eigen::Vector2d& a_at, int b,
                                     const Eigen::Vector2d& b_before, const Eigen::Vector2d& b_at,
                                     double dt);

struct RaceCollision {
  int step = 0;
  double time = 0;
  int a = 0, b = 0;     // race indices, a < b
  double distance = 0;  // [m]
  std::optional<int> caused_by;
};

// One race of the tournament: enough to re-run it alone (initial states, speeds, planners).
struct RaceRecord {
  int race = 0;
  std::uint64_t seed = 0;  // race_seed(seed, race)
  int ego = 0;             // the ego's race index = its starting slot (0: in front)
  std::vector<solver::PlannerKind> planners;
  std::vector<double> v_max;
  std::vector<Eigen::VectorXd> initial_states;
  std::vector<double> initial_s;  // arc length of each start [m]
  std::optional<int> winner;      // race index of the first to finish
  std::vector<int> order;         // final order
  std::vector<std::optional<double>> finish_time;
  std::vector<int> fallbacks, failed_plans, offtrack_steps, clamped_controls;
  std::vector<RaceCollision> collisions;
  int steps = 0;
  bool stalled = false;
  // Solve times [ms] of every plan() call, per agent (not compared by the determinism tests).
  std::vector<std::vector<double>> solve_ms;
  // RAPID's equilibrium selection, per agent (AgentReport's fields): plans it ran in, executed
  // starts by EquilibriumStart, switches between them step to step, its wall times [ms] (the
  // times are not compared by the determinism tests).
  std::vector<int> selections, selection_switches;
  std::vector<std::array<int, 4>> chosen_starts;
  std::vector<std::vector<double>> selection_ms;
};

struct TournamentResult {
  TournamentOptions options;  // as run (v_max_by_position filled in, deadline 0)
  std::vector<RaceRecord> races;
  int starts = 0;
  int ego_wins = 0;
  int opponent_wins = 0;     // races an opponent finished first
  int no_winner = 0;         // stalled races nobody finished
  int overtakes = 0;         // ego started behind (slot > 0) and finished first
  int overtake_chances = 0;  // races the ego started behind
  int defends = 0;           // ego started in front and finished first
  int defend_chances = 0;
  // [wins, races] by the ego's starting slot (size agents).
  std::vector<std::pair<int, int>> ego_first_by_start;
  int collisions = 0;      // events, all pairs
  int ego_collisions = 0;  // events the ego took part in
  int ego_collisions_caused = 0;
  int opponent_collisions_caused = 0;
  int shared_collisions = 0;  // no culprit by the blame rule
  int ego_offtrack_steps = 0, opponent_offtrack_steps = 0;
  int ego_fallbacks = 0, opponent_fallbacks = 0;
  int ego_failed_plans = 0, opponent_failed_plans = 0;
  int clamped_controls = 0;  // all agents (a planner bug signal)
  int stalled = 0;
  Summary ego_solve_ms, opponent_solve_ms;  // every plan() call, all races
  // The ego's equilibrium selection (RAPID, equilibrium ego_best), all races: plans it ran in,
  // executed starts (none, warm, hold_line, cold), switches of the executed start step to step.
  int ego_selections = 0;
  std::array<int, 4> ego_chosen_starts{};
  int ego_selection_switches = 0;
  Summary ego_selection_ms;
};

// Called after each race finishes with (races done, total).
using TournamentProgress = std::function<void(int done, int total)>;

// Runs the given races (indices in [0, starts) or beyond; records in the order given). Errors:
// invalid options, a planner make_planner cannot build, a track without room for the starts; the
// first one stops the run. A failed solve inside a race is data (fallbacks), not an Error.
solver::Result<std::vector<RaceRecord>> run_races(std::shared_ptr<const solver::Track> track,
                                                  TournamentOptions options,
                                                  const std::vector<int>& races,
                                                  const TournamentProgress& progress = {});

// run_races on `threads` threads of this process (the caller's among them): each thread takes
// the next race not yet taken; records come back in the order given, the same as run_races's
// (races share nothing, and each is seeded from (seed, race)), solve times aside. `progress` is
// called under a lock (one call at a time, `done` increasing), from whichever thread finished
// the race. The Error returned is run_races's: the one of the first race in the given order that
// fails (races are taken in that order, and none is taken after a failure). threads > 1 needs
// runs_on_threads(options), else an invalid_argument Error (field "solver"); threads < 1 is an
// invalid_argument Error (field "threads"). threads == 1 is run_races.
solver::Result<std::vector<RaceRecord>> run_races_parallel(
    std::shared_ptr<const solver::Track> track, TournamentOptions options,
    const std::vector<int>& races, int threads, const TournamentProgress& progress = {});

// One of `count` parts of a tournament (`rapid tournament --shard index/count`, index from 0):
// the races k in [0, starts) with k % count == index. A race's starts come from (seed, k) alone,
// so race k is the same race in every shard that holds it, whatever the count, and the shards
// 0 .. count - 1 of one tournament hold each of its races exactly once.
struct Shard {
  int index = 0;
  int count = 1;  // 1: the whole tournament
};
inline constexpr int kMaxShards = 100000;  // as many as starts can be
// Errors (field "shard"): count outside [1, kMaxShards], index outside [0, count).
std::optional<solver::Error> validate(const Shard& shard);
// The shard's races in increasing order (empty when index >= starts).
std::vector<int> shard_races(int starts, const Shard& shard);

// The races of `shard` (default: all, 0 .. starts - 1) and their totals, on `threads` threads
// (run_races_parallel). The totals count the shard's races only; options.starts stays the
// tournament's.
solver::Result<TournamentResult> run_tournament(std::shared_ptr<const solver::Track> track,
                                                TournamentOptions options,
                                                const TournamentProgress& progress = {},
                                                int threads = 1, const Shard& shard = {});

// `--baseline-ego`: the same starts run with the ego's planner swapped, compared start by start
// (who finished first in each run). Races are paired by position: both results hold the same
// races in the same order.
struct StartPair {
  int race = 0;
  int ego_start = 0;  // the ego's race index (its starting slot)
  bool ego_won = false, baseline_won = false;
  int ego_collisions = 0, baseline_collisions = 0;  // events in the race
};
struct StartPairs {
  int both = 0, ego_only = 0, baseline_only = 0, neither = 0;
  std::vector<StartPair> per_start;
};
StartPairs pair_starts(const TournamentResult& result, const TournamentResult& baseline);

// Whether every planner the tournament makes may solve on a thread of its own:
// solver::thread_safe of the solver of every planner options its races use. Every agent, the
// ego and the opponents, plans with resolved(options).planner (SE-IBR's rounds and RAPID's
// certificates go through the same option), so today that is one solver to check.
bool runs_on_threads(const TournamentOptions& options);

// How `rapid tournament --jobs` runs its races.
enum class Parallelism {
  none,       // jobs 1: one race after another in this process
  threads,    // jobs threads of this process (run_races_parallel)
  processes,  // jobs worker processes, each its share of the races (run_races), merged by index
};
const char* to_string(Parallelism p);  // "none", "threads", "processes"

// The choice for every run of one command (the tournament, and the --baseline-ego run: one
// choice for both): none for jobs <= 1, threads when every run runs_on_threads, else processes.
Parallelism choose_parallelism(const std::vector<TournamentOptions>& runs, int jobs);

// Options as run: v_max_by_position filled in with default_speeds when empty, deadline_ms 0.
TournamentOptions resolved(TournamentOptions options);

// Race k alone: its simulator (starts, speeds, planners as in the tournament) with the record's
// start fields filled in (race, seed, ego, planners, v_max, initial states). run() it and pass the
// result to record_outcome to complete the record. This is how a race is re-run on its own.
solver::Result<Simulator> race_simulator(std::shared_ptr<const solver::Track> track,
                                         TournamentOptions options, int race, RaceRecord* record);
// Fills the record's outcome fields (winner, order, finish times, counts, collisions with their
// culprit by collision_culprit, solve times) from a race's result; dt is the step length [s].
void record_outcome(const SimResult& result, double dt, RaceRecord* record);

// Aggregates race records into the totals (run_tournament's last step; exposed for tests).
TournamentResult summarize_tournament(const TournamentOptions& options,
                                      std::vector<RaceRecord> races);

}  // namespace rapid::sim
