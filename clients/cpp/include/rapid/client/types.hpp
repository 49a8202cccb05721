#pragma once
// Plain value types of the daemon's public API, version 1 (docs/api.md). Nothing here knows JSON
// or sockets. Units as the API has them: metres, seconds, radians, m/s; solve times in ms.
// States are in the race frame (the track's coordinates): dubins [px, py, v, theta], quadrotor
// [px, py, pz, roll, pitch, yaw].
#include <array>
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <variant>
#include <vector>

namespace rapid::client {

// An error answer of the daemon ({"error": {code, message, field}} with its HTTP status), or a
// transport failure seen by the client (status 0, codes below).
struct Error {
  int status = 0;       // HTTP status; 0 when no HTTP answer was received (transport) or WebSocket
  std::string code;     // docs/api.md's error table, or a client code (below)
  std::string message;  // human-readable
  std::string field;    // JSON path of the offending input, or empty
  std::string body;     // the raw answer text, when there was one
  // A refusal under load (429 too_many_requests, 503 overloaded): the daemon's estimate of when a
  // retry may be served [ms] (HTTP also sends it as Retry-After, whole seconds); 0 when none.
  double retry_after_ms = 0;

  // Client-side codes (status 0): the daemon never sends these.
  static constexpr const char* connection_failed = "connection_failed";  // resolve/connect failed
  static constexpr const char* timeout = "timeout";  // no (complete) answer in time
  static constexpr const char* connection_closed = "connection_closed";  // peer closed mid-request
  static constexpr const char* bad_response = "bad_response";  // an answer that is not the API's

  bool is_transport() const {
    return status == 0 &&
           (code == connection_failed || code == timeout || code == connection_closed);
  }
  std::string to_string() const;
};

// A value or an Error; never throws on access misuse in release builds (asserts in debug).
template <class T>
class Result {
 public:
  Result(T value) : v_(std::move(value)) {}      // NOLINT: implicit by design
  Result(Error error) : v_(std::move(error)) {}  // NOLINT
  bool ok() const { return v_.index() == 0; }
  explicit operator bool() const { return ok(); }
  T& value() & { return std::get<0>(v_); }
  const T& value() const& { return std::get<0>(v_); }
  T&& value() && { return std::get<0>(std::move(v_)); }
  const Error& error() const { return std::get<1>(v_); }
  T* operator->() { return &value(); }
  const T* operator->() const { return &value(); }
  T& operator*() { return value(); }
  const T& operator*() const { return value(); }

