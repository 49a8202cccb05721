#include "rapid/sim/simulator.hpp"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <cstddef>
#include <limits>
#include <numeric>
#include <random>

namespace rapid::sim {

using namespace rapid::solver;  // the planning types the harness drives

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// A log entry at `time` with the true states and nothing planned yet (every per-agent field at
// its "did not plan" value).
SimStep blank_step(double time, const std::vector<Eigen::VectorXd>& states) {
  const std::size_t n = states.size();
  SimStep s;
  s.time = time;
  s.states = states;
  s.controls.assign(n, std::nullopt);
  s.solve_ms.assign(n, kNaN);
  s.plan_status.assign(n, "");
  s.iterations.assign(n, -1);
  s.equilibrium.assign(n, std::nullopt);
  s.selection_ms.assign(n, kNaN);
  s.ego_plans.assign(n, std::nullopt);
  return s;
}
constexpr double kClampTolerance = 1e-6;

// Top 53 bits of the engine as a double in [0, 1): unlike std::uniform_real_distribution this is
// the same on every standard library, so a seed gives the same grid everywhere.

// Closed tracks: the representative of a wrapped s in [ref - length / 2, ref + length / 2).
double unwrap_near(const Track& track, double s, double ref) {
  if (!track.closed()) return s;
  const double length = track.length();
  const double low = ref - 0.5 * length;
  double offset = std::fmod(s - low, length);
  if (offset < 0) offset += length;
  return low + offset;
}

// Progress near the previous value; the global search when the local one loses the track.
TrackFrame follow(const Track& track, const Eigen::VectorXd& x, double s_prev) {
  TrackFrame frame = track.project(x(0), x(1), s_prev);
  if (!frame.converged) {
    frame = track.locate(x(0), x(1));
    frame.s = unwrap_near(track, frame.s, s_prev);
  }
  return frame;
}

bool offtrack(const TrackFrame& frame, double radius) {
  const double tol = solver::kPositionTolerance;
  return frame.e > frame.w_left - radius + tol || frame.e < -(frame.w_right - radius) - tol;
}

// Clamps u into the model's control bounds; true if it moved by more than kClampTolerance.
bool clamp_control(ModelKind model, const AgentLimits& limits, Eigen::VectorXd& u) {
  const Eigen::VectorXd before = u;
  if (model == ModelKind::dubins) {
    u(0) = std::clamp(u(0), limits.a_min, limits.a_max);
    u(1) = std::clamp(u(1), -limits.omega_max, limits.omega_max);
  } else {
    // Racing is planar: vz and the angular rates are bounded to zero; planar speed <= v_max.
    const double speed = std::hypot(u(0), u(1));
    if (speed > limits.v_max) u.head<2>() *= limits.v_max / speed;
    u.tail(4).setZero();
  }
  return (u - before).lpNorm<Eigen::Infinity>() > kClampTolerance;
}

// The simulator's own last resort when a planner gives no usable control: brake straight (Dubins,
// never below v_min so the car does not reverse) or hover (quadrotor).
Eigen::VectorXd brake_control(ModelKind model, const AgentLimits& limits, const Eigen::VectorXd& x,
                              double dt) {
  if (model == ModelKind::dubins) {
    Eigen::VectorXd u(2);
    const double a_to_v_min = (limits.v_min - x(2)) / dt;
    u << std::min(0.0, std::max(limits.a_min, a_to_v_min)), 0.0;
    return u;
  }
  return Eigen::VectorXd::Zero(6);
}

bool usable_first_control(const PlanResult& plan, int ego, int nu) {
  if (ego < 0 || ego >= static_cast<int>(plan.plans.size()) || !plan.plans[ego]) return false;
  const Trajectory& own = *plan.plans[ego];
  if (own.controls.empty() || own.controls.front().size() != nu) return false;
  return own.controls.front().allFinite();
}

}  // namespace

Eigen::VectorXd start_state(ModelKind model, const Eigen::Vector2d& p, double heading,
                            double speed) {
  if (model == ModelKind::dubins) {
    Eigen::VectorXd x(4);
    x << p.x(), p.y(), speed, heading;
    return x;
  }
  Eigen::VectorXd x(6);
  x << p.x(), p.y(), kGridAltitude, 0.0, 0.0, heading;
  return x;
}

