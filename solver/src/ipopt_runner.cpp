#include "ipopt_runner.hpp"

#include <malloc.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <time.h>
#include <unistd.h>

#include <mutex>

namespace rapid::solver::detail {
namespace {
// True while this thread is inside an Ipopt solve (see getrusage below).
thread_local bool t_in_solve = false;
}  // namespace
}  // namespace rapid::solver::detail

// Ipopt 3.11 times each of its internal tasks with getrusage: about 100 system calls per
// iteration, a large share of a millisecond solve. Its timings are never used here (deadlines are
// wall time, checked by the TNLP; max_cpu_time is disabled), and 3.11 has no option to turn them
// off. So while a solve runs on this thread, getrusage(RUSAGE_SELF) is answered from the
// monotonic clock (vDSO, no system call); every other call, and every call outside a solve, goes
// to the kernel unchanged. This definition interposes libc's for the whole process.
extern "C" int getrusage(int who, struct rusage* usage) {
  if (rapid::solver::detail::t_in_solve && who == RUSAGE_SELF && usage != nullptr) {
    timespec ts{};
    clock_gettime(CLOCK_MONOTONIC, &ts);
    *usage = rusage{};
    usage->ru_utime.tv_sec = ts.tv_sec;
    usage->ru_utime.tv_usec = ts.tv_nsec / 1000;
    return 0;
  }
  return static_cast<int>(syscall(SYS_getrusage, who, usage));
}

