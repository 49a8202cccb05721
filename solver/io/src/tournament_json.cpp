#include "rapid/io/tournament_json.hpp"

#include <cmath>
#include <nlohmann/json.hpp>
#include <thread>

namespace rapid::io {

namespace {

using nlohmann::json;

json number_or_null(double v) {
  return std::isfinite(v) ? json(v) : json(nullptr);
}

json vector_json(const Eigen::VectorXd& v) {
  json out = json::array();
  for (Eigen::Index k = 0; k < v.size(); ++k) out.push_back(number_or_null(v(k)));
  return out;
}

json summary_json(const solver::Summary& s) {
  return json{{"count", s.count}, {"mean", s.mean}, {"std", s.std}, {"median", s.median},
              {"p90", s.p90},     {"max", s.max},   {"min", s.min}};
}

json optional_int(const std::optional<int>& v) {
  return v ? json(*v) : json(nullptr);
}

json race_json(const solver::RaceRecord& r) {
  json planners = json::array(), states = json::array(), finish = json::array(),
       collisions = json::array();
  for (auto p : r.planners) planners.push_back(solver::to_string(p));
  for (const auto& x : r.initial_states) states.push_back(vector_json(x));
  for (const auto& t : r.finish_time) finish.push_back(t ? json(*t) : json(nullptr));
  for (const auto& c : r.collisions) {
    collisions.push_back(json{{"step", c.step},
                              {"time", c.time},
                              {"a", c.a},
                              {"b", c.b},
                              {"distance", c.distance},
                              {"caused_by", optional_int(c.caused_by)}});
  }
  json solve = json::array();
  for (const auto& samples : r.solve_ms) solve.push_back(summary_json(solver::summarize(samples)));
  return json{{"race", r.race},
              {"seed", r.seed},
              {"ego", r.ego},
              {"ego_start", r.ego + 1},
              {"ego_ahead", r.ego == 0},
              {"planners", planners},
              {"v_max", r.v_max},
              {"initial_states", states},
              {"initial_s", r.initial_s},
              {"winner", optional_int(r.winner)},
              {"ego_won", r.winner.has_value() && *r.winner == r.ego},
              {"order", r.order},
              {"finish_time", finish},
              {"collisions", collisions},
              {"fallbacks", r.fallbacks},
              {"failed_plans", r.failed_plans},
              {"offtrack_steps", r.offtrack_steps},
              {"clamped_controls", r.clamped_controls},
              {"steps", r.steps},
              {"stalled", r.stalled},
              {"solve_ms", solve}};
}

}  // namespace

std::string tournament_json(const solver::Track& track, const solver::TournamentResult& t,
                            const TournamentJsonOptions& options) {
  const solver::TournamentOptions& o = t.options;
  const solver::PlannerOptions& p = o.planner;
  const solver::StartSampling& s = o.sampling;
  json by_start = json::array();
  for (const auto& [wins, races] : t.ego_first_by_start)
    by_start.push_back(json::array({wins, races}));
  json out{
      {"schema", kTournamentSchema},
      {"track",
       {{"name", track.name()},
        {"source", options.track_label.empty() ? track.name() : options.track_label},
        {"closed", track.closed()},
        {"length", track.length()},
        {"start_s", track.start_s()},
        {"finish_s", track.finish_s()}}},
      {"ego", solver::to_string(o.ego)},
      {"opponent", solver::to_string(o.opponent)},
      {"model", solver::to_string(o.model)},
      {"agents", o.agents},
      {"seed", o.seed},
      {"max_steps", o.max_steps},
      {"v_max_by_position", o.v_max_by_position},
      {"options",
       {{"horizon", p.horizon},
        {"dt", p.dt},
        {"d_min", p.d_min},
        {"safety_margin", p.safety_margin},
        {"alpha_active", p.alpha_active},
        {"alpha_inactive", p.alpha_inactive},
        {"active_threshold_m2", p.active_threshold_m2},
        {"deadline_ms", p.deadline_ms},
        {"max_iterations", p.max_iterations},
        {"tolerance", p.tolerance},
        {"warm_start", p.warm_start}}},
      {"sampling",
       {{"leader_s_min", s.leader_s_min},
        {"leader_s_max", s.leader_s_max},
        {"distance_min", s.distance_min},
        {"distance_max", s.distance_max},
        {"lateral_margin", s.lateral_margin},
        {"speed", s.speed}}},
      {"starts", t.starts},
      {"ego_wins", t.ego_wins},
      {"opponent_wins", t.opponent_wins},
      {"no_winner", t.no_winner},
      {"stalled", t.stalled},
      {"overtakes", t.overtakes},
      {"overtake_chances", t.overtake_chances},
      {"defends", t.defends},
      {"defend_chances", t.defend_chances},
      {"ego_first_by_start", by_start},
      {"collisions", t.collisions},
      {"ego_collisions", t.ego_collisions},
      {"ego_collisions_caused", t.ego_collisions_caused},
      {"opponent_collisions_caused", t.opponent_collisions_caused},
      {"shared_collisions", t.shared_collisions},
      {"ego_offtrack_steps", t.ego_offtrack_steps},
      {"opponent_offtrack_steps", t.opponent_offtrack_steps},
      {"ego_fallbacks", t.ego_fallbacks},
      {"opponent_fallbacks", t.opponent_fallbacks},
      {"ego_failed_plans", t.ego_failed_plans},
      {"opponent_failed_plans", t.opponent_failed_plans},
      {"clamped_controls", t.clamped_controls},
      {"solve_ms",
       {{"ego", summary_json(t.ego_solve_ms)}, {"opponent", summary_json(t.opponent_solve_ms)}}}};
  if (options.include_machine) {
    out["machine"] = {{"nproc", static_cast<int>(std::thread::hardware_concurrency())},
                      {"jobs", o.jobs},
#ifdef NDEBUG
                      {"build", "release"}
#else
                      {"build", "debug"}
#endif
    };
  }
  if (options.include_races) {
    json races = json::array();
    for (const auto& r : t.races) races.push_back(race_json(r));
    out["races"] = std::move(races);
  }
  return out.dump(options.indent) + "\n";
}

}  // namespace rapid::io
