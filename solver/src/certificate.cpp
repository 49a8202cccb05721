#include "certificate.hpp"

#include <algorithm>

namespace rapid::solver::detail {

double agent_cost(const Track& track, int i,
                  const std::vector<std::vector<Eigen::Vector2d>>& positions,
                  const std::vector<double>& weights, double s_hint_T) {
  const std::vector<Eigen::Vector2d>& p = positions[i];
  const int T = static_cast<int>(p.size()) - 1;
  double cost = -track.project(p[T].x(), p[T].y(), s_hint_T).s;
  for (int t = 0; t < T; ++t) {
    for (size_t j = 0; j < positions.size(); ++j) {
      if (static_cast<int>(j) != i) cost += weights[j] * (p[t] - positions[j][t]).squaredNorm();
    }
  }
  return cost;
}

double agent_cost(const Track& track, int i,
                  const std::vector<std::vector<Eigen::Vector2d>>& positions, double alpha,
                  double s_hint_T) {
  return agent_cost(track, i, positions, std::vector<double>(positions.size(), alpha), s_hint_T);
}

namespace {

std::vector<Eigen::Vector2d> positions_of(const OcpSolution::AgentPart& part) {
  std::vector<Eigen::Vector2d> out;
  for (const auto& x : part.x) out.emplace_back(x[0], x[1]);
  return out;
}

}  // namespace

Certificate certify(const OcpProblem& joint, const OcpSolution& solution, double alpha,
                    SolveRunner& runner, const CertifySettings& settings) {
  const size_t K = joint.agents.size();
  return certify(joint, solution, alpha,
                 std::vector<std::vector<double>>(K, std::vector<double>(K, alpha)), runner,
                 settings);
}

Certificate certify(const OcpProblem& joint, const OcpSolution& solution, double alpha,
                    const std::vector<std::vector<double>>& weights, SolveRunner& runner,
                    const CertifySettings& settings) {
  Certificate cert;
  cert.alpha = alpha;
  const int K = static_cast<int>(joint.agents.size());
  const int T = joint.T;
  std::vector<std::vector<Eigen::Vector2d>> joint_pos(K);
  for (int k = 0; k < K; ++k) joint_pos[k] = positions_of(*solution.find(joint.agents[k].id));

  for (int k = 0; k < K; ++k) {
    const OcpAgent& me = joint.agents[k];
    // Agent k's own problem: the others are obstacles along their planned trajectories.
    OcpProblem br;
    br.T = T;
    br.dt = joint.dt;
    br.track = joint.track;
    br.agents.push_back(me);
    br.agents[0].progress_weight = 1.0;  // J^k's own progress term
    std::vector<int> obstacle_of(K, -1);
    for (int j = 0; j < K; ++j) {
      if (j == k) continue;
      obstacle_of[j] = static_cast<int>(br.obstacles.size());
      br.obstacles.push_back(OcpObstacle{joint.agents[j].id, joint_pos[j]});
      if (weights[k][j] > 0) {
        for (int t = 1; t < T; ++t)
          br.pair_costs.push_back({0, {true, obstacle_of[j]}, t, weights[k][j]});
      }
    }
    const int lag = std::max(1, me.model->position_lag());
    for (const auto& c : joint.collisions) {
      if (c.t < lag || c.b.obstacle) continue;
      if (c.a == k || c.b.index == k) {
        const int other = c.a == k ? c.b.index : c.a;
        br.collisions.push_back({0, {true, obstacle_of[other]}, c.t, c.d_min});
      }
    }
    for (const auto& c : joint.collisions) {  // obstacles of the joint problem stay obstacles
      if (c.b.obstacle && c.a == k && c.t >= lag) {
        const int idx = static_cast<int>(br.obstacles.size());
        br.obstacles.push_back(joint.obstacles[c.b.index]);
        br.collisions.push_back({0, {true, idx}, c.t, c.d_min});
      }
    }

    BestResponseCheck check;
    check.agent = me.id;
    const double hint = me.s_hint[T];
    check.joint_cost = agent_cost(*joint.track, k, joint_pos, weights[k], hint);

    auto run = [&](bool warm, double& cost, std::string& status, double& kkt, bool& converged) {
      OcpSolution start;
      start.T = T;
      if (warm) {
        start.agents.push_back(*solution.find(me.id));
        start.has_duals = solution.has_duals;
        for (const auto& c : solution.collisions) {
          if (c.b_obstacle) continue;
          if (c.a_id == me.id || c.b_id == me.id) {
            OcpSolution::CollisionPart cp = c;
            cp.a_id = me.id;
            cp.b_id = c.a_id == me.id ? c.b_id : c.a_id;
            cp.b_obstacle = true;
            start.collisions.push_back(cp);
          }
        }
      } else {
        start.agents.push_back(cold_guess(*br.track, me, T, br.dt));
      }
      Ipopt::SmartPtr<OcpTnlp> tnlp = new OcpTnlp(br);
      tnlp->set_start(start);
      SolveSettings s;
      s.warm = warm && start.has_duals;
      s.purpose = warm ? SolvePurpose::best_response_warm : SolvePurpose::best_response_cold;
      s.max_iterations = settings.max_iterations;
      s.tolerance = settings.tolerance;
      const SolveReport r = runner.solve(tnlp, s);
      status = r.status;
      kkt = r.kkt_residual;
      converged = r.ok();
      std::vector<std::vector<Eigen::Vector2d>> pos = joint_pos;
      if (tnlp->finalized()) pos[k] = positions_of(tnlp->solution().agents[0]);
      cost = agent_cost(*joint.track, k, pos, weights[k], hint);
    };
    run(true, check.warm_cost, check.warm_status, check.warm_kkt, check.warm_converged);
    run(false, check.cold_cost, check.cold_status, check.cold_kkt, check.cold_converged);
    check.warm_gain = check.joint_cost - check.warm_cost;
    check.cold_gain = check.joint_cost - check.cold_cost;
    // A best response that did not converge proves nothing about the gap; it is still reported.
    if (check.warm_converged) cert.nash_gap_warm = std::max(cert.nash_gap_warm, check.warm_gain);
    if (check.cold_converged) cert.nash_gap_cold = std::max(cert.nash_gap_cold, check.cold_gain);
    cert.agents.push_back(std::move(check));
  }
  return cert;
}

}  // namespace rapid::solver::detail
