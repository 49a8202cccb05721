#pragma once
// Closed-loop race simulator. Every step each agent's own planner sees the current snapshot of all
// agents (and nothing else: no peeking at another agent's plan) and its plan's first control is
// applied; time advances dt. On the ideal plant (the default) the snapshot is the true states and
// the control goes to the true dynamics; on the realistic one (race_plant.hpp) every planner sees
// the same noisy, late mocap snapshot and the control becomes a waypoint that a lagging drone
// follows. An agent that crosses the finish line is
// held at its crossing state and leaves the other agents' problems. SimSession runs a race one
// step at a time (a live race: pause, single step, reset, stop); Simulator::run() loops over one.
#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "rapid/sim/race_plant.hpp"
#include "rapid/sim/stats.hpp"
#include "rapid/solver/planner.hpp"

namespace rapid::sim {

// Starting grid: agent 0 furthest ahead. Agent k stands k * gap metres of arc length behind
// `front_s` (default: 0.5 m behind the start line), at lateral offset +lateral (k even) or
// -lateral (k odd), heading along the track, at `speed`.
// States: Dubins [px, py, speed, heading]; quadrotor [px, py, kGridAltitude, 0, 0, heading] (the
// single integrator carries no speed: it starts at rest).
// Jitter: slot k's s and e each move by an independent uniform draw in [-jitter, jitter] from a
// std::mt19937_64 seeded with `seed` (draws in slot order, s then e), mapped to [0, 1) by taking
// the top 53 bits, so the grid is the same on every standard library.
struct GridOptions {
  double gap = 1.2;               // [m] of arc length between consecutive grid slots
  double lateral = 0.35;          // [m] alternating lateral offset (agent 0 to the left)
  double speed = 1.0;             // initial speed [m/s] (Dubins)
  std::optional<double> front_s;  // arc length of slot 0; default start_s - 0.5
  double jitter = 0.0;  // uniform random perturbation of each slot's s and e [m], from seed
};

// Altitude of a quadrotor on the grid [m] (held during the race: vz is bounded to zero).
inline constexpr double kGridAltitude = 0.5;

// A starting state at position p with the given heading: Dubins at `speed`, quadrotor at rest at
// kGridAltitude, level.
Eigen::VectorXd start_state(solver::ModelKind model, const Eigen::Vector2d& p, double heading,
                            double speed);

// A double in [0, 1) from the top 53 bits of one draw: the same on every standard library
// (std::uniform_real_distribution is not).
inline double unit_draw(std::mt19937_64& rng) {
  return static_cast<double>(rng() >> 11) * 0x1.0p-53;
}

// Default step budget of a race (SimOptions::max_steps unset): the steps to drive from the
// rearmost agent's start to the finish line at kBudgetSpeedFraction of the slowest agent's v_max,
// never fewer than kMinBudgetSteps (the old fixed budget: short tracks keep it). Races on the
// test circuits average about v_max along the centerline (docs/tracks.md, "Real circuits": they
// cut corners); half leaves a factor of two for a slow race.
inline constexpr double kBudgetSpeedFraction = 0.5;
inline constexpr int kMinBudgetSteps = 600;
// The rule above for agents starting from `initial_states` (race order); progress at the start
// as the simulator measures it (closed tracks: unwrapped near the start line).
int default_max_steps(const solver::Track& track, const std::vector<solver::AgentSpec>& agents,
                      const std::vector<Eigen::VectorXd>& initial_states, double dt);

struct SimOptions {
  // A race still running after this many steps is stalled and ends. Unset: default_max_steps()
  // (SimSession::create fills it in: sim_options().max_steps always has a value).
  std::optional<int> max_steps;
  std::uint64_t seed = 1;
  GridOptions grid;
  // Explicit initial states (race order); overrides the grid when set.
  std::optional<std::vector<Eigen::VectorXd>> initial_states;
  bool record_plans = false;  // keep every planner's full plan in the log (large)
  // What the controls drive and what the planners see (race_plant.hpp); realistic: quadrotors
  // only (an Error, field "plant", otherwise). The mocap is seeded from `seed`.
  PlantOptions plant;
};

// log[k] holds the true states at time k * dt and what each agent did from there (its applied
// control, solve time, status); the last entry holds the final states and no controls, so the log
// has steps + 1 entries.
struct SimStep {
  double time = 0;
  std::vector<Eigen::VectorXd> states;  // true states at `time` (all agents)
  // What every planner was given at `time` (all agents; the realistic plant's mocap snapshot).
  // Empty on the ideal plant, where it is `states`.
  std::vector<Eigen::VectorXd> observed;
  std::vector<std::optional<Eigen::VectorXd>> controls;  // applied (nullopt: finished)
  std::vector<double> solve_ms;                          // per agent (NaN if it did not plan)
  std::vector<std::string> plan_status;  // per agent ("" if it did not plan, "error"
                                         // if plan() returned an Error)
  std::vector<int> iterations;           // per agent, PlanResult::iterations (-1: none)
  // Per agent, RAPID's equilibrium selection (PlanResult::equilibrium): the start it executed
  // (none: today's plan) and the selection's wall time; nullopt / NaN when no selection ran.
  std::vector<std::optional<solver::EquilibriumStart>> equilibrium;
  std::vector<double> selection_ms;
  std::vector<std::optional<solver::Trajectory>>
      ego_plans;  // each agent's own planned trajectory (if recorded)
};

struct CollisionEvent {
  int step = 0;
  double time = 0;
  int a = 0, b = 0;       // agents, a < b
  double distance = 0;    // centre distance [m], < d_min
  Eigen::Vector2d where;  // midpoint
};

struct AgentReport {
  std::string id;
  std::string planner;
  bool finished = false;
  std::optional<double> finish_time;  // interpolated crossing of the finish line [s]
  int collisions = 0;                 // collision events this agent took part in
  std::vector<int> collided_with;     // race indices
  int offtrack_steps = 0;             // steps with |e| beyond the half-width minus radius
  int fallbacks = 0;                  // plans with a fallback status
  int failed_plans = 0;               // plan() returned an Error (counts as a brake fallback)
  // Applied controls the simulator had to clamp to the agent's bounds by more than 1e-6 (a planner
  // bug signal: a plan should already respect them).
  int clamped_controls = 0;
  Summary solve_ms;
  std::vector<double> solve_ms_samples;
  // RAPID's equilibrium selection: plans it ran in, how many executed each start (indexed by
  // EquilibriumStart: none, warm, hold_line, cold), and switches (consecutive plans of this agent
  // whose executed start differs, none counting as one kind).
  int selections = 0;
  std::array<int, 4> chosen_starts{};
  int selection_switches = 0;
  std::vector<double> selection_ms_samples;
  double final_progress = 0;  // unwrapped s at the end [m]
};

struct SimResult {
  std::optional<int> winner;  // first to finish (ties: earlier interpolated time, then index)
  std::vector<int> order;     // final order: finished by time, then the others by progress
  std::vector<AgentReport> agents;
  std::vector<CollisionEvent> collisions;  // one event per pair and step with d < d_min
  int steps = 0;
  bool stalled = false;      // max_steps reached with agents still racing
  std::vector<SimStep> log;  // every step
};

struct SimAgent {
  solver::AgentSpec spec;
  solver::PlannerKind planner = solver::PlannerKind::rapid;
};

// Makes the planner of one ego agent (make_planner in production; tests inject fakes).
using PlannerFactory = std::function<solver::Result<std::unique_ptr<solver::Planner>>(
    solver::PlannerKind, const solver::RaceSetup&, int ego)>;

// What one step of a live race did, for watchers: the snapshot the agents planned from, what each
// applied and planned, and what the simulator saw in the snapshot that came out of it. A step goes
// from log[k] to log[k + 1] (k = index); the events of the initial snapshot (step 0: collisions,
// off-track, agents already past the finish line) are in SimSession::result() from the start.
struct SimStepReport {
  int index = 0;  // k
  // log[k] as SimResult::log has it, except that each agent's own plan (ego_plans) is always
  // filled here (SimOptions::record_plans only decides what the log keeps).
  SimStep step;
  // plans[i]: agent i's PlanResult::plans, race-indexed: plans[i][j] is what i's planner planned
  // for agent j (RAPID: the joint equilibrium, every present agent; SE-IBR: its last best
  // responses; reactive MPC: only j == i), nullopt where it planned none. n entries if plan()
  // returned a result (even one the simulator could not use and braked instead), empty if agent i
  // did not plan (finished) or plan() returned an Error.
  std::vector<std::vector<std::optional<solver::Trajectory>>> plans;
  std::vector<double> alpha;  // per agent, PlanResult::alpha (NaN: no result)
  // Per agent, to_string(PlanResult::reason) ("none", "iteration_limit", ...; "": no result).
  std::vector<std::string> fallback_reason;

