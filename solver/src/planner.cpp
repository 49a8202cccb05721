#include "rapid/solver/planner.hpp"

#include <algorithm>
#include <cmath>

#include "planner_base.hpp"

namespace rapid::solver {

const char* to_string(PlannerKind kind) {
  switch (kind) {
    case PlannerKind::rapid:
      return "rapid";
    case PlannerKind::reactive:
      return "reactive";
    case PlannerKind::seibr:
      return "seibr";
  }
  return "unknown";
}

bool parse_planner_kind(const std::string& text, PlannerKind* out) {
  for (PlannerKind k : {PlannerKind::rapid, PlannerKind::reactive, PlannerKind::seibr}) {
    if (text == to_string(k)) {
      *out = k;
      return true;
    }
  }
  return false;
}

const char* to_string(PlanStatus status) {
  switch (status) {
    case PlanStatus::solved:
      return "solved";
    case PlanStatus::solved_relaxed:
      return "solved_relaxed";
    case PlanStatus::fallback_iterate:
      return "fallback_iterate";
    case PlanStatus::fallback_shifted:
      return "fallback_shifted";
    case PlanStatus::fallback_brake:
      return "fallback_brake";
  }
  return "unknown";
}

const char* to_string(EquilibriumStart start) {
  switch (start) {
    case EquilibriumStart::none:
      return "none";
    case EquilibriumStart::warm:
      return "warm";
    case EquilibriumStart::hold_line:
      return "hold_line";
    case EquilibriumStart::cold:
      return "cold";
  }
  return "unknown";
}

const char* to_string(FallbackReason reason) {
  switch (reason) {
    case FallbackReason::none:
      return "none";
    case FallbackReason::time_limit:
      return "time_limit";
    case FallbackReason::iteration_limit:
      return "iteration_limit";
    case FallbackReason::infeasible:
      return "infeasible";
    case FallbackReason::solver_error:
      return "solver_error";
    case FallbackReason::infeasible_start:
      return "infeasible_start";
  }
  return "unknown";
}

std::vector<Error> RaceSetup::validate() const {
  std::vector<Error> errors = options.validate();
  if (!track)
    errors.push_back(make_error(ErrorCode::invalid_argument, "track is missing", "track"));
  if (agents.empty() || agents.size() > 32) {
    errors.push_back(
        make_error(ErrorCode::out_of_range, "agents must list 1 to 32 agents", "agents"));
  }
  for (size_t i = 0; i < agents.size(); ++i) {
    const std::string prefix = "agents[" + std::to_string(i) + "].";
    auto e = rapid::solver::validate(agents[i], prefix);
    errors.insert(errors.end(), e.begin(), e.end());
    for (size_t j = 0; j < i; ++j) {
      if (agents[j].id == agents[i].id) {
        errors.push_back(make_error(ErrorCode::invalid_argument,
                                    "duplicate agent id '" + agents[i].id + "'", prefix + "id"));
      }
    }
  }
  return errors;
}

namespace detail {

namespace {
// A fallback plan (a stopped solve's iterate, the previous plan shifted) is used when it violates
// no bound or constraint by more than this (unscaled: m, m/s, rad). Not 0: converged plans touch
// active rows within the solvers' tolerances (ipm relaxes bounds by 1e-8 relative), so the
// previous plan shifted and re-simulated is off by ~1e-8 (measured: 1.4e-8 to 1.6e-8).
constexpr double kPlanTolerance = 1e-6;
}  // namespace

PlannerBase::PlannerBase(PlannerKind kind, const RaceSetup& setup, int ego)
    : kind_(kind), setup_(setup), ego_(ego), runner_(setup.options.solver) {
  runner_.set_observer(setup_.solve_observer.get());
  for (const auto& a : setup_.agents) models_.push_back(make_dynamics(a.model));
  s_.assign(setup_.agents.size(), std::nullopt);
  last_s_ = s_;
}

void PlannerBase::reset() {
  warm_.reset();
  last_plan_.reset();
  previous_request_.reset();
  std::fill(last_s_.begin(), last_s_.end(), std::nullopt);
}

Status PlannerBase::validate_request(const PlanRequest& r) const {
  const size_t n = setup_.agents.size();
  if (r.states.size() != n) {
    return make_error(ErrorCode::invalid_argument,
                      "states has " + std::to_string(r.states.size()) + " entries; the race has " +
                          std::to_string(n) + " agents",
                      "states");
  }
  if (!std::isfinite(r.stamp)) {
    return make_error(ErrorCode::invalid_argument, "stamp is not a finite number", "stamp");
  }
  if (!r.states[ego_]) {
    return make_error(ErrorCode::invalid_argument,
                      "the ego '" + setup_.agents[ego_].id + "' has no state",
                      "states[" + std::to_string(ego_) + "]");
  }
  for (size_t i = 0; i < n; ++i) {
    if (!r.states[i]) continue;
    const std::string field = "states[" + std::to_string(i) + "]";
    Status s = validate_state(*models_[i], r.states[i]->data(), r.states[i]->size(), field);
    if (!s) return s;
  }
  // The same ranges as PlannerOptions (a larger deadline overflowed the clock arithmetic).
  if (r.deadline_ms &&
      (!std::isfinite(*r.deadline_ms) || *r.deadline_ms < 0 || *r.deadline_ms > 60000)) {
    return make_error(ErrorCode::out_of_range, "deadline_ms must be in [0, 60000] ms",
                      "deadline_ms");
  }
  if (r.max_iterations && (*r.max_iterations < 1 || *r.max_iterations > 10000)) {
    return make_error(ErrorCode::out_of_range, "max_iterations must be in [1, 10000]",
                      "max_iterations");
  }
  return Ok{};
}

void PlannerBase::update_progress(const PlanRequest& r) {
  const Track& track = *setup_.track;
  for (size_t i = 0; i < r.states.size(); ++i) {
    if (!r.states[i]) {
      s_[i].reset();
      continue;
    }
    const Eigen::VectorXd& x = *r.states[i];
    std::optional<double> s;
    if (last_s_[i]) {
      const TrackFrame fr = track.project(x[0], x[1], *last_s_[i]);
      const double off = (Eigen::Vector2d(x[0], x[1]) - track.position(fr.s)).norm();
      const double w = std::max(fr.w_left, fr.w_right);
      if (fr.converged && off <= 2 * w + 1.0) s = fr.s;
    }
    if (!s) {
      double g = track.locate(x[0], x[1]).s;
      // First sighting on a closed track: the representative within half a lap of the start
      // line, so a grid just behind the line starts slightly below start_s.
      if (track.closed()) {
        const double L = track.length();
        g -= std::floor((g - track.start_s() + L / 2) / L) * L;
      }
      s = g;
    }
    s_[i] = s;
  }
}

OcpProblem PlannerBase::empty_problem() const {
  OcpProblem p;
  p.T = setup_.options.horizon;
  p.dt = setup_.options.dt;
  p.track = setup_.track.get();
  return p;
}

OcpAgent PlannerBase::make_agent(int i, const Eigen::VectorXd& x0, bool* relaxed) const {
  OcpAgent a;
  a.id = i;
  a.model = models_[i].get();
  a.limits = setup_.agents[i].limits;
  a.x0 = x0;
  a.s_hint.assign(setup_.options.horizon + 1, s_[i].value_or(0.0));
  const TrackFrame fr = setup_.track->project(x0[0], x0[1], a.s_hint[0]);
  const double m0 = std::min(fr.w_left - fr.e, fr.w_right + fr.e);
  if (m0 < a.limits.radius - kPositionTolerance && relaxed != nullptr) *relaxed = true;
  // The OCP's track rows keep the radius plus the margin; the snapshot is judged (above) and the
  // fallbacks are checked by the radius alone.
  a.limits.radius += setup_.options.track_margin;
  return a;
}

std::vector<Eigen::Vector2d> PlannerBase::predict(int j, const PlanRequest& r) const {
  const Eigen::VectorXd& x = *r.states[j];
  const Eigen::Vector2d p(x[0], x[1]);
  Eigen::Vector2d v = Eigen::Vector2d::Zero();
  bool have = false;
  if (previous_request_ && previous_request_->states.size() == r.states.size() &&
      previous_request_->states[j]) {
    const double dt = r.stamp - previous_request_->stamp;
    // Finite differences only over a plausible interval (0 < dt <= 5 steps).
    if (dt > 1e-6 && dt <= 5 * setup_.options.dt) {
      const Eigen::VectorXd& xp = *previous_request_->states[j];
      v = (p - Eigen::Vector2d(xp[0], xp[1])) / dt;
      have = true;
    }
  }
  if (!have && models_[j]->kind() == ModelKind::dubins) {
    v = x[2] * Eigen::Vector2d(std::cos(x[3]), std::sin(x[3]));
  }
  return constant_velocity(p, v, setup_.options.horizon, setup_.options.dt);
}

bool PlannerBase::may_meet(int i, int j, const PlanRequest& r) const {
  const auto& o = setup_.options;
  const Eigen::VectorXd& a = *r.states[i];
  const Eigen::VectorXd& b = *r.states[j];
  const double reach = o.horizon * o.dt;
  auto speed_bound = [&](int k, const Eigen::VectorXd& x) {
    const double v = models_[k]->state_speed(x.data());
    return std::max(setup_.agents[k].limits.v_max, v);
  };
  const double d = std::hypot(a[0] - b[0], a[1] - b[1]);
  return d <= o.d_min + reach * (speed_bound(i, a) + speed_bound(j, b)) + o.collision_prune_margin;
}

void PlannerBase::add_collision(std::vector<OcpCollision>& rows, int a, Other b, int t, double d0,
                                bool* overlap) const {
  const PlannerOptions& o = setup_.options;
  const double d_req = o.d_min + o.safety_margin;
  if (d0 < o.d_min) *overlap = true;
  rows.push_back({a, b, t, d_req, false});
  // Already inside the margin (but not overlapping): from there d_min + margin can be out of
  // reach in the step or two before the row applies. Keep d_min hard and the margin as a soft
  // row, so the plan restores the margin when it can and never plans below d_min.
  if (d0 >= o.d_min && d0 < d_req - kPositionTolerance) {
    rows.back().soft = true;
    rows.push_back({a, b, t, o.d_min, false});
  }
}

void PlannerBase::set_hints(OcpProblem& problem, const OcpSolution& start) const {
  const Track& track = *setup_.track;
  for (auto& a : problem.agents) {
    const OcpSolution::AgentPart* part = start.find(a.id);
    double s = a.s_hint[0];
    for (int t = 1; t <= problem.T; ++t) {
      if (part != nullptr) s = track.project(part->x[t][0], part->x[t][1], s).s;
      a.s_hint[t] = s;
    }
  }
}

PlannerBase::Solved PlannerBase::solve_problem(OcpProblem& problem, const OcpSolution& start,
                                               const SolveSettings& settings, bool relaxed_start,
                                               Soften soften_mode) {
  // A solve's plan is usable when it converged, or when it stopped early (deadline, iteration
  // cap) at an iterate that satisfies every constraint.
  auto attempt = [&](const SolveSettings& ss, Solved& out) {
    out.tnlp = new OcpTnlp(problem);
    out.tnlp->set_start(start);
    out.report = runner_.solve(out.tnlp, ss);
    out.usable.reset();
    if (!out.tnlp->finalized()) return;
    if (out.report.ok()) {
      out.usable = PlanStatus::solved;
    } else {
      std::vector<double> x(out.tnlp->num_variables()), zl(x.size()), zu(x.size()),
          lam(out.tnlp->num_constraints());
      out.tnlp->pack(out.tnlp->solution(), x.data(), zl.data(), zu.data(), lam.data());
      if (out.tnlp->violation(x.data()) <= kPlanTolerance)
        out.usable = PlanStatus::fallback_iterate;
    }
  };
  // The soft problem: rows get slacks (ocp_problem.hpp); collisions too unless told otherwise.
  auto soften = [&] {
    for (auto& a : problem.agents) a.soft_track = true;
    if (soften_mode == Soften::all) {
      for (auto& c : problem.collisions) c.soft = true;
      for (auto& h : problem.half_planes) h.soft = true;
    }
  };
  Solved first;
  SolveSettings first_settings = settings;
  if (relaxed_start) {
    soften();
    first_settings.purpose = SolvePurpose::soft;
  }
  attempt(first_settings, first);
  first.first_report = first.report;
  first.iterations = first.report.iterations;
  // Out of iterations counts too (a pack's infeasibility often shows as a slow restoration);
  // out of time does not: the deadline has passed.
  const bool gave_up = first.report.outcome == SolveOutcome::infeasible ||
                       first.report.outcome == SolveOutcome::failed ||
                       first.report.outcome == SolveOutcome::iteration_limit;
  if (first.usable || !gave_up || relaxed_start) return first;
  // The nominal problem failed (a pack can leave it infeasible): solve the soft one, cold.
  soften();
  SolveSettings ss = settings;
  ss.warm = false;
  ss.purpose = SolvePurpose::soft;
  Solved second;
  attempt(ss, second);
  second.retried = true;
  second.first_report = first.report;
  second.iterations = first.iterations + second.report.iterations;
  if (second.usable) return second;
  first.retried = true;
  first.iterations = second.iterations;
  return first;
}

PlannerBase::StepSolve PlannerBase::solve_step(const PlanRequest& request,
                                               const SolveSettings& base) {
  StepSolve step;
  step.built = build(request);
  solve_built(step, base);
  return step;
}

void PlannerBase::solve_built(StepSolve& step, const SolveSettings& base) {
  const PlannerOptions& opt = setup_.options;
  Built& built = step.built;
  built.problem.track = setup_.track.get();
  const bool warm = opt.warm_start && warm_.has_value();
  OcpSolution start = shift_solution(warm ? *warm_ : OcpSolution{}, built.problem);
  set_hints(built.problem, start);
  SolveSettings settings = base;
  settings.warm = warm && start.has_duals;
  Solved solved = solve_problem(built.problem, start, settings, built.relaxed_start, Soften::all);
  step.first_report = solved.first_report;
  step.report = solved.report;
  step.iterations = solved.iterations;
  step.retried = solved.retried;
  step.plans.assign(setup_.agents.size(), std::nullopt);
  if (solved.usable) {
    const OcpSolution& sol = solved.tnlp->solution();
    step.objective = solved.tnlp->objective();
    for (const auto& part : sol.agents) step.plans[part.id] = Trajectory{part.x, part.u};
    warm_ = sol;
    step.solution = sol;
    step.usable = *solved.usable;
    // Flagged when the snapshot violated a constraint or the plan needed a slack. A soft solve
    // with every slack at zero is a solution of the nominal problem: solved (retried says how).
    if ((built.relaxed_start || solved.tnlp->max_slack() > 1e-6) &&
        step.usable == PlanStatus::solved)
      step.usable = PlanStatus::solved_relaxed;
  } else {
    warm_.reset();  // a failed iterate is a poor start: the next solve is cold
  }
}

Result<PlanResult> PlannerBase::plan(const PlanRequest& request) {
  const auto t0 = std::chrono::steady_clock::now();
  if (Status s = validate_request(request); !s) return s.error();
  runner_.take_observer_ms();
  update_progress(request);
  const PlannerOptions& opt = setup_.options;
  const Track& track = *setup_.track;

  SolveSettings settings;
  settings.max_iterations = request.max_iterations.value_or(opt.max_iterations);
  settings.tolerance = opt.tolerance;
  const double deadline_ms = request.deadline_ms.value_or(opt.deadline_ms);
  if (deadline_ms > 0) {
    settings.deadline = t0 + std::chrono::microseconds(static_cast<long>(deadline_ms * 1000));
  }
  StepSolve step = solve_step(request, settings);
  const Built& built = step.built;

  PlanResult result;
  result.ego = ego_;
  result.solver = opt.solver;
  result.solver_status = step.report.status;
  result.retried = step.retried;
  result.iterations = step.iterations;
  result.rounds = step.rounds;
  result.converged_rounds = step.converged_rounds;
  result.constraint_violation = step.report.constraint_violation;
  result.plans = step.plans;
  result.equilibrium = std::move(step.equilibrium);
  result.progress.assign(setup_.agents.size(), std::nullopt);
  for (size_t i = 0; i < setup_.agents.size(); ++i) {
    if (!s_[i]) continue;
    const Eigen::VectorXd& x = *request.states[i];
    Progress p;
    p.s = *s_[i];
    p.lap =
        track.closed() ? static_cast<int>(std::floor((p.s - track.start_s()) / track.length())) : 0;
    p.e = track.project(x[0], x[1], p.s).e;
    result.progress[i] = p;
  }

  const Eigen::VectorXd& x_ego = *request.states[ego_];
  const AgentLimits& lim = setup_.agents[ego_].limits;
  const Dynamics& model = *models_[ego_];
  const double s0 = s_[ego_].value_or(0.0);
  const bool usable = step.usable.has_value();
  if (usable) {
    result.status = *step.usable;
  } else {
    std::optional<Trajectory> plan;
    if (last_plan_ && static_cast<int>(last_plan_->controls.size()) == opt.horizon) {
      Trajectory shifted = shifted_plan(track, model, lim, *last_plan_, x_ego, s0, opt.dt);
      if (trajectory_violation(track, model, lim, shifted, s0, opt.dt, built.predicted,
                               opt.d_min) <= kPlanTolerance) {
        plan = std::move(shifted);
        result.status = PlanStatus::fallback_shifted;
      }
    }
    if (!plan) {
      plan = brake_plan(track, model, lim, x_ego, s0, opt.horizon, opt.dt);
      result.status = PlanStatus::fallback_brake;
    }
    result.plans[ego_] = std::move(*plan);
  }
  result.fallback = result.status != PlanStatus::solved;
  if (result.fallback) {
    switch (step.first_report.outcome) {
      case SolveOutcome::time_limit:
        result.reason = FallbackReason::time_limit;
        break;
      case SolveOutcome::iteration_limit:
        result.reason = FallbackReason::iteration_limit;
        break;
      case SolveOutcome::infeasible:
        result.reason = FallbackReason::infeasible;
        break;
      case SolveOutcome::converged:
      case SolveOutcome::acceptable:
        result.reason = FallbackReason::none;
        break;
      default:
        result.reason = FallbackReason::solver_error;
    }
    // A snapshot that already violates a constraint explains the failure (or the relaxation).
    const TrackFrame fr = track.project(x_ego[0], x_ego[1], s0);
    bool bad_start = built.relaxed_start || fr.w_left - fr.e < lim.radius - kPositionTolerance ||
                     fr.w_right + fr.e < lim.radius - kPositionTolerance;
    for (const auto& o : built.predicted)
      bad_start |= (Eigen::Vector2d(x_ego[0], x_ego[1]) - o[0]).norm() < opt.d_min;
    if (bad_start) result.reason = FallbackReason::infeasible_start;
  }
  result.alpha = built.alpha;
  // The returned plan is checked against what the planner assumed of the others: the joint plan's
  // trajectories when it planned them, the constant-velocity predictions otherwise.
  std::vector<std::vector<Eigen::Vector2d>> assumed;
  for (size_t i = 0; i < result.plans.size(); ++i) {
    if (static_cast<int>(i) == ego_ || !result.plans[i]) continue;
    std::vector<Eigen::Vector2d> p;
    for (const auto& x : result.plans[i]->states) p.emplace_back(x[0], x[1]);
    assumed.push_back(std::move(p));
  }
  if (assumed.empty()) assumed = built.predicted;
  result.plan_violation =
      trajectory_violation(track, model, lim, *result.plans[ego_], s0, opt.dt, assumed, opt.d_min);
  last_plan_ = result.plans[ego_];
  previous_request_ = request;
  last_s_ = s_;
  // solve_ms is the planning time; the certificate (on request) is timed on its own, and an
  // observer's time (a benchmark's re-solves) is left out.
  result.solve_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count() -
      runner_.take_observer_ms();
  if (usable && step.solution && !step.retried && !built.relaxed_start)
    after_solve(request, built, *step.solution, result);
  return result;
}

}  // namespace detail
}  // namespace rapid::solver
