#include "rapid/adapter/control_loop.hpp"

#include <algorithm>
#include <cmath>
#include <thread>

#include <spdlog/spdlog.h>

namespace rapid::adapter {

namespace {
// Two drones' radius (0.15 m each) and a margin for the lag between waypoint and drone: what a
// finished drone keeps from the others on its way to its landing slot and where it lands.
constexpr double kDroneClearance = 0.45;
// A finished drone lands at its slot, or this long after it finished wherever it is (if no other
// drone is within kDroneClearance there), or at kParkLimitS wherever it is [s].
constexpr double kParkTimeoutS = 5.0;
constexpr double kParkLimitS = 20.0;

std::string fmt_s(double s) {
  return fmt::format("{:.2f} s", s);
}
}  // namespace

const char* to_string(Phase p) {
  switch (p) {
    case Phase::idle:
      return "idle";
    case Phase::takeoff:
      return "takeoff";
    case Phase::racing:
      return "racing";
    case Phase::landing:
      return "landing";
    case Phase::landed:
      return "landed";
    case Phase::emergency:
      return "emergency";
  }
  return "?";
}

const char* to_string(Action a) {
  switch (a) {
    case Action::none:
      return "none";
    case Action::follow:
      return "follow";
    case Action::hold:
      return "hold";
    case Action::land:
      return "land";
    case Action::emergency:
      return "emergency";
  }
  return "?";
}

ControlLoop::ControlLoop(AdapterConfig config, const client::Track& track, MocapSource* source,
                         WaypointSink* sink, PlanService* planner)
    : config_(std::move(config)),
      frame_(config_.frame),
      fence_(track.centerline, track.w_left, track.w_right, config_.safety.geofence_margin_m,
             config_.safety.z_min, config_.safety.z_max),
      finish_s_(track.finish_s),
      finish_laps_(track.laps),
      closed_track_(track.summary.closed),
      source_(source),
      sink_(sink),
      planner_(planner) {
  for (const auto& a : config_.agents) {
    estimators_[a.id] = AgentEstimator(a.heading == "velocity", config_.velocity_tau_s);
    frame_to_id_[a.mocap_frame] = a.id;
    if (a.controlled) {
      Controlled c;
      c.id = a.id;
      c.frame = a.mocap_frame;
      controlled_.push_back(std::move(c));
    }
  }
  // Landing slots spread along the finish line (and 0.25 m past it on an open track).
  const double n = static_cast<double>(controlled_.size());
  const auto& fl = track.finish;
  double dx = 0, dy = 0;
  if (!track.summary.closed && track.centerline.size() >= 2) {
    const auto& a = track.centerline[track.centerline.size() - 2];
    const auto& b = track.centerline.back();
    const double len = std::hypot(b[0] - a[0], b[1] - a[1]);
    if (len > 0) dx = 0.25 * (b[0] - a[0]) / len, dy = 0.25 * (b[1] - a[1]) / len;
  }
  for (std::size_t k = 0; k < controlled_.size(); ++k) {
    const double f = (static_cast<double>(k) + 1.0) / (n + 1.0);
    park_slots_.push_back({fl.left[0] + f * (fl.right[0] - fl.left[0]) + dx,
                           fl.left[1] + f * (fl.right[1] - fl.left[1]) + dy, config_.altitude_m});
  }
  spdlog::info("adapter: {} controlled, {} observed, {} Hz, source {}, sink {}", controlled_.size(),
               config_.agents.size() - controlled_.size(), config_.rate_hz, source_->kind(),
               sink_->kind());
}

const AgentConfig* ControlLoop::agent(const std::string& id) const {
  for (const auto& a : config_.agents)
    if (a.id == id) return &a;
  return nullptr;
}

std::optional<std::string> ControlLoop::crowding(const std::string& id, const Pose& p,
                                                 double clearance) const {
  for (const auto& [other, e] : estimators_) {
    if (other == id || !e.has_pose()) continue;
    const Pose& q = e.pose();
    if (std::hypot(q.x - p.x, q.y - p.y) < clearance) return other;
  }
  return std::nullopt;
}

std::optional<std::string> ControlLoop::in_the_way(const std::string& id, const Pose& from,
                                                   const Vec3& to) const {
  const double dx = to.x - from.x, dy = to.y - from.y;
  const double len2 = dx * dx + dy * dy;
  for (const auto& [other, e] : estimators_) {
    if (other == id || !e.has_pose()) continue;
    const Pose& q = e.pose();
    if (q.z < 0.5 * config_.safety.z_min) continue;  // down: nothing to fly into
    const double t =
        len2 > 0 ? std::clamp(((q.x - from.x) * dx + (q.y - from.y) * dy) / len2, 0.0, 1.0) : 0.0;
    // t == 0: the other drone is behind (or beside) where this one starts; moving on takes it
    // no closer.
    const double gap = std::hypot(from.x + t * dx - q.x, from.y + t * dy - q.y);
    if (t > 0.0 && gap < kDroneClearance) return other;
  }
  return std::nullopt;
}

bool ControlLoop::finished(const std::string& id) const {
  for (const auto& c : controlled_)
    if (c.id == id) return c.finished;
  return false;
}

void ControlLoop::set_phase(Phase p, const std::string& reason) {
  if (p == phase_) return;
  spdlog::info("phase {} -> {}: {}", to_string(phase_), to_string(p), reason);
  phase_ = p;
  phase_since_ = now_;
}

void ControlLoop::ingest(double now) {
  poses_.clear();
  source_->poll(now, &poses_);
  for (const auto& p : poses_) {
    auto it = frame_to_id_.find(p.frame);
    if (it == frame_to_id_.end()) continue;  // someone else's rigid body
    const Vec3 t = frame_.to_track({p.x, p.y, p.z});
    Pose tp = p;
    tp.x = t.x;
    tp.y = t.y;
    tp.yaw = frame_.yaw_to_track(p.yaw);
    estimators_[it->second].update(tp);
    received_[it->second] = now;
  }
}

double ControlLoop::mocap_age(const std::string& id, double now) const {
  auto it = received_.find(id);
  return it == received_.end() ? 1e9 : now - it->second;
}

std::optional<std::string> ControlLoop::observed_stale(double now, double limit) const {
  for (const auto& a : config_.agents)
    if (!a.controlled && mocap_age(a.id, now) > limit) return a.id;
  return std::nullopt;
}

void ControlLoop::record(const Decision& d) {
  const std::string key = std::string(to_string(d.action)) + ": " + d.reason;
  auto& last = last_reason_[d.id];
  if (last != key) {
    const auto level = d.action == Action::follow ? spdlog::level::info : spdlog::level::warn;
    spdlog::log(level, "{} {} ({}){}", d.id, key, d.detail, last.empty() ? "" : " was " + last);
    last = key;
  } else {
    spdlog::debug("{} {} ({})", d.id, key, d.detail);
  }
  decisions_.push_back(d);
}

void ControlLoop::send(Controlled& c, const Vec3& target, Decision* d) {
  const Vec3 m = frame_.to_mocap(target);
  Waypoint w{m.x, m.y, m.z, config_.yaw_deg};
  sink_->send(c.frame, w);
  ++stats_.setpoints;
  c.last_sent = target;
  d->waypoint = w;
}

Decision ControlLoop::hold(Controlled& c, const std::string& reason, const std::string& detail) {
  Decision d{c.id, Action::hold, reason, detail, std::nullopt};
  ++stats_.holds;
  if (c.last_sent) send(c, *c.last_sent, &d);
  return d;
}

Decision ControlLoop::follow(Controlled& c, Vec3 target, const std::string& reason,
                             const std::string& detail) {
  Decision d{c.id, Action::follow, reason, detail, std::nullopt};
  target.z = config_.altitude_m;
  bool clamped = false, limited = false, clamped2 = false;
  target = fence_.clamp(target, &clamped);
  if (c.last_sent) target = limit_step(*c.last_sent, target, config_.safety.max_step_m, &limited);
  target = fence_.clamp(target, &clamped2);
  if (clamped || clamped2) {
    ++stats_.clamped;
    d.detail += "; clamped to the geofence";
  }
  if (limited) {
    ++stats_.step_limited;
    d.detail += fmt::format("; step limited to {} m", config_.safety.max_step_m);
  }
  send(c, target, &d);
  return d;
}

void ControlLoop::land(Controlled& c, const std::string& reason) {
  if (c.landing) return;
  c.landing = true;
  c.land_reason = reason;
  last_land_ = now_;
  // The sink stops streaming (notify_setpoints_stop) before the high-level land.
  const bool ok = sink_->land({c.frame}, config_.land_duration_s);
  record({c.id, Action::land, reason, ok ? "land sent" : "land command failed", std::nullopt});
  if (!ok) spdlog::error("{}: the land command failed", c.id);
}

void ControlLoop::request_land(const std::string& reason) {
  if (phase_ == Phase::landed || phase_ == Phase::emergency) return;
  if (phase_ == Phase::idle) {
    set_phase(Phase::landed, reason + " (never took off)");
    return;
  }
  for (auto& c : controlled_) land(c, reason);
  set_phase(Phase::landing, reason);
}

void ControlLoop::emergency(const std::string& reason) {
  if (phase_ == Phase::emergency) return;
  spdlog::critical("EMERGENCY STOP: {}", reason);
  sink_->emergency();
  for (auto& c : controlled_) record({c.id, Action::emergency, reason, "motors off", std::nullopt});
  set_phase(Phase::emergency, reason);
}

bool ControlLoop::step(double now) {
  now_ = now;
  decisions_.clear();
  ++stats_.periods;
  if (phase_ == Phase::landed || phase_ == Phase::emergency) return false;
  ingest(now);
  switch (phase_) {
    case Phase::idle: {
      for (const auto& a : config_.agents)
        if (!estimators_[a.id].has_pose()) {
          if (stats_.periods % static_cast<long>(config_.rate_hz) == 1)
            spdlog::info("waiting for mocap of {} ({})", a.id, a.mocap_frame);
          return true;
        }
      std::vector<std::string> frames;
      for (auto& c : controlled_) {
        const Pose& p = estimators_[c.id].pose();
        bool clamped = false;
        c.last_sent = fence_.clamp({p.x, p.y, config_.altitude_m}, &clamped);
        frames.push_back(c.frame);
        if (clamped)
          spdlog::warn("{} starts outside the geofence: its hold point is clamped", c.id);
      }
      if (!sink_->takeoff(frames, config_.altitude_m, config_.takeoff_duration_s)) {
        emergency("the takeoff command failed");
        return false;
      }
      set_phase(Phase::takeoff,
                fmt::format("every agent seen by mocap; takeoff to {} m", config_.altitude_m));
      return true;
    }
    case Phase::takeoff:
      for (auto& c : controlled_)
        if (mocap_age(c.id, now) > config_.safety.mocap_land_s) {
          request_land(c.id + ": mocap stale during takeoff");
          return true;
        }
      if (now - phase_since_ >= config_.takeoff_duration_s) {
        race_start_ = now;
        last_plan_ok_ = now;
        set_phase(Phase::racing, "takeoff done");
      }
      return true;
    case Phase::racing:
      race_period(now);
      return true;
    case Phase::landing:
      for (auto& c : controlled_)
        decisions_.push_back({c.id, Action::land, c.land_reason, "landing", std::nullopt});
      if (now - last_land_ >= config_.land_duration_s) set_phase(Phase::landed, "land time over");
      return phase_ != Phase::landed;
    default:
      return false;
  }
}

void ControlLoop::race_period(double now) {
  const auto wall_start = std::chrono::steady_clock::now();
  const SafetyConfig& s = config_.safety;
  if (now - race_start_ > s.max_duration_s) {
    request_land(fmt::format("max_duration_s ({}) reached", s.max_duration_s));
    return;
  }
  if (auto id = observed_stale(now, s.mocap_land_s)) {
    request_land("observed " + *id + ": mocap stale beyond mocap_land_s");
    return;
  }
  const auto obs_hold = observed_stale(now, s.mocap_hold_s);

  // The snapshot: every agent still racing, at its last pose, stamped with the newest mocap stamp.
  client::PlanRequest req;
  for (const auto& a : config_.agents) {
    const auto& e = estimators_[a.id];
    bool done = false;  // finished and down: out of the race
    for (const auto& c : controlled_)
      if (c.id == a.id && c.finished && e.pose().z < 0.5 * s.z_min) done = true;
    if (done) continue;
    req.states[a.id] = e.state(a.model);
    req.stamp = std::max(req.stamp, e.pose().stamp);
  }

  bool wanted_plan = false;
  for (auto& c : controlled_) {
    if (c.landing) {
      decisions_.push_back({c.id, Action::land, c.land_reason, "landing", std::nullopt});
      continue;
    }
    if (!c.park) wanted_plan = true;
    const double age = mocap_age(c.id, now);
    if (age > s.mocap_land_s) {
      land(c, "mocap stale beyond mocap_land_s");
      continue;
    }
    if (age > s.mocap_hold_s) {
      record(hold(c, "mocap stale", "last pose " + fmt_s(age) + " ago"));
      continue;
    }
    if (c.park) {
      const Pose& p = estimators_[c.id].pose();
      const double d = std::hypot(p.x - c.park->x, p.y - c.park->y);
      // At its slot, or 5 s after it finished wherever it is unless another drone is close there
      // (the slots are further apart than kDroneClearance), or 20 s after, wherever it is.
      const bool timed_out =
          now - c.park_since > kParkTimeoutS && !crowding(c.id, p, kDroneClearance);
      if (d < 0.1 || timed_out || now - c.park_since > kParkLimitS) {
        land(c, "finished the race");
      } else if (auto in_way = in_the_way(c.id, p, *c.park)) {
        // Two finished drones on each other's way (they crossed the line side by side and the
        // nearest free slots lie across each other's path; each held for the other until the
        // timeout, then they landed 0.37 m apart): exchange their slots when that frees this
        // one's way.
        for (auto& o : controlled_) {
          if (o.id != *in_way || !o.park || o.landing || !estimators_[o.id].has_pose()) continue;
          const auto theirs = in_the_way(o.id, estimators_[o.id].pose(), *o.park);
          if (theirs && *theirs == c.id && !in_the_way(c.id, p, *o.park)) {
            std::swap(c.park, o.park);
            spdlog::info("{} and {}: landing slots exchanged (each was on the other's way)", c.id,
                         o.id);
          }
        }
        if (auto still = in_the_way(c.id, p, *c.park)) {
          // The way to the slot is a straight line that no planner checks: wait (hover where it
          // is, an obstacle the racing drones' plans avoid) until the drone on it has landed or
          // moved on. A drone that crossed the line beside another one's slot otherwise flew
          // over that drone as it landed (4 cm apart in a ROS end-to-end race).
          record(hold(c, "finished: waiting, its way to the landing slot is taken",
                      *still + " is on it"));
        } else {
          record(follow(c, *c.park, "finished: to its landing slot", fmt::format("{:.2f} m", d)));
        }
      } else {
        record(follow(c, *c.park, "finished: to its landing slot", fmt::format("{:.2f} m", d)));
      }
      continue;
    }
    if (obs_hold) {
      record(hold(c, "observed agent's mocap stale",
                  *obs_hold + " last seen " + fmt_s(mocap_age(*obs_hold, now)) + " ago"));
      continue;
    }
    const auto elapsed = std::chrono::duration_cast<std::chrono::milliseconds>(
        std::chrono::steady_clock::now() - wall_start);
    const auto budget = std::chrono::milliseconds(static_cast<long>(config_.plan_timeout_ms));
    if (budget - elapsed < std::chrono::milliseconds(5)) {
      ++stats_.plans_failed;
      record(hold(c, "daemon too slow", "no time left in this period for a plan"));
      continue;
    }
    // The daemon serves one race's plans in order: the drones still to plan this period share
    // what is left of the budget, so the last one is not starved by the first one's deadline.
    int still_to_plan = 0;
    for (const auto& o : controlled_)
      if (&o >= &c && !o.landing) ++still_to_plan;
    const double share_ms =
        static_cast<double>((budget - elapsed).count()) / std::max(1, still_to_plan) - 5.0;
    req.deadline_ms =
        std::max(5.0, config_.plan_deadline_ms > 0 ? std::min(config_.plan_deadline_ms, share_ms)
                                                   : share_ms);
    req.ego = c.id;
    auto res = planner_->plan(req, budget - elapsed);
    if (!res) {
      ++stats_.plans_failed;
      record(hold(c,
                  res.error().is_transport() ? "daemon unreachable or too slow"
                                             : "daemon refused the snapshot",
                  res.error().to_string()));
      continue;
    }
    const client::PlanResponse& p = *res;
    auto traj = p.plans.find(c.id);
    if (std::abs(p.stamp - req.stamp) > 1e-9 || traj == p.plans.end() ||
        traj->second.states.size() < 2 || traj->second.states[1].size() < 2) {
      ++stats_.plans_failed;
      record(hold(c, "unusable plan answer", "another stamp or no trajectory for the ego"));
      continue;
    }
    for (const auto& [id, pr] : p.progress) progress_[id] = pr;
    const auto& st = traj->second.states;
    const Vec3 next{st[1][0], st[1][1], config_.altitude_m};
    if (p.fallback) {
      ++stats_.plans_fallback;
      bool inside = true;
      for (std::size_t k = 1; k < st.size() && inside; ++k)
        inside = st[k].size() >= 2 && fence_.contains({st[k][0], st[k][1], config_.altitude_m});
      if (!inside) {
        ++stats_.fallback_rejected;
        record(hold(c, "fallback plan leaves the geofence", p.status + ", " + p.reason));
        continue;
      }
      last_plan_ok_ = now;
      ++stats_.plans_ok;
      record(follow(c, next, "fallback plan inside the geofence", p.status + ", " + p.reason));
    } else {
      last_plan_ok_ = now;
      ++stats_.plans_ok;
      record(follow(c, next, "plan", fmt::format("{} in {:.1f} ms", p.status, p.solve_ms)));
    }
    // Finished: past the finish line by the daemon's progress.
    if (auto pr = progress_.find(c.id); pr != progress_.end()) {
      const bool done =
          closed_track_ ? pr->second.lap >= finish_laps_ : pr->second.s >= finish_s_ - 0.05;
      if (done) {
        c.finished = true;
        // The free slot nearest to where the drone crossed, not the one of its index: drones
        // finishing together then do not fly across each other's path to their slots (a
        // collision seen in the ROS end-to-end race).
        const Pose& at = estimators_[c.id].pose();
        std::optional<Vec3> best;
        for (const auto& slot : park_slots_) {
          bool taken = false;
          for (const auto& o : controlled_) {
            if (&o != &c && o.park && o.park->x == slot.x && o.park->y == slot.y) taken = true;
          }
          if (taken) continue;
          if (!best || std::hypot(slot.x - at.x, slot.y - at.y) <
                           std::hypot(best->x - at.x, best->y - at.y)) {
            best = slot;
          }
        }
        c.park = best ? *best : park_slots_[static_cast<std::size_t>(&c - controlled_.data())];
        c.park_since = now;
        spdlog::info("{} finished the race: to its landing slot ({:.2f}, {:.2f})", c.id, c.park->x,
                     c.park->y);
      }
    }
  }

  if (!wanted_plan) last_plan_ok_ = now;  // only parking drones: nobody waits for the daemon
  if (now - last_plan_ok_ > s.daemon_land_s) {
    request_land(fmt::format("no usable plan for {} (daemon_land_s)", fmt_s(now - last_plan_ok_)));
    return;
  }
  bool all_down = true;
  for (const auto& c : controlled_) all_down &= c.landing;
  if (all_down) set_phase(Phase::landing, "every controlled drone is landing");
}

void ControlLoop::run(const std::atomic<int>& stop_requests,
                      const std::atomic<bool>& emergency_request) {
  using Clock = std::chrono::steady_clock;
  const auto t0 = Clock::now();
  const auto seconds = [&] { return std::chrono::duration<double>(Clock::now() - t0).count(); };
  const double period = 1.0 / config_.rate_hz;
  double next = seconds();
  int stops_seen = 0;
  for (;;) {
    if (emergency_request.load()) {
      emergency("emergency stop requested (signal or command)");
      return;
    }
    const int stops = stop_requests.load();
    if (stops > stops_seen) {
      stops_seen = stops;
      if (stops == 1 || phase_ != Phase::landing) {
        now_ = seconds();
        request_land("SIGINT/SIGTERM: landing every controlled drone");
      } else {
        emergency("a second SIGINT/SIGTERM while landing");
        return;
      }
    }
    double now = seconds();
    if (now >= next) {
      if (!step(now)) return;
      next += period;
      now = seconds();
      if (next < now - 0.1 * period) {
        spdlog::warn("period overrun by {:.1f} ms", (now - next) * 1e3);
        next = now + period;
      }
    }
    std::this_thread::sleep_for(std::chrono::duration<double>(std::min(next - now, 0.01)));
  }
}

}  // namespace rapid::adapter
