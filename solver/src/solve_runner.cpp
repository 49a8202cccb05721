#include "solve_runner.hpp"

#include <algorithm>

#include "kkt_error.hpp"

namespace rapid::solver::detail {

const char* to_string(SolvePurpose purpose) {
  switch (purpose) {
    case SolvePurpose::nominal:
      return "nominal";
    case SolvePurpose::soft:
      return "soft";
    case SolvePurpose::best_response_warm:
      return "best_response_warm";
    case SolvePurpose::best_response_cold:
      return "best_response_cold";
  }
  return "unknown";
}

SolveOutcome outcome_of(IpmStatus status) {
  switch (status) {
    case IpmStatus::converged:
      return SolveOutcome::converged;
    case IpmStatus::acceptable:
      return SolveOutcome::acceptable;
    case IpmStatus::iteration_limit:
      return SolveOutcome::iteration_limit;
    case IpmStatus::time_limit:
      return SolveOutcome::time_limit;
    case IpmStatus::infeasible:
      return SolveOutcome::infeasible;
    case IpmStatus::restoration_failed:
    case IpmStatus::error:
      return SolveOutcome::failed;
  }
  return SolveOutcome::failed;
}

SolveRunner::SolveRunner(SolverKind kind) : kind_(kind) {
  if (kind_ == SolverKind::ipopt) {
    ipopt_ = std::make_unique<IpoptRunner>();
  } else {
    ipm_ = std::make_unique<IpmWorkspace>();
  }
}

SolveRunner::~SolveRunner() = default;

SolveReport SolveRunner::solve(const Ipopt::SmartPtr<OcpTnlp>& problem,
                               const SolveSettings& settings) {
  const SolveReport r =
      kind_ == SolverKind::ipopt ? ipopt_->solve(problem, settings) : solve_ipm(*problem, settings);
  if (observer_ != nullptr) {
    const auto t0 = std::chrono::steady_clock::now();
    observer_->on_solve(*problem, settings, r);
    observer_ms_ +=
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  }
  return r;
}

SolveReport SolveRunner::solve_ipm(OcpTnlp& problem, const SolveSettings& settings) {
  const auto t0 = std::chrono::steady_clock::now();
  IpmStart& start = ipm_start_;
  start.x = problem.start_x();
  start.warm = settings.warm;
  start.has_duals = settings.warm && problem.start_has_duals();
  if (start.has_duals) {
    start.z_l = problem.start_z_l();
    start.z_u = problem.start_z_u();
    start.lambda = problem.start_lambda();
  }
  IpmOptions options;
  options.max_iterations = settings.max_iterations;
  options.warm_mu_init = settings.warm_mu_init;
  options.warm_bound_push = settings.warm_bound_push;
  options.deadline = settings.deadline;
  ipm_solve(problem.problem(), start, options, *ipm_, ipm_result_);
  IpmResult& q = ipm_result_;
  SolveReport r;
  r.status = to_string(q.status);
  r.iterations = q.iterations;
  // A point of the right size (every status but a setup error has one): recorded as Ipopt's
  // final point is, with the residuals Ipopt reports (unscaled, max norm).
  if (q.point.x.size() == problem.start_x().size()) {
    // ipm relaxes the bounds slightly (IpmOptions::bound_relax), so a variable may end up to
    // ~1e-8 outside its own: put it back, as Ipopt does (its honor_original_bounds).
    const int n = problem.num_variables(), m = problem.num_constraints();
    xl_.resize(n);
    xu_.resize(n);
    gl_.resize(m);
    gu_.resize(m);
    problem.get_bounds_info(n, xl_.data(), xu_.data(), m, gl_.data(), gu_.data());
    for (int i = 0; i < n; ++i) q.point.x[i] = std::clamp(q.point.x[i], xl_[i], xu_[i]);
    const KktError k = kkt_error(problem.problem(), q.point);
    OcpKkt kkt;
    kkt.constraint_violation = k.constraint_violation;
    kkt.dual_infeasibility = k.stationarity_unscaled;
    kkt.complementarity = k.complementarity_product;
    problem.set_result(q.point.x, q.point.z_l, q.point.z_u, q.point.lambda, q.objective,
                       q.iterations, kkt, q.status == IpmStatus::time_limit);
    r.outcome = outcome_of(q.status);
    r.kkt_residual = kkt.residual();
    r.constraint_violation = kkt.constraint_violation;
  } else {
    r.outcome = SolveOutcome::failed;
  }
  r.wall_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return r;
}

}  // namespace rapid::solver::detail
