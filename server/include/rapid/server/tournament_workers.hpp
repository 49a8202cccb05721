#pragma once
// `rapid tournament --jobs N` when a planner solves with Ipopt (MUMPS is not thread-safe, so not
// threads): the races in N solver worker processes, the daemon's own (`rapid worker`, the
// WorkerPool of server/src/worker_pool.hpp, the RunRaces message of worker_protocol.hpp).
#include <memory>
#include <vector>

#include "rapid/sim/tournament.hpp"
#include "rapid/solver/error.hpp"
#include "rapid/solver/track.hpp"

namespace rapid::server {

// The given races of sim::resolved(options) (all of them, or a shard's: sim::shard_races):
// worker j runs races[j], races[j + N], races[j + 2N], ... one after another (sim::run_races),
// records merged by race index. Races are independent and
// seeded from (seed, race), so the records are run_races's in one process (solve times aside).
// `progress` is called once per finished race (done increasing, one call at a time) from the
// pool's threads. Must run in the `rapid` executable (it spawns itself). Errors: a worker that
// died or could not start is an io_error (field "jobs") naming it and its races, not retried (a
// tournament is the same races or none; the other workers are stopped); a worker's bad-input
// Error keeps its code, message and field.
solver::Result<std::vector<sim::RaceRecord>> run_races_in_workers(
    std::shared_ptr<const solver::Track> track, const sim::TournamentOptions& options,
    const std::vector<int>& races, int jobs, const sim::TournamentProgress& progress = {});

}  // namespace rapid::server
