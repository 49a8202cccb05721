#pragma once
// Test support for the adapter's tests: a straight test track, a scripted fake daemon, and a
// harness that runs the loop on the simulated world in virtual time.
#include <functional>
#include <string>
#include <vector>

#include "rapid/adapter/control_loop.hpp"
#include "rapid/adapter/sim.hpp"

namespace rapid::adapter::testing {

// A straight corridor along x from 0 to 20 m, 1 m either side of y = 0; finish at s = 20.
inline client::Track straight_track() {
  client::Track t;
  t.summary.name = "straight";
  t.start_s = 1;
  t.finish_s = 20;
  for (int i = 0; i <= 200; ++i) {
    t.s.push_back(0.1 * i);
    t.centerline.push_back({0.1 * i, 0.0});
    t.w_left.push_back(1.0);
    t.w_right.push_back(1.0);
  }
  t.bbox = {0, -1, 20, 1};
  t.finish = {20, {20, 1}, {20, -1}};
  return t;
}

// A daemon that answers with a plan moving every ego `step` metres along x per dt (or whatever
// `script` says).
class FakePlanner : public PlanService {
 public:
  enum class Mode { plan, fallback, error, timeout, wrong_stamp };
  Mode mode = Mode::plan;
  double step_x = 0.1, offset_y = 0.0;  // the plan's next point relative to the state
  int calls = 0;
  client::PlanRequest last_request;

  client::Result<client::PlanResponse> plan(const client::PlanRequest& req,
                                            std::chrono::milliseconds) override {
    ++calls;
    last_request = req;
    if (mode == Mode::timeout) {
      client::Error e;
      e.code = client::Error::timeout;
      e.message = "no answer";
      return e;
    }
    if (mode == Mode::error) {
      client::Error e;
      e.status = 503;
      e.code = "overloaded";
      return e;
    }
    client::PlanResponse r;
    r.stamp = mode == Mode::wrong_stamp ? req.stamp - 1.0 : req.stamp;
    r.ego = *req.ego;
    r.status = mode == Mode::fallback ? "fallback_brake" : "solved";
    r.fallback = mode == Mode::fallback;
    r.reason = r.fallback ? "infeasible" : "none";
    client::Trajectory tr;
    auto x = req.states.at(*req.ego);
    for (int k = 0; k <= 5; ++k) {
      auto s = x;
      s[0] += step_x * k;
      s[1] += offset_y * k;
      tr.states.push_back(s);
    }
    r.plans[r.ego] = tr;
    r.progress[r.ego] = {x[0], 0, x[1]};
    return r;
  }
};

inline AdapterConfig one_drone_config() {
  AdapterConfig c;
  c.track = "straight";
  c.takeoff_duration_s = 0.5;
  c.land_duration_s = 0.5;
  c.sim.noise_std_m = 0;
  c.sim.lag_tau_s = 0.05;
  AgentConfig a;
  a.id = "cf1";
  a.mocap_frame = "cf1";
  c.agents.push_back(a);
  c.sim_start = {{2.0, 0.0}};
  return c;
}

// The loop on a simulated world, stepped in virtual time (dt = 1 / rate).
struct Harness {
  AdapterConfig config;
  client::Track track;
  sim::Plant world;
  SimSource source;
  SimSink sink;
  ControlLoop loop;
  double t = 0;

  Harness(AdapterConfig c, PlanService* planner, client::Track tr = straight_track())
      : config(c),
        track(tr),
        world(c.sim),
        source(&world),
        sink(&world),
        loop((place_sim_drones(&world, c, tr), c), tr, &source, &sink, planner) {}

  bool step() {
    t += 1.0 / config.rate_hz;
    return loop.step(t);
  }
  // Steps until the loop is racing (after takeoff); false if it never gets there.
  bool to_racing(int max_steps = 100) {
    for (int i = 0; i < max_steps; ++i) {
      step();
      if (loop.phase() == Phase::racing) return true;
    }
    return false;
  }
  const Decision* decision(const std::string& id) const {
    for (const auto& d : loop.last_decisions())
      if (d.id == id) return &d;
    return nullptr;
  }
};

}  // namespace rapid::adapter::testing
