#pragma once
// A solver worker process, for the races whose solver cannot share a process: MUMPS as Debian
// builds it (under Ipopt) is not thread-safe, so races solved with Ipopt are planned in worker
// processes (`rapid worker`, spawned by worker_pool.hpp), each single-threaded. A worker holds
// those races' RaceEngines (planners with their warm starts, live simulations) and answers the
// daemon's requests in order; simulation events flow back unsolicited. The same worker runs a
// share of a tournament's races for `rapid tournament --jobs N` with Ipopt (RunRaces, from
// tournament_workers.hpp's pool): sim::run_races, a RaceDone after each race, then the records.
// The messages are worker_protocol.hpp's.
namespace rapid::server {

// Runs the worker loop on `fd` until the daemon closes it; returns the process exit code.
int run_worker(int fd);

}  // namespace rapid::server
