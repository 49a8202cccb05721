// SE-IBR, the paper's baseline: sensitivity-enhanced iterated best response (Wang, Spica and
// Schwager; reconstructed in ../shared/BASELINE_SEIBR.md, our reading in docs/seibr.md).
//
// Each planning step runs rounds of best responses: every iterated agent (the ego and the
// opponents within seibr_neighbourhood) solves its own problem against the others' latest plans,
// the ego last, until no plan moves more than seibr_tolerance or seibr_max_rounds. A best
// response keeps its agent on the far side of a half-plane through each other agent's planned
// position (the collision constraint linearised at the previous iterate). The ego's objective adds
// the sensitivity term alpha_s * sum_j sum_k mu_j^k beta_ij^k^T p_k: mu_j^k >= 0 is the multiplier
// of opponent j's own half-plane against the ego at step k in j's latest best response (Ipopt
// reports -mu: the row is a lower bound), beta_ij^k the unit vector from j to the ego; moving
// toward j lowers the cost, which is what makes the ego block. Opponents use alpha_s = 0.
#include <algorithm>
#include <cmath>

#include "planner_base.hpp"
#include "rapid_planner.hpp"

namespace rapid::solver::detail {

namespace {

class SeibrPlanner final : public PlannerBase {
 public:
  SeibrPlanner(const RaceSetup& setup, int ego)
      : PlannerBase(PlannerKind::seibr, setup, ego), warm_br_(setup.agents.size()) {}

  void reset() override {
    PlannerBase::reset();
    std::fill(warm_br_.begin(), warm_br_.end(), std::nullopt);
  }

 private:
  // Not used: solve_step builds one problem per best response.
  Built build(const PlanRequest&) override { return {}; }

  StepSolve solve_step(const PlanRequest& r, const SolveSettings& base) override {
    const PlannerOptions& o = setup_.options;
    const int N = static_cast<int>(r.states.size());
    const int T = o.horizon;
    StepSolve step;
    step.plans.assign(N, std::nullopt);
    Built& built = step.built;
    const Eigen::Vector2d p_ego((*r.states[ego_])[0], (*r.states[ego_])[1]);

    // Who is iterated (the ego and its neighbourhood) and who is a constant-velocity obstacle.
    std::vector<int> iterated, fixed;
    for (int i = 0; i < N; ++i) {
      if (!r.states[i]) continue;
      if (i != ego_) built.predicted.push_back(predict(i, r));
      if (i == ego_) continue;
      const Eigen::Vector2d p((*r.states[i])[0], (*r.states[i])[1]);
      ((p - p_ego).norm() <= o.seibr_neighbourhood ? iterated : fixed).push_back(i);
    }
    iterated.push_back(ego_);  // the ego solves last in every round

    // Every iterated agent's own problem skeleton, its start (warm: its last best response
    // shifted one step) and its current plan.
    struct Member {
      int id;
      OcpAgent agent;
      OcpSolution solution;
      std::vector<Eigen::Vector2d> plan;  // positions t = 0..T
      bool relaxed_start = false;
    };
    std::vector<Member> members;
    for (int id : iterated) {
      Member m;
      m.id = id;
      m.agent = make_agent(id, *r.states[id], &m.relaxed_start);
      OcpProblem single = empty_problem();
      single.agents.push_back(m.agent);
      const bool warm = o.warm_start && warm_br_[id].has_value();
      m.solution = shift_solution(warm ? *warm_br_[id] : OcpSolution{}, single);
      set_hints(single, m.solution);
      m.agent = single.agents[0];
      m.plan = positions(m.solution.agents[0]);
      members.push_back(std::move(m));
    }
    const Member& ego_member = members.back();
    built.relaxed_start = ego_member.relaxed_start;

    std::vector<std::vector<Eigen::Vector2d>> fixed_paths;
    for (int j : fixed) fixed_paths.push_back(predict(j, r));

    bool ego_usable = false;
    step.converged_rounds = false;
    for (int round = 0; round < o.seibr_max_rounds; ++round) {
      step.rounds = round + 1;
      double moved = 0;
      for (size_t m = 0; m < members.size(); ++m) {
        Member& me = members[m];
        const bool is_ego = me.id == ego_;
        if (is_ego && round > 0 && ego_usable && base.deadline &&
            std::chrono::steady_clock::now() >= *base.deadline)
          break;  // out of time: keep the ego's best response from the previous round
        overlap_ = false;
        OcpProblem br = best_response_problem(me.agent, me.plan, members_positions(members, m),
                                              members_ids(members, m), fixed_paths, fixed, r);
        if (overlap_) me.relaxed_start = true;
        if (is_ego) built.relaxed_start = me.relaxed_start;
        if (is_ego && o.seibr_alpha_s > 0) add_sensitivity(br, members, m);
        SolveSettings ss = base;
        ss.warm = me.solution.has_duals;
        ss.round = round;
        // The ego's collision rows are never relaxed (the baseline's rule: the safe plan
        // instead), except when the snapshot already violates one: no plan can then meet it.
        Solved solved =
            solve_problem(br, me.solution, ss, me.relaxed_start,
                          is_ego && !me.relaxed_start ? Soften::track_only : Soften::all);
        step.iterations += solved.iterations;
        if (is_ego) {
          step.first_report = solved.first_report;
          step.report = solved.report;
          step.retried = solved.retried;
        }
        if (!solved.usable) {
          if (is_ego) ego_usable = false;
          continue;  // an opponent that fails keeps its previous plan
        }
        const OcpSolution& sol = solved.tnlp->solution();
        const std::vector<Eigen::Vector2d> plan = positions(sol.agents[0]);
        for (int t = 0; t <= T; ++t) moved = std::max(moved, (plan[t] - me.plan[t]).norm());
        me.plan = plan;
        me.solution = sol;
        if (is_ego) {
          ego_usable = true;
          step.usable = *solved.usable;
          if ((me.relaxed_start || solved.tnlp->max_slack() > 1e-6) &&
              step.usable == PlanStatus::solved)
            step.usable = PlanStatus::solved_relaxed;
        }
      }
      if (moved <= o.seibr_tolerance) {
        step.converged_rounds = true;
        break;
      }
    }
    if (!ego_usable) step.usable.reset();
    for (Member& me : members) {
      const auto& part = me.solution.agents[0];
      if (me.id != ego_ || ego_usable) step.plans[me.id] = Trajectory{part.x, part.u};
      if (me.solution.has_duals) warm_br_[me.id] = me.solution;
    }
    if (!ego_usable) warm_br_[ego_].reset();
    return step;
  }

