#pragma once
// The daemon <-> worker protocol (worker.hpp), one typed codec: every message is a struct, and
// its wire form (a frame.hpp frame: JSON header, JSON text body) is written and read only here.
// The worker is this same executable, so both ends are built from this file; a message either
// side cannot read is an internal error, never a crash.
#include <cstdint>
#include <optional>
#include <string>
#include <variant>
#include <vector>

#include "api_error.hpp"
#include "frame.hpp"
#include "json_in.hpp"
#include "race_engine.hpp"
#include "race_json.hpp"
#include "rapid/sim/tournament.hpp"

namespace rapid::server::wire {

// Daemon -> worker.
struct OpenRace {
  std::string race;
  Json definition;         // race_def_json (checked by the daemon already)
  std::string track_json;  // the track in our JSON format (io::track_to_json)
};
struct CloseRace {
  std::string race;
};
struct Plan {
  std::string race;
  PlanCall call;
  std::int64_t queued_ns =
      0;  // CLOCK_MONOTONIC when the request arrived: the deadline counts from it
  // The worker skips the plan (an overloaded reply, skipped) when it would start it later.
  std::optional<std::int64_t> start_by_ns;
};
struct Simulate {
  std::string race;
  std::string action;
  std::optional<bool> realtime;
};
struct SimStateQuery {
  std::string race;
};
// `rapid tournament --jobs N` with Ipopt: races of one tournament, run one after another
// (sim::run_races: one worker, one process, one MUMPS), answered with their records; a RaceDone
// after each race.
struct RunRaces {
  std::string track_json;          // io::track_to_json
  sim::TournamentOptions options;  // as run (sim::resolved); io::tournament_options_json
  std::vector<int> races;          // indices, run in this order
};
using Request = std::variant<OpenRace, CloseRace, Plan, Simulate, SimStateQuery, RunRaces>;

// Worker -> daemon: the answer to request `id` (answers come in request order).
struct Reply {
  std::uint64_t id = 0;
  std::optional<ApiError> error;  // none: ok
  bool skipped = false;           // a Plan not started by its start_by_ns
  bool not_open = false;          // the worker does not hold the race (it was restarted)
  PlanAnswer plan;                // a Plan's answer (its body is the API's answer)
  Json state;                     // Simulate's and SimStateQuery's answer
  // RunRaces's answer, in the order asked (io::race_records_json on the wire: bitwise).
  std::optional<std::vector<sim::RaceRecord>> records;
};
// Worker -> daemon, unsolicited: a simulation's events.
struct Event {
  std::string race;
  SimEvent event;
};
// Worker -> daemon, unsolicited, while it answers a RunRaces: race `race` is finished.
struct RaceDone {
  int race = 0;
};

Frame encode(std::uint64_t id, const Request& request);
Frame encode(const Reply& reply);
Frame encode(const Event& event);
Frame encode(const RaceDone& done);

// The worker's side. An ApiError (500 internal) when the frame is not a request.
Expected<std::pair<std::uint64_t, Request>> decode_request(const Frame& frame);
// The id of a request decode_request could not read (0 when even that is unreadable), so that
// its error reply still reaches the caller waiting for it.
std::uint64_t request_id(const Frame& frame);
// The daemon's side: a reply or an event, or nullopt for a frame that is neither.
using FromWorker = std::variant<Reply, Event, RaceDone>;
std::optional<FromWorker> decode_from_worker(const Frame& frame);

}  // namespace rapid::server::wire
