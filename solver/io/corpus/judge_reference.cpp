#include "judge_reference.hpp"

#include <cmath>

#include "ocp_tnlp.hpp"

namespace rapid::io {

namespace sd = solver::detail;

ReferenceResult reference_solve(const CorpusEntry& e, sd::IpoptRunner& runner, int max_iterations,
                                double tolerance, std::optional<double> warm_mu) {
  Ipopt::SmartPtr<sd::OcpTnlp> tnlp = new sd::OcpTnlp(e.problem);
  tnlp->set_start_flat(e.start.x, e.start.z_l, e.start.z_u, e.start.lambda, e.has_duals);
  sd::SolveSettings s;
  s.warm = e.warm;
  s.max_iterations = max_iterations;
  s.tolerance = tolerance;
  s.acceptable_stop = false;
  if (warm_mu) s.warm_mu_init = s.warm_bound_push = *warm_mu;
  const sd::SolveReport r = runner.solve(tnlp, s);
  ReferenceResult out;
  out.status = r.status;
  out.converged = r.status == "Solve_Succeeded";
  out.iterations = r.iterations;
  out.objective = tnlp->objective();
  out.point = {tnlp->final_x(), tnlp->final_z_l(), tnlp->final_z_u(), tnlp->final_lambda()};
  out.kkt = sd::kkt_error(e.problem, out.point);
  return out;
}

void start_values(const CorpusEntry& e, double* objective, double* g_l1) {
  const sd::NlpValues v = sd::evaluate_nlp(e.problem, e.start.x, objective);
  double sum = 0;
  for (double g : v.g) sum += std::abs(g);
  *g_l1 = sum;
}

}  // namespace rapid::io