std::vector<Eigen::VectorXd> grid_states(const Track& track, const std::vector<AgentSpec>& agents,
                                         const GridOptions& grid, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  const double front = grid.front_s.value_or(track.start_s() - 0.5);
  std::vector<Eigen::VectorXd> states;
  states.reserve(agents.size());
  for (std::size_t k = 0; k < agents.size(); ++k) {
    const double ds = grid.jitter * (2.0 * unit_draw(rng) - 1.0);
    const double de = grid.jitter * (2.0 * unit_draw(rng) - 1.0);
    const double s = front - static_cast<double>(k) * grid.gap + ds;
    const double e = (k % 2 == 0 ? grid.lateral : -grid.lateral) + de;
    const Eigen::Vector2d p = track.position(s) + e * track.normal(s);
    states.push_back(start_state(agents[k].model, p, track.heading(s), grid.speed));
  }
  return states;
}

int default_max_steps(const Track& track, const std::vector<AgentSpec>& agents,
                      const std::vector<Eigen::VectorXd>& initial_states, double dt) {
  double v = std::numeric_limits<double>::infinity();
  for (const AgentSpec& a : agents) v = std::min(v, a.limits.v_max);
  double rearmost = track.finish_s();
  for (const Eigen::VectorXd& x : initial_states) {
    if (x.size() < 2) continue;
    const TrackFrame global = track.locate(x(0), x(1));
    rearmost = std::min(rearmost, unwrap_near(track, global.s, track.start_s()));
  }
  const double distance = track.finish_s() - rearmost;
  if (!(v > 0) || !(dt > 0) || !std::isfinite(distance)) return kMinBudgetSteps;
  const double steps = std::ceil(distance / (kBudgetSpeedFraction * v) / dt);
  return static_cast<int>(std::clamp(steps, static_cast<double>(kMinBudgetSteps), 1e9));
}

Result<SimSession> SimSession::create(std::shared_ptr<const Track> track,
                                      std::vector<SimAgent> agents, PlannerOptions options,
                                      SimOptions sim, PlannerFactory factory) {
  if (!track) return make_error(ErrorCode::invalid_argument, "track is missing", "track");
  if (agents.empty()) {
    return make_error(ErrorCode::invalid_argument, "a race needs at least one agent", "agents");
  }
  if (!factory) return make_error(ErrorCode::invalid_argument, "no planner factory", "factory");
  if (auto errors = options.validate(); !errors.empty()) return errors.front();
  for (std::size_t i = 0; i < agents.size(); ++i) {
    auto errors = validate(agents[i].spec, "agents[" + std::to_string(i) + "].");
    if (!errors.empty()) return errors.front();
  }
  if (auto errors = validate(sim.plant); !errors.empty()) return errors.front();
  if (sim.plant.kind == PlantKind::realistic) {
    for (std::size_t i = 0; i < agents.size(); ++i) {
      if (agents[i].spec.model != ModelKind::quadrotor) {
        return make_error(ErrorCode::invalid_argument,
                          "the realistic plant flies quadrotors (waypoints); agent " +
                              std::to_string(i) + " is " + to_string(agents[i].spec.model),
                          "plant");
      }
    }
  }
  if (sim.max_steps && *sim.max_steps < 1) {
    return make_error(ErrorCode::out_of_range, "max_steps must be >= 1", "max_steps");
  }
  const GridOptions& g = sim.grid;
  if (!std::isfinite(g.gap) || g.gap < 0 || !std::isfinite(g.lateral) || !std::isfinite(g.speed) ||
      !std::isfinite(g.jitter) || g.jitter < 0 || (g.front_s && !std::isfinite(*g.front_s))) {
    return make_error(ErrorCode::out_of_range,
                      "grid: gap and jitter must be finite and >= 0; lateral, speed and front_s "
                      "finite",
                      "grid");
  }

  SimSession out;
  std::vector<AgentSpec> specs;
  for (const SimAgent& a : agents) {
    specs.push_back(a.spec);
    out.models_.push_back(make_dynamics(a.spec.model));
  }
  if (sim.initial_states) {
    if (sim.initial_states->size() != agents.size()) {
      return make_error(ErrorCode::invalid_argument,
                        "initial_states has " + std::to_string(sim.initial_states->size()) +
                            " states for " + std::to_string(agents.size()) + " agents",
                        "initial_states");
    }
    for (std::size_t i = 0; i < agents.size(); ++i) {
      const Eigen::VectorXd& x = (*sim.initial_states)[i];
      Status ok = validate_state(*out.models_[i], x.data(), static_cast<int>(x.size()),
                                 "initial_states[" + std::to_string(i) + "]");
      if (!ok) return ok.error();
    }
    out.initial_ = *sim.initial_states;
  } else {
    out.initial_ = grid_states(*track, specs, sim.grid, sim.seed);
  }

  if (!sim.max_steps) sim.max_steps = default_max_steps(*track, specs, out.initial_, options.dt);

  RaceSetup setup{track, specs, options, nullptr};
  for (std::size_t i = 0; i < agents.size(); ++i) {
    auto planner = factory(agents[i].planner, setup, static_cast<int>(i));
    if (!planner) return planner.error();
    if (!planner.value()) {
      return make_error(ErrorCode::invalid_argument, "the planner factory returned no planner",
                        "agents[" + std::to_string(i) + "].planner");
    }
    out.planners_.push_back(std::move(planner).value());
  }
  out.track_ = std::move(track);
  out.agents_ = std::move(agents);
  out.options_ = std::move(options);
  out.sim_ = std::move(sim);
  out.reset();
  return out;
}