 private:
  std::variant<T, Error> v_;
};

using State = std::vector<double>;
using States = std::map<std::string, State>;

struct Health {
  std::string status;
  int workers = 0;
  int races = 0;
};

struct ModelInfo {
  int nx = 0, nu = 0;
  std::vector<std::string> state, control;  // names of the entries
  std::map<std::string, double> defaults;   // v_max, v_min, a_min, a_max, omega_max, radius
};

struct Info {
  std::string name, version, api;
  std::map<std::string, ModelInfo> models;
  std::vector<std::string> planners;
  std::map<std::string, double> limits;
  std::map<std::string, double> planner_defaults;  // booleans as 0 / 1
  std::map<std::string, double> simulation_defaults;
};

struct TrackSummary {
  std::string name;
  bool builtin = false, closed = false;
  double length = 0;
};

struct TrackLine {
  double s = 0;
  std::array<double, 2> left{}, right{};
};

struct Track {
  TrackSummary summary;
  double start_s = 0, finish_s = 0;
  int laps = 1;
  std::array<double, 4> bbox{};  // xmin, ymin, xmax, ymax
  std::vector<double> s;
  std::vector<std::array<double, 2>> centerline;
  std::vector<double> w_left, w_right;
  TrackLine start, finish;
};

struct AgentSpec {
  std::string id;
  std::string model = "quadrotor";     // dubins | quadrotor
  std::optional<std::string> planner;  // rapid (daemon default) | reactive | seibr
  std::optional<double> v_max, v_min, a_min, a_max, omega_max, radius;
  std::optional<State> initial_state;
};

// Planner options of a race; unset fields take the daemon's defaults (GET /api/v1/info).
struct PlannerOptions {
  std::optional<int> horizon, max_iterations, seibr_max_rounds, equilibrium_starts;
  std::optional<std::string> equilibrium;  // potential | ego_best (RAPID's equilibrium selection)
  std::optional<double> dt, d_min, safety_margin, track_margin, alpha_active, alpha_inactive,
      active_threshold_m2, deadline_ms, tolerance, collision_prune_margin, seibr_alpha_s,
      seibr_neighbourhood, seibr_tolerance;
  std::optional<bool> warm_start;
};

struct SimulationOptions {
  std::optional<int> max_steps;
  std::optional<std::int64_t> seed;
  std::optional<double> grid_jitter;
};

struct RaceDefinition {
  std::string track;
  std::vector<AgentSpec> agents;
  PlannerOptions planner;
  SimulationOptions simulation;
};

struct RaceSummary {
  std::string race_id, track;
  std::vector<std::string> agents;
  std::int64_t created = 0;  // ms since the epoch
  std::int64_t plans_served = 0;
  std::string simulation;  // idle | running | paused | finished | stopped
};

struct Race {
  RaceSummary summary;
  RaceDefinition definition;  // every default filled in by the daemon
};

struct PlanRequest {
  double stamp = 0;                // the snapshot's time (e.g. the mocap time stamp) [s]
  States states;                   // agent id -> state; an agent left out has left the race
  std::optional<std::string> ego;  // default: the race's first agent
  bool certify = false;
  std::optional<double> deadline_ms;
};

struct Trajectory {
  std::vector<State> states;    // horizon + 1 rows, the first is the sent state
  std::vector<State> controls;  // horizon rows
};

struct Progress {
  double s = 0;
  int lap = 0;
  double e = 0;
};

struct NashGap {
  double max = 0;
  bool certified = false;  // every warm best response converged and max < tolerance
  std::map<std::string, double> per_agent;
};

// RAPID with planner.equilibrium ego_best: what the selection chose.
struct EquilibriumChoice {
  std::string chosen;  // none (today's plan) | warm | hold_line | cold
  int kept = 0;        // candidates kept (converged, certified)
  double selection_ms = 0;
};

struct PlanResponse {
  double stamp = 0;
  std::string ego, planner;
  std::string
      status;  // solved | solved_relaxed | fallback_iterate | fallback_shifted | fallback_brake
  bool fallback = false;
  std::string reason;  // none | time_limit | iteration_limit | infeasible | solver_error | ...
  std::string solver;  // the race's planner.solver: ipopt | ipm
  std::string solver_status;  // that solver's own status
  double alpha = 0, solve_ms = 0;
  int iterations = 0;
  double constraint_violation = 0, plan_violation = 0;
  std::map<std::string, Progress> progress;
  std::map<std::string, Trajectory> plans;
  std::optional<NashGap> nash_gap;
  std::optional<EquilibriumChoice> equilibrium;
};

struct SimulateRequest {
  std::string action;  // start | pause | step | reset | stop
  std::optional<bool> realtime;
};

struct SimulationState {
  std::string state;  // idle | running | paused | finished | stopped
  std::int64_t step = 0;
  double time = 0;
  bool realtime = false;
  std::optional<std::string> result_json;  // the result (docs/race_log.md fields), raw JSON
};

// A message of the WebSocket stream in watch mode (plan_served, sim_step, sim_state, sim_reset,
// race_deleted, error). The common fields are decoded; the whole message is kept as JSON text.
struct StreamEvent {
  std::string type;
  std::int64_t seq = -1;  // -1 when the message has none
  bool replay = false;
  std::optional<Error> error;  // for type "error"
  std::string json;
};

}  // namespace rapid::client
