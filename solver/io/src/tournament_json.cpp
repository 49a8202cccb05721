#include "rapid/io/tournament_json.hpp"

#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <nlohmann/json.hpp>

#include <optional>
#include <stdexcept>
#include <thread>
#include "json_read.hpp"
#include "json_util.hpp"
#include "rapid/io/options_json.hpp"

namespace rapid::io {

namespace {

using nlohmann::json;

using detail::number_or_null;
using detail::summary_json;
using detail::vector_json;

json optional_int(const std::optional<int>& v) {
  return v ? json(*v) : json(nullptr);
}

json race_json(const sim::RaceRecord& r) {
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
  for (const auto& samples : r.solve_ms) solve.push_back(summary_json(sim::summarize(samples)));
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
              {"solve_ms", solve},
              {"selections", r.selections},
              {"selection_switches", r.selection_switches},
              {"chosen_starts", r.chosen_starts}};
}

Eigen::VectorXd vector_from(const json& j) {
  Eigen::VectorXd v(static_cast<Eigen::Index>(j.size()));
  for (std::size_t k = 0; k < j.size(); ++k) {
    v(static_cast<Eigen::Index>(k)) =
        j[k].is_null() ? std::numeric_limits<double>::quiet_NaN() : j[k].get<double>();
  }
  return v;
}

// Integers read strictly: json's get<int>() of a float (or of an integer beyond int) converts
// out of range, undefined behaviour (found by fuzz_tournament_shards).
int int_from(const json& j) {
  if (j.is_number_unsigned() && j.get<std::uint64_t>() <= 2147483647ULL) {
    return static_cast<int>(j.get<std::uint64_t>());
  }
  if (j.is_number_integer() && !j.is_number_unsigned()) {
    const std::int64_t v = j.get<std::int64_t>();
    if (v >= -2147483648LL && v <= 2147483647LL) return static_cast<int>(v);
  }
  throw std::invalid_argument("expected an integer in int's range, got " + j.dump());
}

std::vector<int> ints_from(const json& j) {
  if (!j.is_array()) throw std::invalid_argument("expected an array of integers");
  std::vector<int> out;
  for (const json& x : j) out.push_back(int_from(x));
  return out;
}

std::optional<int> optional_int_from(const json& j) {
  return j.is_null() ? std::nullopt : std::optional<int>(int_from(j));
}

sim::RaceRecord record_from(const json& j) {
  sim::RaceRecord r;
  r.race = int_from(j.at("race"));
  const json& seed = j.at("seed");
  if (!seed.is_number_unsigned()) throw std::invalid_argument("seed: expected an integer >= 0");
  r.seed = seed.get<std::uint64_t>();
  r.ego = int_from(j.at("ego"));
  for (const json& p : j.at("planners")) {
    solver::PlannerKind kind;
    if (!solver::parse_planner_kind(p.get<std::string>(), &kind)) {
      throw std::invalid_argument("unknown planner");
    }
    r.planners.push_back(kind);
  }
  r.v_max = j.at("v_max").get<std::vector<double>>();
  for (const json& x : j.at("initial_states")) r.initial_states.push_back(vector_from(x));
  r.initial_s = j.at("initial_s").get<std::vector<double>>();
  r.winner = optional_int_from(j.at("winner"));
  r.order = ints_from(j.at("order"));
  for (const json& t : j.at("finish_time")) {
    r.finish_time.push_back(t.is_null() ? std::nullopt : std::optional<double>(t.get<double>()));
  }
  r.fallbacks = ints_from(j.at("fallbacks"));
  r.failed_plans = ints_from(j.at("failed_plans"));
  r.offtrack_steps = ints_from(j.at("offtrack_steps"));
  r.clamped_controls = ints_from(j.at("clamped_controls"));
  for (const json& c : j.at("collisions")) {
    r.collisions.push_back(sim::RaceCollision{
        int_from(c.at("step")), c.at("time").get<double>(), int_from(c.at("a")),
        int_from(c.at("b")), c.at("distance").get<double>(), optional_int_from(c.at("caused_by"))});
  }
  r.steps = int_from(j.at("steps"));
  r.stalled = j.at("stalled").get<bool>();
  r.solve_ms = j.at("solve_ms_samples").get<std::vector<std::vector<double>>>();
  r.selections = ints_from(j.at("selections"));
  r.selection_switches = ints_from(j.at("selection_switches"));
  for (const json& c : j.at("chosen_starts")) {
    const std::vector<int> kinds = ints_from(c);
    if (kinds.size() != 4) throw std::invalid_argument("chosen_starts: 4 counts per agent");
    r.chosen_starts.push_back({kinds[0], kinds[1], kinds[2], kinds[3]});
  }
  r.selection_ms = j.at("selection_ms_samples").get<std::vector<std::vector<double>>>();
  return r;
}

}  // namespace

