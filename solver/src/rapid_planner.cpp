// RAPID: the joint potential-game OCP of Theorem 1 over every present agent, with Algorithm 1's
// adaptive aggressiveness. Its solution is a generalized Nash equilibrium of the racing game; the
// ego applies its own part.
#include <algorithm>
#include <chrono>
#include <cmath>

#include "certificate.hpp"
#include "equilibrium_selection.hpp"
#include "planner_base.hpp"
#include "rapid_planner.hpp"

namespace rapid::solver::detail {

double adaptive_alpha(const PlannerOptions& o, const std::vector<Eigen::Vector2d>& positions,
                      int ego_k) {
  const int n = static_cast<int>(positions.size());
  if (n < 2) return o.alpha_inactive;
  double sum = 0;
  for (int i = 0; i < n; ++i) sum += (positions[ego_k] - positions[i]).squaredNorm();
  return sum > (n - 1) * o.active_threshold_m2 ? o.alpha_inactive : o.alpha_active;
}

namespace {

class RapidPlanner final : public PlannerBase {
 public:
  RapidPlanner(const RaceSetup& setup, int ego) : PlannerBase(PlannerKind::rapid, setup, ego) {}

 private:
  Built build(const PlanRequest& r) override {
    Built b;
    b.problem = empty_problem();
    OcpProblem& p = b.problem;
    const PlannerOptions& o = setup_.options;
    std::vector<Eigen::Vector2d> now;
    for (size_t i = 0; i < r.states.size(); ++i) {
      if (!r.states[i]) continue;
      if (static_cast<int>(i) == ego_) b.ego_k = static_cast<int>(p.agents.size());
      p.agents.push_back(make_agent(static_cast<int>(i), *r.states[i], &b.relaxed_start));
      now.emplace_back((*r.states[i])[0], (*r.states[i])[1]);
      if (static_cast<int>(i) != ego_) b.predicted.push_back(predict(static_cast<int>(i), r));
    }
    b.alpha = adaptive_alpha(o, now, b.ego_k);
    const int K = static_cast<int>(p.agents.size());
    b.cost_weights.assign(K, std::vector<double>(K, 0.0));
    for (int a = 0; a < K; ++a) {
      for (int c = a + 1; c < K; ++c) {
        const Eigen::VectorXd& xa = p.agents[a].x0;
        const Eigen::VectorXd& xc = p.agents[c].x0;
        const double d0 = std::hypot(xa[0] - xc[0], xa[1] - xc[1]);
        const double alpha_ac =
            !o.attract_inside_margin && d0 < o.d_min + o.safety_margin ? 0.0 : b.alpha;
        b.cost_weights[a][c] = b.cost_weights[c][a] = alpha_ac;  // J^a's and J^c's weight
        // The paper's attraction sum runs over t = 0..T-1; t = 0 is a constant.
        if (alpha_ac > 0) {
          for (int t = 1; t < p.T; ++t) p.pair_costs.push_back({a, {false, c}, t, alpha_ac});
        }
        if (!may_meet(p.agents[a].id, p.agents[c].id, r)) continue;
        const int first = std::max(
            1, std::min(p.agents[a].model->position_lag(), p.agents[c].model->position_lag()));
        for (int t = first; t <= p.T; ++t)
          add_collision(p.collisions, a, {false, c}, t, d0, &b.relaxed_start);
      }
    }
    return b;
  }

  StepSolve solve_step(const PlanRequest& r, const SolveSettings& base) override {
    const PlannerOptions& o = setup_.options;
    StepSolve step;
    step.built = build(r);
    const bool ego_best = o.equilibrium == EquilibriumSelection::ego_best;
    // A snapshot that violates a constraint has no hard candidate: today's (soft) plan.
    const bool select = ego_best && !step.built.relaxed_start;
    // The hard problem as built: the warm solve may soften its own copy (the soft retry).
    OcpProblem hard;
    if (select) {
      hard = step.built.problem;
      hard.track = setup_.track.get();
    }
    solve_built(step, base);
    if (select) select_equilibrium(hard, base, step);
    if (ego_best && !select) step.equilibrium = EquilibriumChoice{};
    return step;
  }

