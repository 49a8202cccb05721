#include "rapid/server/tournament_workers.hpp"

#include <algorithm>
#include <chrono>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include "rapid/io/track_files.hpp"
#include "worker_pool.hpp"
#include "worker_protocol.hpp"

namespace rapid::server {

namespace {

// A worker's share takes as long as its races do: no timeout (a year stands in for none).
constexpr std::chrono::hours kNoTimeout{24 * 365};

std::string race_list(const std::vector<int>& races) {
  std::string out;
  for (std::size_t k = 0; k < races.size(); ++k) {
    if (k == 6 && races.size() > 7) return out + ", ... (" + std::to_string(races.size()) + ")";
    out += (k ? ", " : "") + std::to_string(races[k]);
  }
  return out;
}

solver::Error to_solver(const ApiError& e) {
  if (e.status == 400)
    return solver::make_error(solver::ErrorCode::invalid_argument, e.message, e.field);
  if (e.status == 422)
    return solver::make_error(solver::ErrorCode::out_of_range, e.message, e.field);
  return solver::make_error(solver::ErrorCode::io_error, e.message, e.field);
}

// Why worker j's share has no records.
solver::Error share_failure(int j, int jobs, int pid, const std::vector<int>& races,
                            const Expected<wire::Reply>& reply) {
  const std::string who = "worker " + std::to_string(j + 1) + " of " + std::to_string(jobs) +
                          (pid > 0 ? " (pid " + std::to_string(pid) + ")" : "") + ", races " +
                          race_list(races);
  if (reply && !reply->records) {
    return solver::make_error(solver::ErrorCode::io_error, who + ": answered no records", "jobs");
  }
  if (reply.error().code == "worker_restarted") {
    return solver::make_error(solver::ErrorCode::io_error,
                              who + ": " +
                                  (pid > 0 ? "died before it answered" : "could not be started") +
                                  " (not retried: the tournament would not be the same races)",
                              "jobs");
  }
  solver::Error e = to_solver(reply.error());
  if (e.code == solver::ErrorCode::io_error) e.message = who + ": " + e.message;
  return e;
}

}  // namespace

solver::Result<std::vector<sim::RaceRecord>> run_races_in_workers(
    std::shared_ptr<const solver::Track> track, const sim::TournamentOptions& options,
    const std::vector<int>& races, int jobs, const sim::TournamentProgress& progress) {
  const sim::TournamentOptions o = sim::resolved(options);
  const std::string exe = self_exe();
  if (exe.empty()) {
    return solver::make_error(solver::ErrorCode::io_error,
                              "cannot find this executable (/proc/self/exe) to start workers",
                              "jobs");
  }
  std::mutex mutex;  // progress and the first failure
  int done = 0;
  std::optional<solver::Error> failure;
  WorkerPool pool(jobs, exe, 1, {}, {}, [&](int, const wire::RaceDone&) {
    std::lock_guard lock(mutex);
    ++done;
    if (progress) progress(done, static_cast<int>(races.size()));
  });

  const std::string track_json = io::track_to_json(*track);
  std::vector<std::vector<sim::RaceRecord>> shares(static_cast<std::size_t>(jobs));
  std::vector<std::thread> callers;
  for (int j = 0; j < jobs; ++j) {
    callers.emplace_back([&, j] {
      wire::RunRaces request{track_json, o, {}};
      for (std::size_t k = static_cast<std::size_t>(j); k < races.size();
           k += static_cast<std::size_t>(jobs)) {
        request.races.push_back(races[k]);
      }
      const int pid = pool.pid(j);
      auto reply = pool.call(j, request, kNoTimeout);
      {
        std::lock_guard lock(mutex);
        if (reply && reply->records) {
          shares[static_cast<std::size_t>(j)] = std::move(*reply->records);
          return;
        }
        if (failure) return;  // the first failure is the one to report; the rest follow from it
        failure = share_failure(j, jobs, pid, request.races, reply);
      }
      // Do not wait for the other workers' races: they are of no use now.
      pool.shutdown(true);
    });
  }
  for (auto& t : callers) t.join();
  pool.shutdown(failure.has_value());
  if (failure) return *failure;

  std::vector<sim::RaceRecord> all;
  for (auto& share : shares) {
    for (auto& r : share) all.push_back(std::move(r));
  }
  std::sort(all.begin(), all.end(), [](const auto& a, const auto& b) { return a.race < b.race; });
  return all;
}

}  // namespace rapid::server