  static std::vector<Eigen::Vector2d> positions(const OcpSolution::AgentPart& part) {
    std::vector<Eigen::Vector2d> p;
    for (const auto& x : part.x) p.emplace_back(x[0], x[1]);
    return p;
  }
  template <typename M>
  static std::vector<std::vector<Eigen::Vector2d>> members_positions(const std::vector<M>& ms,
                                                                     size_t skip) {
    std::vector<std::vector<Eigen::Vector2d>> out;
    for (size_t k = 0; k < ms.size(); ++k)
      if (k != skip) out.push_back(ms[k].plan);
    return out;
  }
  template <typename M>
  static std::vector<int> members_ids(const std::vector<M>& ms, size_t skip) {
    std::vector<int> out;
    for (size_t k = 0; k < ms.size(); ++k)
      if (k != skip) out.push_back(ms[k].id);
    return out;
  }

  // Agent `me` alone; the iterated others behind half-planes through their planned positions,
  // the far ones as constant-velocity obstacles.
  OcpProblem best_response_problem(const OcpAgent& me, const std::vector<Eigen::Vector2d>& mine,
                                   const std::vector<std::vector<Eigen::Vector2d>>& others,
                                   const std::vector<int>& other_ids,
                                   const std::vector<std::vector<Eigen::Vector2d>>& fixed_paths,
                                   const std::vector<int>& fixed_ids, const PlanRequest& r) {
    OcpProblem p = empty_problem();
    p.agents.push_back(me);
    const int first = std::max(1, me.model->position_lag());
    const Eigen::Vector2d p0(me.x0[0], me.x0[1]);
    for (size_t k = 0; k < others.size(); ++k) {
      if (!may_meet(me.id, other_ids[k], r)) continue;
      std::vector<OcpCollision> rows;
      add_collision(rows, 0, {true, 0}, 0, (p0 - others[k][0]).norm(), &overlap_);
      for (int t = first; t <= p.T; ++t) {
        Eigen::Vector2d d = mine[t] - others[k][t];
        // Coincident plans: push sideways, to the left of the track.
        const Eigen::Vector2d n =
            d.norm() > 1e-6 ? Eigen::Vector2d(d.normalized()) : setup_.track->normal(me.s_hint[t]);
        for (const OcpCollision& c : rows) {
          OcpHalfPlane h;
          h.a = 0;
          h.t = t;
          h.other_id = other_ids[k];
          h.n = n;
          h.b = n.dot(others[k][t]) + c.d_min;
          h.soft = c.soft;
          p.half_planes.push_back(h);
        }
      }
    }
    for (size_t k = 0; k < fixed_paths.size(); ++k) {
      if (!may_meet(me.id, fixed_ids[k], r)) continue;
      const int idx = static_cast<int>(p.obstacles.size());
      p.obstacles.push_back(OcpObstacle{fixed_ids[k], fixed_paths[k]});
      for (int t = first; t <= p.T; ++t)
        add_collision(p.collisions, 0, {true, idx}, t, (p0 - fixed_paths[k][0]).norm(), &overlap_);
    }
    return p;
  }

  // The ego's sensitivity term from each opponent's multipliers of its half-planes against the ego.
  template <typename M>
  void add_sensitivity(OcpProblem& br, const std::vector<M>& members, size_t ego_m) {
    const double alpha_s = setup_.options.seibr_alpha_s;
    const M& ego = members[ego_m];
    for (size_t k = 0; k < members.size(); ++k) {
      if (k == ego_m) continue;
      const M& opp = members[k];
      for (const auto& h : opp.solution.half_planes) {
        if (h.other_id != ego_ || h.a_id != opp.id) continue;
        const double mu = std::max(0.0, -h.lambda);
        if (mu <= 0) continue;
        const Eigen::Vector2d d = ego.plan[h.t] - opp.plan[h.t];
        if (d.norm() < 1e-6) continue;
        br.linear_costs.push_back({0, h.t, alpha_s * mu * d.normalized()});
      }
    }
  }

  std::vector<std::optional<OcpSolution>> warm_br_;  // each agent's last best response
  bool overlap_ = false;  // set while building a best response whose snapshot overlaps
};

}  // namespace

std::unique_ptr<Planner> make_seibr_planner(const RaceSetup& setup, int ego) {
  return std::make_unique<SeibrPlanner>(setup, ego);
}

}  // namespace rapid::solver::detail
