#pragma once
// The control loop: poses in, one snapshot to the daemon per period, each controlled drone's next
// waypoint out, with the safety rules of hardware_adapter/README.md applied on every period.
// step(now) is one period at adapter time `now` (monotonic seconds); run() paces it in real time.
// Every decision carries its reason and is logged (spdlog): transitions at info/warn, each
// period's per-drone decision at debug.
#include <atomic>
#include <chrono>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "rapid/adapter/config.hpp"
#include "rapid/adapter/estimator.hpp"
#include "rapid/adapter/geometry.hpp"
#include "rapid/adapter/mocap.hpp"
#include "rapid/adapter/sink.hpp"
#include "rapid/client/types.hpp"

namespace rapid::adapter {

// The daemon as the loop sees it (a Client in production, a fake in the safety tests).
class PlanService {
 public:
  virtual ~PlanService() = default;
  virtual client::Result<client::PlanResponse> plan(const client::PlanRequest& request,
                                                    std::chrono::milliseconds timeout) = 0;
};

enum class Phase { idle, takeoff, racing, landing, landed, emergency };
const char* to_string(Phase phase);

enum class Action { none, follow, hold, land, emergency };
const char* to_string(Action action);

struct Decision {
  std::string id;
  Action action = Action::none;
  std::string reason;                // a stable phrase (logged at info/warn when it changes)
  std::string detail;                // the numbers of this period (logged at debug)
  std::optional<Waypoint> waypoint;  // what was sent this period (mocap frame)
};

struct LoopStats {
  long periods = 0;
  long setpoints = 0;
  long plans_ok = 0, plans_failed = 0, plans_fallback = 0, fallback_rejected = 0;
  long clamped = 0, step_limited = 0, holds = 0;
};

class ControlLoop {
 public:
  // The track (corridor for the geofence, finish_s) comes from the daemon's GET /tracks/{name}.
  ControlLoop(AdapterConfig config, const client::Track& track, MocapSource* source,
              WaypointSink* sink, PlanService* planner);

  // One period. Returns false once every controlled drone is down (landed or emergency).
  bool step(double now);
  // Paces step() at config.rate_hz until done; checks stop/emergency requests every 10 ms.
  void run(const std::atomic<int>& stop_requests, const std::atomic<bool>& emergency_request);

  void request_land(const std::string& reason);  // all controlled drones
  void emergency(const std::string& reason);     // at once: sink.emergency(), nothing more sent

  Phase phase() const { return phase_; }
  const std::vector<Decision>& last_decisions() const { return decisions_; }
  const LoopStats& stats() const { return stats_; }
  // Per controlled drone: finished the race (by the daemon's progress).
  bool finished(const std::string& id) const;
  const std::map<std::string, AgentEstimator>& estimators() const { return estimators_; }

 private:
  struct Controlled {
    std::string id, frame;
    bool landing = false, finished = false;
    std::string land_reason;
    // After the finish: fly to its own landing slot on the finish line, then land (so no two
    // drones land on the same spot); stays in the snapshot while airborne, an obstacle to others.
    std::optional<Vec3> park;
    double park_since = 0;
    std::optional<Vec3> last_sent;  // track frame: the last waypoint sent, safe by construction
  };
  void ingest(double now);
  void race_period(double now);
  void set_phase(Phase p, const std::string& reason);
  const AgentConfig* agent(const std::string& id) const;
  void land(Controlled& c, const std::string& reason);
  Decision hold(Controlled& c, const std::string& reason, const std::string& detail);
  Decision follow(Controlled& c, Vec3 target_track, const std::string& reason,
                  const std::string& detail);
  void send(Controlled& c, const Vec3& target_track, Decision* d);
  void record(const Decision& d);
  double mocap_age(const std::string& id, double now) const;
  // Another airborne agent within the clearance of the straight way from `from` to `to` (a
  // finished drone's way to its landing slot), if any.
  // Another drone (flying or down) within `clearance` of p in the plane: its id.
  std::optional<std::string> crowding(const std::string& id, const Pose& p, double clearance) const;
  std::optional<std::string> in_the_way(const std::string& id, const Pose& from,
                                        const Vec3& to) const;
  std::optional<std::string> observed_stale(double now, double limit) const;

  AdapterConfig config_;
  Transform2D frame_;
  Geofence fence_;
  std::vector<Vec3> park_slots_;  // per controlled drone, track frame
  double finish_s_ = 0;
  int finish_laps_ = 1;
  bool closed_track_ = false;
  MocapSource* source_;
  WaypointSink* sink_;
  PlanService* planner_;

  Phase phase_ = Phase::idle;
  double now_ = 0, phase_since_ = 0, race_start_ = 0, last_land_ = 0;
  std::vector<Pose> poses_;
  double last_plan_ok_ = -1;  // adapter time of the last usable plan
  std::vector<Controlled> controlled_;
  std::map<std::string, AgentEstimator> estimators_;  // by agent id
  std::map<std::string, std::string> frame_to_id_;
  std::map<std::string, double> received_;  // by agent id: adapter time of last pose
  std::map<std::string, client::Progress> progress_;
  std::vector<Decision> decisions_;
  std::map<std::string, std::string> last_reason_;  // to log changes at info
  LoopStats stats_;
};

}  // namespace rapid::adapter
