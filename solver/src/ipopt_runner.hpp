#pragma once
// Internal: one Ipopt application, reused for every solve of a planner instance. Ipopt's string
// options are set in exactly one function (apply_options in the .cpp). Planners reach it through
// SolveRunner (solve_runner.hpp), which picks the solver.
#include <IpIpoptApplication.hpp>

#include "solve_types.hpp"

namespace rapid::solver::detail {

class IpoptRunner {
 public:
  IpoptRunner();
  // The TNLP is reference counted (Ipopt may keep it until the next solve): hold it in a SmartPtr.
  SolveReport solve(const Ipopt::SmartPtr<OcpTnlp>& problem, const SolveSettings& settings);
  // Not owned; null (the default) for none.
  void set_observer(SolveObserver* observer) { observer_ = observer; }

 private:
  Ipopt::SmartPtr<Ipopt::IpoptApplication> app_;
  SolveObserver* observer_ = nullptr;
};

const char* ipopt_status_name(int status);

}  // namespace rapid::solver::detail