void SimSession::reset() {
  const Track& track = *track_;
  const int n = static_cast<int>(agents_.size());
  const double finish_s = track.finish_s();
  for (auto& planner : planners_) planner->reset();

  partial_ = SimResult{};
  partial_.agents.resize(n);
  for (int i = 0; i < n; ++i) {
    partial_.agents[i].id = agents_[i].spec.id;
    partial_.agents[i].planner = to_string(agents_[i].planner);
  }

  steps_ = 0;
  states_ = initial_;
  plant_.reset();
  if (sim_.plant.kind == PlantKind::realistic)
    plant_.emplace(sim_.plant, plant_seed(sim_.seed), initial_);
  progress_.assign(n, 0.0);
  frames_.assign(n, TrackFrame{});
  racing_.assign(n, true);
  for (int i = 0; i < n; ++i) {
    const TrackFrame global = track.locate(states_[i](0), states_[i](1));
    progress_[i] = unwrap_near(track, global.s, track.start_s());
    frames_[i] = follow(track, states_[i], progress_[i]);
    progress_[i] = frames_[i].s;
    if (progress_[i] >= finish_s) {  // already past the line: finished before the race began
      racing_[i] = false;
      partial_.agents[i].finished = true;
      partial_.agents[i].finish_time = 0.0;
    }
  }
  check_snapshot(racing_, nullptr);
}

bool SimSession::done() const {
  return steps_ >= *sim_.max_steps ||
         std::find(racing_.begin(), racing_.end(), true) == racing_.end();
}

void SimSession::check_snapshot(const std::vector<bool>& active, std::vector<bool>* offtrack_now) {
  const int n = static_cast<int>(agents_.size());
  const double time = steps_ * options_.dt;
  if (offtrack_now) offtrack_now->assign(n, false);
  for (int i = 0; i < n; ++i) {
    if (active[i] && offtrack(frames_[i], agents_[i].spec.limits.radius)) {
      ++partial_.agents[i].offtrack_steps;
      if (offtrack_now) (*offtrack_now)[i] = true;
    }
  }
  for (int a = 0; a < n; ++a) {
    for (int b = a + 1; b < n; ++b) {
      if (!active[a] || !active[b]) continue;
      const Eigen::Vector2d pa = states_[a].head<2>(), pb = states_[b].head<2>();
      const double d = (pa - pb).norm();
      if (d >= options_.d_min) continue;
      partial_.collisions.push_back(CollisionEvent{steps_, time, a, b, d, 0.5 * (pa + pb)});
      for (auto [self, other] : {std::pair{a, b}, std::pair{b, a}}) {
        AgentReport& r = partial_.agents[self];
        ++r.collisions;
        if (std::find(r.collided_with.begin(), r.collided_with.end(), other) ==
            r.collided_with.end()) {
          r.collided_with.push_back(other);
        }
      }
    }
  }
}