  // The snapshot log[k + 1].
  double next_time = 0;  // (k + 1) * dt [s]
  // The true states (a finished agent is held where it crossed).
  std::vector<Eigen::VectorXd> next_states;
  // Unwrapped s [m], lap floor((s - start_s) / length) on closed tracks (-1 behind the start line
  // before the first crossing; 0 on open tracks), lateral offset e [m]: as PlanResult::progress.
  std::vector<solver::Progress> next_progress;
  // Per agent: counted in AgentReport::offtrack_steps for this snapshot (racing into it and its
  // centre beyond a half-width minus its radius); false for agents that had already finished.
  std::vector<bool> offtrack;
  std::vector<CollisionEvent> collisions;  // the events of this snapshot (step k + 1)
  std::vector<int> finished_now;           // agents that crossed the finish line in this step
  bool done = false;  // the race is over: nobody racing any more, or max_steps reached
};

// One live race, a step at a time: the daemon's pause / single step / reset / stop, and the one
// implementation of the step logic (Simulator::run() is a loop over a session). Owns one planner
// per agent (warm starts carry over between steps). Not thread-safe; movable, not copyable.
class SimSession {
 public:
  // Validates the options, the agents and the initial states; the first Error found is returned
  // (field names as in validate(): "agents[1].v_max", "initial_states", ...). Planners are made
  // with `factory` (tests inject fakes), each agent its own ego.
  static solver::Result<SimSession> create(std::shared_ptr<const solver::Track> track,
                                           std::vector<SimAgent> agents,
                                           solver::PlannerOptions options, SimOptions sim,
                                           PlannerFactory factory = solver::make_planner);