namespace {

// A race record with its raw time samples: what record_from reads back (a worker's records, a
// shard's races), so that totals over the samples come out as the whole run's.
json race_json_with_samples(const sim::RaceRecord& r) {
  json j = race_json(r);
  j["solve_ms_samples"] = r.solve_ms;
  j["selection_ms_samples"] = r.selection_ms;
  return j;
}

}  // namespace

std::string race_records_json(const std::vector<sim::RaceRecord>& records) {
  json out = json::array();
  for (const auto& r : records) out.push_back(race_json_with_samples(r));
  return out.dump();
}

solver::Result<std::vector<sim::RaceRecord>> parse_race_record_array(const json& races) {
  if (!races.is_array()) {
    return solver::make_error(solver::ErrorCode::parse_error, "race records: not an array",
                              "races");
  }
  std::vector<sim::RaceRecord> out;
  for (std::size_t k = 0; k < races.size(); ++k) {
    const std::string field = "races[" + std::to_string(k) + "]";
    try {
      out.push_back(record_from(races[k]));
    } catch (const std::exception& e) {
      return solver::make_error(solver::ErrorCode::parse_error,
                                "race records: " + field + ": " + e.what(), field);
    }
  }
  return out;
}

solver::Result<std::vector<sim::RaceRecord>> parse_race_records(std::string_view text) {
  json doc;
  try {
    doc = json::parse(text);
  } catch (const std::exception& e) {
    return solver::make_error(solver::ErrorCode::parse_error,
                              std::string("race records: ") + e.what(), "races");
  }
  return parse_race_record_array(doc);
}

namespace {

// The start sampling's real-valued fields: one table, written (the tournament's options in its
// result JSON and in the workers' RunRaces) and read (parse_tournament_options).
const std::pair<const char*, double sim::StartSampling::*> kSamplingNumbers[] = {
    {"leader_s_min", &sim::StartSampling::leader_s_min},
    {"leader_s_max", &sim::StartSampling::leader_s_max},
    {"distance_min", &sim::StartSampling::distance_min},
    {"distance_max", &sim::StartSampling::distance_max},
    {"lateral_margin", &sim::StartSampling::lateral_margin},
    {"speed", &sim::StartSampling::speed}};

json sampling_numbers_json(const sim::StartSampling& s) {
  json out = json::object();
  for (const auto& [key, member] : kSamplingNumbers) out[key] = s.*member;
  return out;
}

// All of it, max_draws included: what a worker needs to draw the same starts.
json sampling_json(const sim::StartSampling& s) {
  json out = sampling_numbers_json(s);
  out["max_draws"] = s.max_draws;
  return out;
}

}  // namespace

json tournament_options_json(const sim::TournamentOptions& o) {
  const sim::StartSampling& s = o.sampling;
  return json{{"ego", solver::to_string(o.ego)},
              {"opponent", solver::to_string(o.opponent)},
              {"model", solver::to_string(o.model)},
              {"agents", o.agents},
              {"starts", o.starts},
              {"seed", o.seed},
              {"v_max_by_position", o.v_max_by_position},
              {"planner", planner_options_json(o.planner)},
              {"max_steps", optional_int(o.max_steps)},
              {"sampling", sampling_json(s)},
              {"plant", plant_options_json(o.plant)}};
}

solver::Result<sim::TournamentOptions> parse_tournament_options(const json& j) {
  sim::TournamentOptions o;
  detail::StrictObject r(j, "");
  auto kind = [&](const char* key, auto parse, auto* out, const char* known) {
    auto v = r.string(key);
    if (v && !parse(*v, out)) {
      r.fail(JsonFault::out_of_range,
             "unknown " + std::string(key) + " '" + *v + "' (known: " + known + ")", key);
    }
  };
  kind("ego", solver::parse_planner_kind, &o.ego, "rapid, reactive, seibr");
  kind("opponent", solver::parse_planner_kind, &o.opponent, "rapid, reactive, seibr");
  kind("model", solver::parse_model_kind, &o.model, "dubins, quadrotor");
  if (auto v = r.integer("agents")) o.agents = *v;
  if (auto v = r.integer("starts")) o.starts = *v;
  if (auto v = r.unsigned64("seed")) o.seed = *v;
  if (auto v = r.numbers("v_max_by_position")) o.v_max_by_position = std::move(*v);
  if (const json* p = r.object("planner")) {
    if (auto e = read_planner_options(*p, "planner", &o.planner)) {
      r.fail(e->fault, e->message, e->field);
    }
  }
  if (auto v = r.integer("max_steps")) o.max_steps = *v;
  if (const json* p = r.object("plant")) {
    if (auto e = read_plant_options(*p, "plant", &o.plant)) r.fail(e->fault, e->message, e->field);
  }
  if (const json* p = r.object("sampling")) {
    detail::StrictObject q(*p, "sampling");
    sim::StartSampling& s = o.sampling;
    for (const auto& [key, member] : kSamplingNumbers) {
      if (auto v = q.number(key)) s.*member = *v;
    }
    if (auto v = q.integer("max_draws")) s.max_draws = *v;
    q.finish();
    if (q.error()) r.fail(q.error()->fault, q.error()->message, q.error()->field);
  }
  r.finish();
  if (r.error()) return to_solver_error(*r.error());
  return o;
}