  // Today's solve (step) is the warm start's candidate; the other starts are solved here, each
  // candidate certified, and the chosen one replaces today's plan and becomes the next warm start.
  void select_equilibrium(OcpProblem& hard, const SolveSettings& base, StepSolve& step) {
    const auto t0 = std::chrono::steady_clock::now();
    const PlannerOptions& o = setup_.options;
    const Built& b = step.built;
    EquilibriumChoice choice;
    std::vector<OcpSolution> solutions;
    std::vector<SolveReport> reports;
    auto add = [&](EquilibriumStart kind, bool converged, double potential,
                   const OcpSolution* solution) {
      EquilibriumCandidate c;
      c.start = kind;
      c.converged = converged;
      c.potential = potential;
      if (converged) {
        const Certificate cert = certify_solution(hard, b, *solution);
        bool all = true;
        for (const auto& a : cert.agents) all = all && a.warm_converged && a.cold_converged;
        c.nash_gap_warm = cert.nash_gap_warm;
        c.certified = all && cert.nash_gap_warm <= kNashGapTolerance;
        c.ego_cost = cert.agents[b.ego_k].joint_cost;
        c.kept = c.certified;
      }
      choice.candidates.push_back(c);
    };
    // Warm: today's solve, a candidate only when the hard problem converged without slack.
    const bool warm_ok = step.usable == PlanStatus::solved && !step.retried && step.solution;
    solutions.push_back(warm_ok ? *step.solution : OcpSolution{});
    reports.push_back(step.report);
    add(EquilibriumStart::warm, warm_ok, step.objective, &solutions.back());
    for (int k = 1; k < o.equilibrium_starts; ++k) {
      if (base.deadline && std::chrono::steady_clock::now() >= *base.deadline) break;
      const EquilibriumStart kind = k == 1 ? EquilibriumStart::hold_line : EquilibriumStart::cold;
      OcpProblem p = hard;
      const double gap = o.d_min + o.safety_margin;
      const double near = gap + 2 * o.horizon * o.dt * setup_.agents[ego_].limits.v_max;
      OcpSolution start = kind == EquilibriumStart::hold_line
                              ? hold_line_start(p, b.ego_k, gap, near)
                              : cold_start(p);
      set_hints(p, start);
      Ipopt::SmartPtr<OcpTnlp> tnlp = new OcpTnlp(p);
      tnlp->set_start(start);
      SolveSettings ss = base;
      ss.warm = false;
      ss.purpose = SolvePurpose::nominal;
      const SolveReport report = runner_.solve(tnlp, ss);
      step.iterations += report.iterations;
      const bool ok = tnlp->finalized() && report.ok() && tnlp->max_slack() <= 1e-6;
      solutions.push_back(ok ? tnlp->solution() : OcpSolution{});
      reports.push_back(report);
      add(kind, ok, ok ? tnlp->objective() : 0.0, &solutions.back());
    }
    for (const auto& c : choice.candidates) choice.kept += c.kept ? 1 : 0;
    const int chosen = choose_candidate(choice.candidates);
    if (chosen >= 0) {
      choice.chosen = choice.candidates[chosen].start;
      if (choice.chosen != EquilibriumStart::warm) {
        const OcpSolution& sol = solutions[chosen];
        step.plans.assign(setup_.agents.size(), std::nullopt);
        for (const auto& part : sol.agents) step.plans[part.id] = Trajectory{part.x, part.u};
        warm_ = sol;  // the executed candidate is the next warm start
        step.solution = sol;
        step.usable = PlanStatus::solved;
        step.report = reports[chosen];
        step.objective = choice.candidates[chosen].potential;
        // The executed plan comes from a nominal solve: no soft retry behind it.
        step.retried = false;
        step.built.problem = std::move(hard);  // what the certificate on request checks
      }
    }
    choice.ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    step.equilibrium = std::move(choice);
  }

  // The certificate of `solution` of `problem` (the hard problem as built), with hints
  // recomputed from the solution (the solve's are in the TNLP's copy).
  Certificate certify_solution(const OcpProblem& problem, const Built& b,
                               const OcpSolution& solution) {
    OcpProblem joint = problem;
    joint.track = setup_.track.get();
    for (auto& a : joint.agents) {
      const auto* part = solution.find(a.id);
      double s = a.s_hint[0];
      for (int t = 1; t <= joint.T; ++t) {
        s = joint.track->project(part->x[t][0], part->x[t][1], s).s;
        a.s_hint[t] = s;
      }
    }
    return certify(joint, solution, b.alpha, b.cost_weights, runner_, CertifySettings{});
  }

  void after_solve(const PlanRequest& r, const Built& b, const OcpSolution& solution,
                   PlanResult& result) override {
    if (!r.certify) return;
    result.certificate = certify_solution(b.problem, b, solution);
  }
};

}  // namespace

std::unique_ptr<Planner> make_rapid_planner(const RaceSetup& setup, int ego) {
  return std::make_unique<RapidPlanner>(setup, ego);
}

}  // namespace rapid::solver::detail