  // Nobody is racing any more, or steps() == max_steps (the race stalled).
  bool done() const;
  int steps() const { return steps_; }                  // steps taken since the start (or reset)
  double time() const { return steps_ * options_.dt; }  // [s] of the current snapshot
  const std::vector<Eigen::VectorXd>& states() const { return states_; }  // current true states

  // Every racing agent plans from the current snapshot, its first control is applied, time
  // advances dt. An Error (out_of_range, field "step") only if called when done().
  solver::Result<SimStepReport> step();
  // Back to the initial states and step 0; planners reset (the next solves are cold). The same
  // inputs then give the same steps again (up to solve times).
  void reset();
  // The summary so far, with Simulator::run()'s fields and semantics: valid mid-race (a stopped
  // race: steps() steps, log of steps() + 1 entries ending at the current states, stalled only once
  // max_steps is reached, winner and order from who has finished and progress so far). Copies the
  // log.
  SimResult result() const;

  const solver::Track& track() const { return *track_; }
  const std::vector<SimAgent>& agents() const { return agents_; }
  const solver::PlannerOptions& options() const { return options_; }
  const SimOptions& sim_options() const { return sim_; }
  const std::vector<Eigen::VectorXd>& initial_states() const { return initial_; }

 private:
  friend class Simulator;
  SimSession() = default;
  // Collisions and off-track counts of the agents in `active` (those that raced into the current
  // snapshot), added to partial_; offtrack[i] says which agents were counted.
  void check_snapshot(const std::vector<bool>& active, std::vector<bool>* offtrack);
  void finish(SimResult& result) const;  // partial_'s counters -> the summary
  SimResult take_result();  // result() with the log moved out: reset() before stepping again

  std::shared_ptr<const solver::Track> track_;
  std::vector<SimAgent> agents_;
  solver::PlannerOptions options_;
  SimOptions sim_;
  std::vector<std::shared_ptr<const solver::Dynamics>> models_;
  std::vector<std::unique_ptr<solver::Planner>> planners_;
  std::vector<Eigen::VectorXd> initial_;
  std::optional<RacePlant> plant_;  // the realistic plant of the race so far (reset() remakes it)

  // The race so far.
  int steps_ = 0;
  std::vector<Eigen::VectorXd> states_;
  std::vector<double> progress_;  // unwrapped s
  std::vector<solver::TrackFrame> frames_;
  std::vector<bool> racing_;
  SimResult partial_;  // counters, events and log entries of the steps taken (no summary yet)
};

// A whole race at once: a loop over a SimSession.
class Simulator {
 public:
  // Planners are made from `setup` with make_planner for each agent (each its own ego).
  static solver::Result<Simulator> create(std::shared_ptr<const solver::Track> track,
                                          std::vector<SimAgent> agents,
                                          solver::PlannerOptions options, SimOptions sim) {
    return create(std::move(track), std::move(agents), std::move(options), std::move(sim),
                  solver::make_planner);
  }
  // Same with another planner factory; errors as SimSession::create.
  static solver::Result<Simulator> create(std::shared_ptr<const solver::Track> track,
                                          std::vector<SimAgent> agents,
                                          solver::PlannerOptions options, SimOptions sim,
                                          PlannerFactory factory);
  // Runs one race from the initial states. The planners are reset first, so run() can be called
  // again and gives the same result (up to solve times).
  SimResult run();

  const solver::Track& track() const { return session_.track(); }
  const std::vector<SimAgent>& agents() const { return session_.agents(); }
  const solver::PlannerOptions& options() const { return session_.options(); }
  const SimOptions& sim_options() const { return session_.sim_options(); }
  const std::vector<Eigen::VectorXd>& initial_states() const { return session_.initial_states(); }

 private:
  explicit Simulator(SimSession session) : session_(std::move(session)) {}
  SimSession session_;
};

// The grid's initial states for the given agents (deterministic for grid.jitter and seed).
std::vector<Eigen::VectorXd> grid_states(const solver::Track& track,
                                         const std::vector<solver::AgentSpec>& agents,
                                         const GridOptions& grid, std::uint64_t seed);

}  // namespace rapid::sim