TournamentTrack tournament_track(const solver::Track& track, const std::string& track_label) {
  return TournamentTrack{track.name(),    track_label.empty() ? track.name() : track_label,
                         track.closed(),  track.length(),
                         track.start_s(), track.finish_s()};
}

json machine_json(int jobs, sim::Parallelism parallelism) {
  return json{{"nproc", static_cast<int>(std::thread::hardware_concurrency())},
              {"jobs", jobs},
              {"parallelism", sim::to_string(parallelism)},
#ifdef NDEBUG
              {"build", "release"}
#else
              {"build", "debug"}
#endif
  };
}

namespace {

// The ego's equilibrium selection over the tournament: executed starts by kind, switches.
json equilibrium_json(const sim::TournamentResult& t) {
  json chosen = json::object();
  for (auto kind : {solver::EquilibriumStart::none, solver::EquilibriumStart::warm,
                    solver::EquilibriumStart::hold_line, solver::EquilibriumStart::cold})
    chosen[solver::to_string(kind)] = t.ego_chosen_starts[static_cast<int>(kind)];
  return json{{"ego_selections", t.ego_selections},
              {"ego_chosen", chosen},
              {"ego_switches", t.ego_selection_switches},
              {"ego_selection_ms", summary_json(t.ego_selection_ms)}};
}

}  // namespace

std::string tournament_json(const solver::Track& track, const sim::TournamentResult& t,
                            const TournamentJsonOptions& options) {
  return tournament_json(tournament_track(track, options.track_label), t, options);
}

namespace {

json tournament_doc(const TournamentTrack& track, const sim::TournamentResult& t,
                    const TournamentJsonOptions& options) {
  const sim::TournamentOptions& o = t.options;
  const solver::PlannerOptions& p = o.planner;
  const sim::StartSampling& s = o.sampling;
  json by_start = json::array();
  for (const auto& [wins, races] : t.ego_first_by_start)
    by_start.push_back(json::array({wins, races}));
  json out{
      {"schema", kTournamentSchema},
      {"track",
       {{"name", track.name},
        {"source", track.source},
        {"closed", track.closed},
        {"length", track.length},
        {"start_s", track.start_s},
        {"finish_s", track.finish_s}}},
      {"ego", solver::to_string(o.ego)},
      {"opponent", solver::to_string(o.opponent)},
      {"model", solver::to_string(o.model)},
      {"agents", o.agents},
      {"seed", o.seed},
      {"max_steps", o.max_steps ? nlohmann::json(*o.max_steps) : nlohmann::json(nullptr)},
      {"v_max_by_position", o.v_max_by_position},
      {"options", planner_options_json(p)},
      {"sampling", sampling_numbers_json(s)},
      {"plant", plant_options_json(o.plant)},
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
       {{"ego", summary_json(t.ego_solve_ms)}, {"opponent", summary_json(t.opponent_solve_ms)}}},
      {"equilibrium", equilibrium_json(t)}};
  if (options.include_machine) {
    out["machine"] =
        options.machine ? *options.machine : machine_json(options.jobs, options.parallelism);
  }
  if (options.shard) {
    out["shard"] = {{"index", options.shard->index},
                    {"count", options.shard->count},
                    {"options", tournament_options_json(o)}};
  }
  if (options.include_races) {
    json races = json::array();
    for (const auto& r : t.races)
      races.push_back(options.shard ? race_json_with_samples(r) : race_json(r));
    out["races"] = std::move(races);
  }
  return out;
}

}  // namespace

std::string tournament_json(const TournamentTrack& track, const sim::TournamentResult& t,
                            const TournamentJsonOptions& options) {
  return tournament_doc(track, t, options).dump(options.indent) + "\n";
}

std::string tournament_report_json(const TournamentTrack& track, const sim::TournamentResult& t,
                                   const sim::TournamentResult* baseline,
                                   const TournamentJsonOptions& options) {
  json doc = tournament_doc(track, t, options);
  if (baseline) {
    // The baseline block has the tournament's own keys; "pairs" compares the two start by start.
    doc["baseline"] = tournament_doc(track, *baseline, options);
    const sim::StartPairs p = sim::pair_starts(t, *baseline);
    json per_start = json::array();
    for (const sim::StartPair& s : p.per_start) {
      per_start.push_back({{"race", s.race},
                           {"ego_start", s.ego_start},
                           {"ego_won", s.ego_won},
                           {"baseline_won", s.baseline_won},
                           {"ego_collisions", s.ego_collisions},
                           {"baseline_collisions", s.baseline_collisions}});
    }
    doc["pairs"] = {{"both", p.both},
                    {"ego_only", p.ego_only},
                    {"baseline_only", p.baseline_only},
                    {"neither", p.neither},
                    {"per_start", per_start}};
  }
  return doc.dump(options.indent) + "\n";
}

}  // namespace rapid::io
