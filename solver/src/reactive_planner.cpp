// Reactive MPC (the paper's eq. (standard_optm_problem)): the ego maximises its own progress under
// its own bounds and the track, avoiding the others as predicted at constant velocity.
#include <algorithm>

#include "planner_base.hpp"
#include "rapid_planner.hpp"

namespace rapid::solver::detail {

namespace {

class ReactivePlanner final : public PlannerBase {
 public:
  ReactivePlanner(const RaceSetup& setup, int ego)
      : PlannerBase(PlannerKind::reactive, setup, ego) {}

 private:
  Built build(const PlanRequest& r) override {
    behind_.clear();
    Built b;
    OcpProblem& p = b.problem;
    const PlannerOptions& o = setup_.options;
    p.T = o.horizon;
    p.dt = o.dt;
    p.agents.push_back(make_agent(ego_, *r.states[ego_]));
    const int first = std::max(1, models_[ego_]->position_lag());
    for (size_t j = 0; j < r.states.size(); ++j) {
      if (!r.states[j] || static_cast<int>(j) == ego_) continue;
      b.predicted.push_back(predict(static_cast<int>(j), r));
      if (!may_meet(ego_, static_cast<int>(j), r)) continue;
      const int idx = static_cast<int>(p.obstacles.size());
      p.obstacles.push_back(OcpObstacle{static_cast<int>(j), b.predicted.back()});
      const double d0 =
          (b.predicted.back()[0] - Eigen::Vector2d((*r.states[ego_])[0], (*r.states[ego_])[1]))
              .norm();
      if (s_[j] && s_[ego_] && *s_[j] < *s_[ego_]) behind_.push_back(idx);
      for (int t = first; t <= p.T; ++t)
        p.collisions.push_back({0, {true, idx}, t, required_distance(d0, t, &b.relaxed_start)});
    }
    return b;
  }

  // The nominal problem failed: drop the constraints against agents behind the ego. A constant-
  // velocity prediction of a follower can run into the ego whatever the ego does; avoiding the
  // one ahead is the follower's job (the usual racing rule), so the ego plans on.
  bool relax(Built& b) override {
    if (behind_.empty()) return false;
    auto& c = b.problem.collisions;
    c.erase(std::remove_if(c.begin(), c.end(),
                           [&](const OcpCollision& k) {
                             return std::find(behind_.begin(), behind_.end(), k.b.index) !=
                                    behind_.end();
                           }),
            c.end());
    behind_.clear();
    return true;
  }

  std::vector<int> behind_;  // obstacle indices of agents behind the ego (this request)
};

}  // namespace

std::unique_ptr<Planner> make_reactive_planner(const RaceSetup& setup, int ego) {
  return std::make_unique<ReactivePlanner>(setup, ego);
}

}  // namespace rapid::solver::detail

namespace rapid::solver {

Result<std::unique_ptr<Planner>> make_planner(PlannerKind kind, const RaceSetup& setup, int ego) {
  std::vector<Error> errors = setup.validate();
  if (!errors.empty()) return errors.front();
  if (ego < 0 || ego >= static_cast<int>(setup.agents.size())) {
    return make_error(ErrorCode::out_of_range, "ego must index an agent of the race", "ego");
  }
  switch (kind) {
    case PlannerKind::rapid:
      return detail::make_rapid_planner(setup, ego);
    case PlannerKind::reactive:
      return detail::make_reactive_planner(setup, ego);
    case PlannerKind::seibr:
      break;
  }
  return make_error(ErrorCode::out_of_range,
                    std::string("planner '") + to_string(kind) + "' is not available yet",
                    "planner");
}

}  // namespace rapid::solver
