#include "sim_json.hpp"

#include <cmath>

#include "rapid/io/race_log.hpp"

namespace rapid::server {

Json sim_step_json(const sim::SimStepReport& r, const RaceDef& race) {
  const std::size_t n = race.agents.size();
  Json states = Json::object(), controls = Json::object(), plans = Json::object(),
       joint = Json::object(), status = Json::object(), solve_ms = Json::object(),
       iterations = Json::object(), alpha = Json::object(), reason = Json::object();
  for (std::size_t i = 0; i < n; ++i) {
    const std::string& id = race.agents[i].spec.id;
    if (i < r.step.states.size()) states[id] = vector_json(r.step.states[i]);
    controls[id] = (i < r.step.controls.size() && r.step.controls[i])
                       ? vector_json(*r.step.controls[i])
                       : Json(nullptr);
    if (i < r.step.ego_plans.size() && r.step.ego_plans[i]) {
      plans[id] = trajectory_json(*r.step.ego_plans[i]);
    }
    // What agent i planned for the others (RAPID's joint plan, SE-IBR's predictions).
    if (i < r.plans.size()) {
      Json others = Json::object();
      for (std::size_t j = 0; j < r.plans[i].size() && j < n; ++j) {
        if (j != i && r.plans[i][j])
          others[race.agents[j].spec.id] = trajectory_json(*r.plans[i][j]);
      }
      if (!others.empty()) joint[id] = std::move(others);
    }
    status[id] = i < r.step.plan_status.size() ? r.step.plan_status[i] : "";
    solve_ms[id] = i < r.step.solve_ms.size() ? number_or_null(r.step.solve_ms[i]) : Json(nullptr);
    iterations[id] = (i < r.step.iterations.size() && r.step.iterations[i] >= 0)
                         ? Json(r.step.iterations[i])
                         : Json(nullptr);
    alpha[id] = i < r.alpha.size() ? number_or_null(r.alpha[i]) : Json(nullptr);
    reason[id] = i < r.fallback_reason.size() ? r.fallback_reason[i] : "";
  }
  Json next_states = Json::object(), progress = Json::object(), offtrack = Json::array(),
       collisions = Json::array(), finished = Json::array();
  for (std::size_t i = 0; i < n; ++i) {
    const std::string& id = race.agents[i].spec.id;
    if (i < r.next_states.size()) next_states[id] = vector_json(r.next_states[i]);
    if (i < r.next_progress.size()) {
      const auto& p = r.next_progress[i];
      progress[id] = {{"s", p.s}, {"lap", p.lap}, {"e", p.e}};
    }
    if (i < r.offtrack.size() && r.offtrack[i]) offtrack.push_back(id);
  }
  for (const auto& c : r.collisions) {
    collisions.push_back({{"a", race.agents[static_cast<std::size_t>(c.a)].spec.id},
                          {"b", race.agents[static_cast<std::size_t>(c.b)].spec.id},
                          {"distance", c.distance},
                          {"x", c.where.x()},
                          {"y", c.where.y()}});
  }
  for (int k : r.finished_now) finished.push_back(race.agents[static_cast<std::size_t>(k)].spec.id);
  return Json{{"step", r.index},
              {"time", r.step.time},
              {"states", std::move(states)},
              {"controls", std::move(controls)},
              {"plans", std::move(plans)},
              {"joint_plans", std::move(joint)},
              {"status", std::move(status)},
              {"reason", std::move(reason)},
              {"solve_ms", std::move(solve_ms)},
              {"iterations", std::move(iterations)},
              {"alpha", std::move(alpha)},
              {"next",
               {{"time", r.next_time},
                {"states", std::move(next_states)},
                {"progress", std::move(progress)},
                {"offtrack", std::move(offtrack)},
                {"collisions", std::move(collisions)},
                {"finished", std::move(finished)}}},
              {"done", r.done}};
}

Json sim_result_json(const sim::SimSession& session, const std::string& track_label) {
  io::RaceJsonOptions options;
  options.track_label = track_label;
  options.include_log = false;
  options.indent = -1;
  return Json::parse(io::race_json(session, session.result(), options));
}

}  // namespace rapid::server