namespace rapid::solver::detail {

namespace {

// glibc returns freed heap to the OS above M_TRIM_THRESHOLD and serves large blocks by mmap;
// Ipopt frees and re-allocates its whole workspace every solve, which made glibc trim and
// re-fault it each time (measured: a large share of a small solve). Raise both thresholds once.
void tune_allocator_once() {
  static std::once_flag flag;
  std::call_once(flag, [] {
    mallopt(M_MMAP_THRESHOLD, 32 * 1024 * 1024);
    mallopt(M_TRIM_THRESHOLD, 256 * 1024 * 1024);
  });
}

// The one place Ipopt's options are set.
void apply_options(Ipopt::IpoptApplication& app, const SolveSettings& s) {
  Ipopt::OptionsList& o = *app.Options();
  o.SetIntegerValue("print_level", 0);
  o.SetStringValue("sb", "yes");
  o.SetStringValue("print_timing_statistics", "no");
  o.SetStringValue("hessian_approximation", "exact");
  o.SetStringValue("linear_solver", "mumps");
  o.SetIntegerValue("mumps_pivot_order", 0);  // AMD: about half the work of the default at N = 10
  o.SetIntegerValue("max_iter", s.max_iterations);
  o.SetNumericValue("tol", s.tolerance);
  o.SetNumericValue("acceptable_tol", 1e-4);
  o.SetIntegerValue("acceptable_iter", s.acceptable_stop ? 5 : 0);  // 0: never "acceptable"
  // An "acceptable" stop must still be feasible: the default 1e-2 let plans exceed the
  // quadrotor's speed bound by millimetres per second (the simulator had to clamp them).
  o.SetNumericValue("acceptable_constr_viol_tol", 1e-6);
  o.SetNumericValue("constr_viol_tol", 1e-6);
  o.SetNumericValue("max_cpu_time", 1e6);  // deadlines are wall time, enforced by the TNLP
  // Each MUMPS call has a large fixed cost here (Debian's MUMPS 5.5 recomputes its save/restore
  // sizes on every call): refine only when the residual asks for it (measured: -20% instructions).
  o.SetIntegerValue("min_refinement_steps", 0);
  if (s.warm) {
    // Warm start from the shifted previous primal-dual solution: a monotone barrier started
    // small, with small pushes off the bounds, so Ipopt stays where the previous solution was.
    o.SetStringValue("warm_start_init_point", "yes");
    o.SetStringValue("mu_strategy", "monotone");
    o.SetNumericValue("mu_init", s.warm_mu_init);
    o.SetNumericValue("warm_start_bound_push", s.warm_bound_push);
    o.SetNumericValue("warm_start_bound_frac", s.warm_bound_push);
    o.SetNumericValue("warm_start_slack_bound_push", s.warm_bound_push);
    o.SetNumericValue("warm_start_slack_bound_frac", s.warm_bound_push);
    o.SetNumericValue("warm_start_mult_bound_push", s.warm_bound_push);
  } else {
    o.SetStringValue("warm_start_init_point", "no");
    o.SetStringValue("mu_strategy", "adaptive");
    o.SetNumericValue("mu_init", 0.1);
  }
}

SolveOutcome classify(Ipopt::ApplicationReturnStatus status, bool deadline_hit) {
  switch (status) {
    case Ipopt::Solve_Succeeded:
      return SolveOutcome::converged;
    case Ipopt::Solved_To_Acceptable_Level:
      return SolveOutcome::acceptable;
    case Ipopt::Maximum_Iterations_Exceeded:
      return SolveOutcome::iteration_limit;
    case Ipopt::Maximum_CpuTime_Exceeded:
      return SolveOutcome::time_limit;
    case Ipopt::User_Requested_Stop:
      return deadline_hit ? SolveOutcome::time_limit : SolveOutcome::failed;
    case Ipopt::Infeasible_Problem_Detected:
      return SolveOutcome::infeasible;
    default:
      return SolveOutcome::failed;
  }
}

}  // namespace

const char* ipopt_status_name(int status) {
  switch (status) {
    case Ipopt::Solve_Succeeded:
      return "Solve_Succeeded";
    case Ipopt::Solved_To_Acceptable_Level:
      return "Solved_To_Acceptable_Level";
    case Ipopt::Infeasible_Problem_Detected:
      return "Infeasible_Problem_Detected";
    case Ipopt::Search_Direction_Becomes_Too_Small:
      return "Search_Direction_Becomes_Too_Small";
    case Ipopt::Diverging_Iterates:
      return "Diverging_Iterates";
    case Ipopt::User_Requested_Stop:
      return "User_Requested_Stop";
    case Ipopt::Feasible_Point_Found:
      return "Feasible_Point_Found";
    case Ipopt::Maximum_Iterations_Exceeded:
      return "Maximum_Iterations_Exceeded";
    case Ipopt::Restoration_Failed:
      return "Restoration_Failed";
    case Ipopt::Error_In_Step_Computation:
      return "Error_In_Step_Computation";
    case Ipopt::Maximum_CpuTime_Exceeded:
      return "Maximum_CpuTime_Exceeded";
    case Ipopt::Not_Enough_Degrees_Of_Freedom:
      return "Not_Enough_Degrees_Of_Freedom";
    case Ipopt::Invalid_Problem_Definition:
      return "Invalid_Problem_Definition";
    case Ipopt::Invalid_Option:
      return "Invalid_Option";
    case Ipopt::Invalid_Number_Detected:
      return "Invalid_Number_Detected";
    case Ipopt::Unrecoverable_Exception:
      return "Unrecoverable_Exception";
    case Ipopt::NonIpopt_Exception_Thrown:
      return "NonIpopt_Exception_Thrown";
    case Ipopt::Insufficient_Memory:
      return "Insufficient_Memory";
    case Ipopt::Internal_Error:
      return "Internal_Error";
  }
  return "Unknown_Status";
}

IpoptRunner::IpoptRunner() : app_(IpoptApplicationFactory()) {
  tune_allocator_once();
  app_->RethrowNonIpoptException(false);
  // "" reads no options file: a stray ipopt.opt in the working directory must not change plans.
  app_->Initialize("");
}

SolveReport IpoptRunner::solve(const Ipopt::SmartPtr<OcpTnlp>& tnlp,
                               const SolveSettings& settings) {
  OcpTnlp& problem = *tnlp;
  const auto t0 = std::chrono::steady_clock::now();
  apply_options(*app_, settings);
  problem.set_deadline(settings.deadline);
  Ipopt::ApplicationReturnStatus status = Ipopt::Internal_Error;
  t_in_solve = true;
  try {
    status = app_->OptimizeTNLP(Ipopt::SmartPtr<Ipopt::TNLP>(Ipopt::GetRawPtr(tnlp)));
  } catch (...) {
    status = Ipopt::NonIpopt_Exception_Thrown;
  }
  t_in_solve = false;
  SolveReport r;
  r.wall_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  r.outcome = problem.finalized() ? classify(status, problem.deadline_hit()) : SolveOutcome::failed;
  r.status = ipopt_status_name(status);
  r.iterations = problem.iterations();
  r.kkt_residual = problem.kkt().residual();
  r.constraint_violation = problem.kkt().constraint_violation;
  if (observer_ != nullptr) observer_->on_solve(problem, settings, r);
  return r;
}

}  // namespace rapid::solver::detail
