// RAPID: the joint potential-game OCP of Theorem 1 over every present agent, with Algorithm 1's
// adaptive aggressiveness. Its solution is a generalized Nash equilibrium of the racing game; the
// ego applies its own part.
#include <algorithm>
#include <cmath>

#include "certificate.hpp"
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

  void after_solve(const PlanRequest& r, const Built& b, const OcpSolution& solution,
                   PlanResult& result) override {
    if (!r.certify) return;
    CertifySettings cs;
    OcpProblem joint = b.problem;
    joint.track = setup_.track.get();
    // The hints the solve used are in the TNLP's copy; recompute them from the solution.
    for (auto& a : joint.agents) {
      const auto* part = solution.find(a.id);
      double s = a.s_hint[0];
      for (int t = 1; t <= joint.T; ++t) {
        s = joint.track->project(part->x[t][0], part->x[t][1], s).s;
        a.s_hint[t] = s;
      }
    }
    result.certificate = certify(joint, solution, b.alpha, b.cost_weights, runner_, cs);
  }
};

}  // namespace

std::unique_ptr<Planner> make_rapid_planner(const RaceSetup& setup, int ego) {
  return std::make_unique<RapidPlanner>(setup, ego);
}

}  // namespace rapid::solver::detail