Result<SimStepReport> SimSession::step() {
  if (done()) {
    return make_error(ErrorCode::out_of_range,
                      "the race is over (step " + std::to_string(steps_) + "): reset() it first",
                      "step");
  }
  const Track& track = *track_;
  const int n = static_cast<int>(agents_.size());
  const double dt = options_.dt;
  const double finish_s = track.finish_s();
  const double time = steps_ * dt;

  SimStepReport report;
  report.index = steps_;
  report.plans.assign(n, {});
  report.alpha.assign(n, kNaN);
  report.fallback_reason.assign(n, "");
  report.step = blank_step(time, states_);
  SimStep& record = report.step;

  // One snapshot for every planner: the true states, or the realistic plant's mocap.
  if (plant_) record.observed = plant_->observe(time, states_);
  const std::vector<Eigen::VectorXd>& seen = plant_ ? record.observed : states_;
  PlanRequest request;
  request.stamp = time;
  request.states.resize(n);
  for (int i = 0; i < n; ++i) {
    if (racing_[i]) request.states[i] = seen[i];
  }

  std::vector<Eigen::VectorXd> next = states_;
  for (int i = 0; i < n; ++i) {
    if (!racing_[i]) continue;
    const Dynamics& model = *models_[i];
    const AgentLimits& limits = agents_[i].spec.limits;
    AgentReport& agent = partial_.agents[i];
    Result<PlanResult> plan = planners_[i]->plan(request);
    Eigen::VectorXd u;
    bool usable = false;
    bool fallback = false;
    if (plan) {
      PlanResult& p = plan.value();
      record.solve_ms[i] = p.solve_ms;
      record.iterations[i] = p.iterations;
      record.plan_status[i] = to_string(p.status);
      report.alpha[i] = p.alpha;
      report.fallback_reason[i] = to_string(p.reason);
      agent.solve_ms_samples.push_back(p.solve_ms);
      if (p.equilibrium) {
        const EquilibriumStart chosen = p.equilibrium->chosen;
        record.equilibrium[i] = chosen;
        record.selection_ms[i] = p.equilibrium->ms;
        ++agent.selections;
        ++agent.chosen_starts[static_cast<int>(chosen)];
        agent.selection_ms_samples.push_back(p.equilibrium->ms);
        if (!partial_.log.empty()) {
          const auto& before = partial_.log.back().equilibrium[i];
          if (before && *before != chosen) ++agent.selection_switches;
        }
      }
      fallback = p.fallback;
      usable = usable_first_control(p, i, model.nu());
      if (usable) u = p.plans[i]->controls.front();
      if (i < static_cast<int>(p.plans.size())) record.ego_plans[i] = p.plans[i];
      report.plans[i] = std::move(p.plans);
      report.plans[i].resize(n);
    }
    if (!usable) {
      // An Error, or a result without a first control of the ego's own plan: brake.
      ++agent.failed_plans;
      fallback = true;
      record.plan_status[i] = "error";
      u = brake_control(model.kind(), limits, states_[i], dt);
    }
    if (fallback) ++agent.fallbacks;
    if (clamp_control(model.kind(), limits, u)) ++agent.clamped_controls;
    if (plant_) {
      // The waypoint is the planned next position from where the agent was seen (plan states[1]
      // up to the clamp), as the hardware adapter sends it; the drone's lag does the rest.
      Eigen::VectorXd waypoint(model.nx());
      model.step(seen[i].data(), u.data(), dt, waypoint.data());
      plant_->command(i, waypoint.head<3>());
    } else {
      model.step(states_[i].data(), u.data(), dt, next[i].data());
    }
    record.controls[i] = u;
  }
  // Finished drones hover where they were held (hold()): advancing leaves them exactly there.
  if (plant_) plant_->advance(time + dt, &next);

  const std::vector<bool> active = racing_;
  for (int i = 0; i < n; ++i) {
    if (!active[i]) continue;
    frames_[i] = follow(track, next[i], progress_[i]);
    const double s_new = frames_[i].s;
    if (s_new >= finish_s && progress_[i] < finish_s) {
      // Linear in s between the two snapshots that straddle the line.
      const double fraction = (finish_s - progress_[i]) / (s_new - progress_[i]);
      partial_.agents[i].finished = true;
      partial_.agents[i].finish_time = time + fraction * dt;
      racing_[i] = false;
      report.finished_now.push_back(i);
      if (plant_) plant_->hold(i);
    }
    progress_[i] = s_new;
  }
  states_ = std::move(next);

  // The log keeps the agents' own plans only when asked to (they are large).
  if (sim_.record_plans) {
    partial_.log.push_back(record);
  } else {
    std::vector<std::optional<Trajectory>> own = std::move(record.ego_plans);
    record.ego_plans.assign(n, std::nullopt);
    partial_.log.push_back(record);
    record.ego_plans = std::move(own);
  }

  ++steps_;
  const std::size_t known = partial_.collisions.size();
  check_snapshot(active, &report.offtrack);
  report.collisions.assign(partial_.collisions.begin() + static_cast<std::ptrdiff_t>(known),
                           partial_.collisions.end());
  report.next_time = steps_ * dt;
  report.next_states = states_;
  report.next_progress.resize(n);
  for (int i = 0; i < n; ++i) {
    Progress& p = report.next_progress[i];
    p.s = progress_[i];
    p.lap =
        track.closed() ? static_cast<int>(std::floor((p.s - track.start_s()) / track.length())) : 0;
    p.e = frames_[i].e;
  }
  report.done = done();
  return report;
}

