#pragma once
// The judge's reference (docs/solver_judge.md): Ipopt from a recorded problem's own start (the
// same warm-start options the planner used), at tol 1e-8, with the "acceptable" stop disabled
// and a generous iteration cap; its final point measured by kkt_error.
#include <optional>
#include <string>

#include "ipopt_runner.hpp"
#include "kkt_error.hpp"
#include "ocp_corpus.hpp"

namespace rapid::io {

inline constexpr double kReferenceTolerance = 1e-8;
inline constexpr int kReferenceMaxIterations = 3000;

struct ReferenceResult {
  std::string status;
  bool converged = false;  // Ipopt's Solve_Succeeded
  int iterations = 0;
  double objective = 0;
  solver::detail::KktError kkt;
  solver::detail::NlpPoint point;
};

// `warm_mu`: a warm start's initial barrier parameter and bound pushes (default: production's,
// SolveSettings).
ReferenceResult reference_solve(const CorpusEntry& entry, solver::detail::IpoptRunner& runner,
                                int max_iterations = kReferenceMaxIterations,
                                double tolerance = kReferenceTolerance,
                                std::optional<double> warm_mu = std::nullopt);

// f and sum |g| at the entry's start: what the recorder wrote as at_start (the rebuild check).
void start_values(const CorpusEntry& entry, double* objective, double* g_l1);

}  // namespace rapid::io
