#pragma once
// Internal: RAPID's equilibrium selection (PlannerOptions::equilibrium, docs/equilibrium.md). The
// potential P has several local minimisers, each a local generalized Nash equilibrium (the
// paper's Theorem 1); which one a solve finds depends on its start. ego_best solves the hard P
// from several starts, keeps the candidates that are certified equilibria and executes the one
// the ego likes best (its own cost J^ego), not the one P likes best.
#include <vector>

#include "ocp_problem.hpp"
#include "rapid/solver/planner.hpp"

namespace rapid::solver::detail {

// Two candidates whose J^ego differ by less than this are a tie [m of progress]: the solves stop
// at 1e-6 relative, the certificate's best responses at 1e-8, and J^ego's progress term is
// projected on the track; 1e-3 m is far above their noise and far below a racing difference.
inline constexpr double kEgoCostTieTolerance = 1e-3;

// The candidate to execute: among the kept ones, the lowest ego_cost; within kEgoCostTieTolerance
// of it, the warm start's if it is among them, else the lowest potential (then the earlier
// start). -1 when none is kept (the caller executes today's plan).
int choose_candidate(const std::vector<EquilibriumCandidate>& candidates);

// Hold-the-line start of `problem` (hints set: s_hint[0] is each agent's progress now): the ego
// follows the track (the progress of its cold guess) at a constant lateral offset e_0, its own
// now, or it covers the line of the nearest opponent behind it within `near` (that opponent's
// offset now); every
// opponent that may meet it (within `near` of it now) is placed, at each step, at the safety
// distance `gap` behind it on that line when the opponent is behind now, else beside it (on the
// opponent's side, or the other when that is off the track). Others keep their cold guess. A
// primal start only (no duals): the solve is cold from it.
OcpSolution hold_line_start(const OcpProblem& problem, int ego_k, double gap, double near);

// Every agent's cold guess (track following towards v_max), no duals.
OcpSolution cold_start(const OcpProblem& problem);

}  // namespace rapid::solver::detail