void SimSession::finish(SimResult& result) const {
  const int n = static_cast<int>(agents_.size());
  result.log.push_back(blank_step(steps_ * options_.dt, states_));

  result.steps = steps_;
  result.stalled =
      steps_ >= *sim_.max_steps && std::find(racing_.begin(), racing_.end(), true) != racing_.end();
  for (int i = 0; i < n; ++i) {
    AgentReport& r = result.agents[i];
    std::sort(r.collided_with.begin(), r.collided_with.end());
    r.solve_ms = summarize(r.solve_ms_samples);
    r.final_progress = progress_[i];
  }

  result.order.resize(n);
  std::iota(result.order.begin(), result.order.end(), 0);
  std::stable_sort(result.order.begin(), result.order.end(), [&](int a, int b) {
    const AgentReport &ra = result.agents[a], &rb = result.agents[b];
    if (ra.finished != rb.finished) return ra.finished;
    if (ra.finished) return *ra.finish_time < *rb.finish_time;
    return ra.final_progress > rb.final_progress;
  });
  result.winner.reset();
  if (result.agents[result.order.front()].finished) result.winner = result.order.front();
}

SimResult SimSession::result() const {
  SimResult result = partial_;
  finish(result);
  return result;
}

SimResult SimSession::take_result() {
  SimResult result = std::move(partial_);
  partial_ = SimResult{};
  finish(result);
  return result;
}

Result<Simulator> Simulator::create(std::shared_ptr<const Track> track,
                                    std::vector<SimAgent> agents, PlannerOptions options,
                                    SimOptions sim, PlannerFactory factory) {
  auto session = SimSession::create(std::move(track), std::move(agents), std::move(options),
                                    std::move(sim), std::move(factory));
  if (!session) return session.error();
  return Simulator(std::move(session).value());
}

SimResult Simulator::run() {
  session_.reset();
  while (!session_.done()) {
    [[maybe_unused]] const bool stepped = session_.step().ok();
    assert(stepped);
  }
  return session_.take_result();
}

}  // namespace rapid::sim
