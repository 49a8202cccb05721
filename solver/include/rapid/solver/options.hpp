#pragma once
// Settings shared by every planner of a race. Aggregate with commented defaults; validate() lists
// every field error at once.
#include <string>
#include <vector>

#include "rapid/solver/error.hpp"

namespace rapid::solver {

// The NLP solver of every solve a planner makes: its plan, the soft retry, SE-IBR's rounds and
// the certificate's best responses.
enum class SolverKind {
  ipopt,  // Ipopt 3.11 with MUMPS: the reference (docs/solver_judge.md)
  ipm,    // RAPID's own stage-wise interior-point solver (docs/solver_ipm.md)
};
inline constexpr SolverKind kSolverKinds[] = {SolverKind::ipopt, SolverKind::ipm};
const char* to_string(SolverKind kind);
bool parse_solver_kind(const std::string& text, SolverKind* out);
std::string solver_kind_names();  // "ipopt, ipm": for messages and help texts
// Whether planners solving with `kind` may run on several threads of one process at once. ipm:
// yes (no global or static mutable state; tests/unit/test_planner_threads.cpp, also under
// ThreadSanitizer). Ipopt: no, Debian's Ipopt 3.11 calls MUMPS without a lock and MUMPS is not
// thread-safe (two planners solving at once aborted in DMUMPS_LOAD_INIT): use processes.
constexpr bool thread_safe(SolverKind kind) {
  return kind == SolverKind::ipm;
}

// How RAPID picks the equilibrium it executes among the local generalized Nash equilibria it finds
// (docs/equilibrium.md). A local minimiser of the potential P is a local GNE (the paper's
// Theorem 1); the game usually has several, and the ego may prefer one P does not.
enum class EquilibriumSelection {
  potential,  // the paper: one solve of P from the shifted warm start (equilibrium_starts unused)
  // Solve the hard P from equilibrium_starts starts (the shifted warm start, hold-the-line, cold),
  // certify each; execute the kept candidate with the lowest J^ego (rapid_planner.cpp).
  ego_best,
};
inline constexpr EquilibriumSelection kEquilibriumSelections[] = {EquilibriumSelection::potential,
                                                                  EquilibriumSelection::ego_best};
const char* to_string(EquilibriumSelection selection);
bool parse_equilibrium_selection(const std::string& text, EquilibriumSelection* out);
std::string equilibrium_selection_names();       // "potential, ego_best"
inline constexpr int kMaxEquilibriumStarts = 3;  // warm, hold_line, cold

struct PlannerOptions {
  int horizon = 5;     // T, steps per plan (the paper: 5)
  double dt = 0.1;     // step length [s] (the paper: 0.1)
  double d_min = 0.3;  // collision distance between two agents' centres [m]
  // Planners keep d_min + safety_margin between centres in their plans: what one planner predicts
  // of the others is never exactly what they do, and plans that touch d_min exactly (the
  // attraction term pushes them there) dip below it in closed loop (measured: 0.28 m with no
  // margin). 0.1 m: RAPID against SE-IBR on hairpin (seeds 7 and 11, 12 races each) had 14 and 50
  // collision events with 0.05 m, 2 and 0 with 0.1 m, at equal wins. 0.2 m: the sweep of
  // docs/sweep.md (seeds 11-13, 36 races each): against SE-IBR 0 collision events and 1 ego
  // off-track step instead of 2 and 7, 21 wins instead of 20; against reactive MPC (quadrotors)
  // the same 18/18 overtakes and no collision.
  double safety_margin = 0.2;  // [m]
  // Planners keep their plans this much further inside the track's edges than the agent's radius
  // (the OCP's track rows and its soft retry); the snapshot's own check and the simulator's
  // off-track count use the radius alone, as safety_margin is to d_min. For a plant that follows
  // plans with an error: on the realistic plant (sim/race_plant.hpp) drones planned to the edge
  // flew 4-5 mm past it and half of the ego's plans were soft retries. 0: plans reach the radius.
  double track_margin = 0.0;  // [m]

  // Algorithm 1 (adaptive aggressiveness): alpha = alpha_inactive when
  //   sum_i d(x_ego, x_i)^2 > (N - 1) * active_threshold_m2, else alpha_active.
  // The threshold D compares with a sum of SQUARED distances, so it is in m^2: 2.25 m^2 means
  // "mean distance above 1.5 m", a bit more than one horizon of travel at 2.5 m/s (1.25 m), i.e.
  // agents that cannot meet within the horizon do not attract each other.
  // alpha weighs sum_t d^2 [m^2] against progress [m], so it is in 1/m. 0.1 keeps the attraction's
  // gradient (2 alpha d per step) below the unit gradient of progress at the distances where agents
  // interact (d < 1.5 m over the 3-4 steps a decision affects): it bends paths toward the opponent
  // (blocking, closing in) without making the leader slow down to wait.
  double alpha_active = 0.1;
  double alpha_inactive = 0.0;
  double active_threshold_m2 = 2.25;
  // false: a pair already closer than d_min + safety_margin in the snapshot gets no attraction
  // (alpha_ij = 0 for that pair, the others keep Algorithm 1's alpha). Per-pair weights keep the
  // game a potential game (the pair term is shared); the certificate uses the same weights.
  // true: the paper's single alpha for every pair.
  bool attract_inside_margin = true;

  // Real-time use: wall-time budget of one solve [ms]; 0 = none. Simulations leave it 0 and rely on
  // max_iterations, so a seeded race gives the same result whatever the machine's load.
  double deadline_ms = 0;
  SolverKind solver = SolverKind::ipm;
  int max_iterations = 60;  // iteration cap per solve (either solver)
  // Ipopt's tol. The ipm solver stops at its own test (IpmOptions: the judge's E <= 1e-6), not at
  // this one.
  double tolerance = 1e-6;
  bool warm_start = true;  // shift the previous solution (primal and duals) one step

  // Pairs of agents whose initial distance exceeds d_min + 2 * (v_max * horizon * dt) + this
  // margin cannot meet within the horizon: their collision constraints are not built [m].
  double collision_prune_margin = 0.5;

  // SE-IBR, the paper's baseline (docs/seibr.md). Each step: rounds of best responses, every
  // iterated agent once per round, the ego last, until no plan moves more than seibr_tolerance or
  // seibr_max_rounds.
  int seibr_max_rounds = 3;       // public implementations use 2 to 3 for racing
  double seibr_tolerance = 0.01;  // [m] largest position change in a round that counts as "stopped"
  // Weight of the sensitivity term: 1 is "maximise my progress minus the opponent's" [1].
  double seibr_alpha_s = 1.0;
  // Opponents within this distance of the ego are iterated and enter its sensitivity term;
  // the others are obstacles at constant velocity (the T-RO version's neighbourhood) [m].
  double seibr_neighbourhood = 3.0;

  // RAPID's equilibrium selection (docs/equilibrium.md). The defaults are the sweep's choice by the
  // rule fixed before seed 7 was run (docs/sweep.md).
  EquilibriumSelection equilibrium = EquilibriumSelection::potential;
  int equilibrium_starts = 2;  // ego_best: starts solved, in this order: warm, hold_line, cold

  std::vector<Error> validate() const;
};

}  // namespace rapid::solver
