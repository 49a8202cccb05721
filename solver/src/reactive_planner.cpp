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
    Built b;
    b.problem = empty_problem();
    OcpProblem& p = b.problem;
    p.agents.push_back(make_agent(ego_, *r.states[ego_], &b.relaxed_start));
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
      for (int t = first; t <= p.T; ++t)
        add_collision(p.collisions, 0, {true, idx}, t, d0, &b.relaxed_start);
    }
    return b;
  }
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
      return detail::make_seibr_planner(setup, ego);
  }
  return make_error(ErrorCode::out_of_range, "unknown planner kind", "planner");
}

}  // namespace rapid::solver
