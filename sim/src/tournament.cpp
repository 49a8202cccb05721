#include "rapid/sim/tournament.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <exception>
#include <map>
#include <mutex>
#include <string>
#include <system_error>
#include <thread>
#include <utility>

namespace rapid::sim {

using namespace rapid::solver;  // the planning types the harness drives

namespace {

// Top 53 bits as a double in [0, 1): the same on every standard library (unlike
// std::uniform_real_distribution), so a seed gives the same starts everywhere.

double uniform(std::mt19937_64& rng, double lo, double hi) {
  return lo + (hi - lo) * unit_draw(rng);
}

std::uint64_t splitmix64(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

Eigen::Vector2d place(const Track& track, double s, double e) {
  return track.position(s) + e * track.normal(s);
}

// Usable lateral range at s for a body of `radius` (lo < 0 < hi when the track is wide enough).
struct Lateral {
  double lo = 0, hi = 0;
};
Lateral lateral_range(const Track& track, double s, double radius, double margin) {
  return Lateral{-(track.width_right(s) - radius - margin), track.width_left(s) - radius - margin};
}

// Difference of two arc lengths, modulo the lap on closed tracks (in [-length/2, length/2)).
double arc_difference(const Track& track, double a, double b) {
  double d = a - b;
  if (track.closed()) {
    const double length = track.length();
    d = std::fmod(d + 0.5 * length, length);
    if (d < 0) d += length;
    d -= 0.5 * length;
  }
  return d;
}

// A start at (s, e) is on the track where it was placed: the global projection finds it there
// (not on another branch of the track) and it is inside the lateral bounds.
bool placed_on_track(const Track& track, double s, double e, double radius, double margin) {
  if (!track.closed() && s < kOpenTrackRoom) return false;
  if (!track.closed() && s > track.length()) return false;
  const Lateral range = lateral_range(track, s, radius, margin);
  if (!(e >= range.lo && e <= range.hi)) return false;
  const Eigen::Vector2d p = place(track, s, e);
  const TrackFrame frame = track.locate(p.x(), p.y());
  return frame.converged && std::abs(arc_difference(track, frame.s, s)) < 0.05 &&
         std::abs(frame.e - e) < 0.05;
}

// The arc length gap g > 0 behind s_front at which a point at lateral offset e is `distance`
// from p_front; nullopt if there is none within reach.
std::optional<double> gap_for_distance(const Track& track, double s_front,
                                       const Eigen::Vector2d& p_front, double e, double distance) {
  auto excess = [&](double g) {
    return (place(track, s_front - g, e) - p_front).norm() - distance;
  };
  double lo = 0.0;
  if (excess(lo) >= 0) return std::nullopt;  // the lateral offset alone is already too far
  double hi = 3.0 * distance;
  if (excess(hi) <= 0) return std::nullopt;
  for (int it = 0; it < 60; ++it) {
    const double mid = 0.5 * (lo + hi);
    (excess(mid) < 0 ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

void check(std::vector<Error>& errors, bool ok, const std::string& field, const std::string& what) {
  if (!ok) errors.push_back(make_error(ErrorCode::out_of_range, field + " " + what, field));
}

}  // namespace

std::vector<double> default_speeds(ModelKind model, int agents) {
  if (agents == 3) return {1.5, 1.65, 1.8};
  if (agents == 2) {
    return model == ModelKind::quadrotor ? std::vector<double>{1.5, 1.8}
                                         : std::vector<double>{2.4, 2.5};
  }
  return std::vector<double>(std::max(agents, 0), default_limits(model).v_max);
}

std::vector<Error> validate(const TournamentOptions& o) {
  std::vector<Error> errors = o.planner.validate();
  check(errors, o.agents == 2 || o.agents == 3, "agents", "must be 2 or 3");
  check(errors, o.starts >= 1 && o.starts <= 100000, "starts", "must be in [1, 100000]");
  check(errors, !o.max_steps || *o.max_steps >= 1, "max_steps", "must be >= 1");
  if (!o.v_max_by_position.empty()) {
    check(errors, static_cast<int>(o.v_max_by_position.size()) == o.agents, "v_max_by_position",
          "must list one speed per agent");
    for (double v : o.v_max_by_position) {
      check(errors, std::isfinite(v) && v > 0 && v <= 100, "v_max_by_position",
            "speeds must be in (0, 100] m/s");
    }
  }
  const StartSampling& s = o.sampling;
  const bool finite = std::isfinite(s.leader_s_min) && std::isfinite(s.leader_s_max) &&
                      std::isfinite(s.distance_min) && std::isfinite(s.distance_max) &&
                      std::isfinite(s.lateral_margin) && std::isfinite(s.speed);
  check(errors, finite, "sampling", "values must be finite");
  check(errors, s.leader_s_min <= s.leader_s_max, "sampling.leader_s_max",
        "must be >= leader_s_min");
  check(errors, s.distance_min > 0 && s.distance_min <= s.distance_max, "sampling.distance_min",
        "must be in (0, distance_max]");
  check(errors, s.lateral_margin >= 0, "sampling.lateral_margin", "must be >= 0");
  check(errors, s.speed >= 0, "sampling.speed", "must be >= 0");
  check(errors, s.max_draws >= 1, "sampling.max_draws", "must be >= 1");
  for (Error& e : validate(o.plant)) errors.push_back(std::move(e));
  check(errors, o.plant.kind == PlantKind::ideal || o.model == ModelKind::quadrotor, "plant",
        "realistic flies quadrotors (waypoints): needs model quadrotor");
  return errors;
}

std::uint64_t race_seed(std::uint64_t seed, int race) {
  return splitmix64(splitmix64(seed) ^ static_cast<std::uint64_t>(race));
}

int ego_slot(int race, int agents) {
  return agents > 0 ? race % agents : 0;
}

Result<std::vector<Eigen::VectorXd>> sample_starts(const Track& track, ModelKind model, int agents,
                                                   double radius, const StartSampling& sampling,
                                                   std::mt19937_64& rng) {
  const double margin = sampling.lateral_margin;
  const double slack = 1e-9;
  for (int draw = 0; draw < sampling.max_draws; ++draw) {
    std::vector<double> s(agents), e(agents);
    std::vector<Eigen::Vector2d> p(agents);
    bool ok = true;
    for (int k = 0; k < agents && ok; ++k) {
      if (k == 0) {
        s[0] = track.start_s() + uniform(rng, sampling.leader_s_min, sampling.leader_s_max);
        const Lateral range = lateral_range(track, s[0], radius, margin);
        e[0] = uniform(rng, range.lo, range.hi);
      } else {
        const double distance = uniform(rng, sampling.distance_min, sampling.distance_max);
        // Lateral bounds where the slot ahead stands; checked again where this one lands.
        const Lateral range = lateral_range(track, s[k - 1], radius, margin);
        e[k] = uniform(rng, range.lo, range.hi);
        const auto gap = gap_for_distance(track, s[k - 1], p[k - 1], e[k], distance);
        if (!gap) {
          ok = false;
          break;
        }
        s[k] = s[k - 1] - *gap;
      }
      p[k] = place(track, s[k], e[k]);
      ok = placed_on_track(track, s[k], e[k], radius, margin);
    }
    for (int a = 0; a < agents && ok; ++a) {
      for (int b = a + 1; b < agents && ok; ++b) {
        const double d = (p[a] - p[b]).norm();
        ok = d >= sampling.distance_min - slack;
        if (b == a + 1) ok = ok && d <= sampling.distance_max + slack;
      }
    }
    if (!ok) continue;
    std::vector<Eigen::VectorXd> states;
    for (int k = 0; k < agents; ++k) {
      states.push_back(start_state(model, p[k], track.heading(s[k]), sampling.speed));
    }
    return states;
  }
  return make_error(ErrorCode::out_of_range,
                    "no start positions found on track '" + track.name() + "' after " +
                        std::to_string(sampling.max_draws) +
                        " draws (too narrow, or no room behind the start line?)",
                    "track");
}

std::optional<int> collision_culprit(int a, const Eigen::Vector2d& a_before,
                                     const Eigen::Vector2d& a_at, int b,
                                     const Eigen::Vector2d& b_before, const Eigen::Vector2d& b_at,
                                     double dt) {
  const Eigen::Vector2d va = (a_at - a_before) / dt, vb = (b_at - b_before) / dt;
  Eigen::Vector2d a_to_b = b_at - a_at;
  const double d = a_to_b.norm();
  if (d < 1e-12) a_to_b = b_before - a_before;  // exactly on top: the direction they came from
  if (a_to_b.norm() < 1e-12) return std::nullopt;
  const Eigen::Vector2d u = a_to_b.normalized();
  const double closing_a = va.dot(u);   // a's speed towards b
  const double closing_b = -vb.dot(u);  // b's speed towards a
  if (std::abs(closing_a - closing_b) <= kBlameTieTolerance) return std::nullopt;
  return closing_a > closing_b ? a : b;
}

Result<Simulator> race_simulator(std::shared_ptr<const Track> track, TournamentOptions options,
                                 int race, RaceRecord* record) {
  if (!track) return make_error(ErrorCode::invalid_argument, "track is missing", "track");
  options = resolved(std::move(options));
  if (auto errors = validate(options); !errors.empty()) return errors.front();
  if (race < 0) return make_error(ErrorCode::out_of_range, "race must be >= 0", "race");
  const int n = options.agents;
  *record = RaceRecord{};
  record->race = race;
  record->seed = race_seed(options.seed, race);
  record->ego = ego_slot(race, n);
  record->v_max = options.v_max_by_position;

  std::mt19937_64 rng(record->seed);
  const double radius = default_limits(options.model).radius;
  auto starts = sample_starts(*track, options.model, n, radius, options.sampling, rng);
  if (!starts) return starts.error();
  record->initial_states = std::move(starts).value();

  std::vector<SimAgent> agents(n);
  for (int i = 0; i < n; ++i) {
    agents[i].spec.id = "agent" + std::to_string(i);
    agents[i].spec.model = options.model;
    agents[i].spec.limits = default_limits(options.model);
    agents[i].spec.limits.v_max = record->v_max[i];
    agents[i].planner = i == record->ego ? options.ego : options.opponent;
    record->planners.push_back(agents[i].planner);
    const Eigen::VectorXd& x = record->initial_states[i];
    const TrackFrame frame = track->locate(x(0), x(1));
    double s = frame.s;
    if (track->closed()) s = track->start_s() + arc_difference(*track, s, track->start_s());
    record->initial_s.push_back(s);
  }
  PlannerOptions planner = options.planner;
  planner.deadline_ms = 0;  // iteration caps only: the result does not depend on the load
  SimOptions sim;
  sim.max_steps = options.max_steps;
  sim.seed = record->seed;
  sim.plant = options.plant;
  sim.initial_states = record->initial_states;
  return Simulator::create(std::move(track), std::move(agents), planner, std::move(sim));
}

void record_outcome(const SimResult& r, double dt, RaceRecord* record) {
  record->winner = r.winner;
  record->order = r.order;
  record->steps = r.steps;
  record->stalled = r.stalled;
  record->finish_time.clear();
  record->fallbacks.clear();
  record->failed_plans.clear();
  record->offtrack_steps.clear();
  record->clamped_controls.clear();
  record->solve_ms.clear();
  record->selections.clear();
  record->selection_switches.clear();
  record->chosen_starts.clear();
  record->selection_ms.clear();
  record->collisions.clear();
  for (const AgentReport& a : r.agents) {
    record->finish_time.push_back(a.finish_time);
    record->fallbacks.push_back(a.fallbacks);
    record->failed_plans.push_back(a.failed_plans);
    record->offtrack_steps.push_back(a.offtrack_steps);
    record->clamped_controls.push_back(a.clamped_controls);
    record->solve_ms.push_back(a.solve_ms_samples);
    record->selections.push_back(a.selections);
    record->selection_switches.push_back(a.selection_switches);
    record->chosen_starts.push_back(a.chosen_starts);
    record->selection_ms.push_back(a.selection_ms_samples);
  }
  const int last = static_cast<int>(r.log.size()) - 1;
  // The latest event of each pair (step, culprit): a contact that goes on inherits its cause.
  std::map<std::pair<int, int>, std::pair<int, std::optional<int>>> previous;
  for (const CollisionEvent& c : r.collisions) {
    RaceCollision out{c.step, c.time, c.a, c.b, c.distance, std::nullopt};
    // The motion that led into the event; an overlap at the start is judged by the motion out.
    const int at = std::clamp(std::max(c.step, 1), 0, std::max(last, 0));
    const int before = std::max(at - 1, 0);
    if (at != before) {
      const auto& xb = r.log[before].states;
      const auto& xa = r.log[at].states;
      out.caused_by = collision_culprit(c.a, xb[c.a].head<2>(), xa[c.a].head<2>(), c.b,
                                        xb[c.b].head<2>(), xa[c.b].head<2>(), dt);
      // Not closing in over this step (the distance grew or held): this step's motion did not
      // bring them together; the contact that did is the pair's previous event if it is at most
      // kBlameContactGap steps old, else nobody is to blame.
      const double d_before = (xb[c.b].head<2>() - xb[c.a].head<2>()).norm();
      const double d_at = (xa[c.b].head<2>() - xa[c.a].head<2>()).norm();
      if (d_at >= d_before - kBlameTieTolerance * dt) {
        const auto it = previous.find({c.a, c.b});
        out.caused_by = it != previous.end() && c.step - it->second.first <= kBlameContactGap
                            ? it->second.second
                            : std::nullopt;
      }
    }
    previous[{c.a, c.b}] = {c.step, out.caused_by};
    record->collisions.push_back(out);
  }
}

TournamentResult summarize_tournament(const TournamentOptions& options,
                                      std::vector<RaceRecord> races) {
  TournamentResult t;
  t.options = options;
  t.starts = static_cast<int>(races.size());
  t.ego_first_by_start.assign(options.agents, {0, 0});
  std::vector<double> ego_ms, opponent_ms, selection_ms;
  for (const RaceRecord& r : races) {
    const bool won = r.winner && *r.winner == r.ego;
    if (won) ++t.ego_wins;
    if (r.winner && *r.winner != r.ego) ++t.opponent_wins;
    if (!r.winner) ++t.no_winner;
    if (r.stalled) ++t.stalled;
    if (r.ego == 0) {
      ++t.defend_chances;
      if (won) ++t.defends;
    } else {
      ++t.overtake_chances;
      if (won) ++t.overtakes;
    }
    if (r.ego >= 0 && r.ego < options.agents) {
      ++t.ego_first_by_start[r.ego].second;
      if (won) ++t.ego_first_by_start[r.ego].first;
    }
    t.collisions += static_cast<int>(r.collisions.size());
    for (const RaceCollision& c : r.collisions) {
      if (c.a == r.ego || c.b == r.ego) ++t.ego_collisions;
      if (!c.caused_by) {
        ++t.shared_collisions;
      } else if (*c.caused_by == r.ego) {
        ++t.ego_collisions_caused;
      } else {
        ++t.opponent_collisions_caused;
      }
    }
    for (int i = 0; i < static_cast<int>(r.planners.size()); ++i) {
      const bool ego = i == r.ego;
      (ego ? t.ego_offtrack_steps : t.opponent_offtrack_steps) += r.offtrack_steps[i];
      (ego ? t.ego_fallbacks : t.opponent_fallbacks) += r.fallbacks[i];
      (ego ? t.ego_failed_plans : t.opponent_failed_plans) += r.failed_plans[i];
      t.clamped_controls += r.clamped_controls[i];
      auto& pool = ego ? ego_ms : opponent_ms;
      pool.insert(pool.end(), r.solve_ms[i].begin(), r.solve_ms[i].end());
      if (ego && i < static_cast<int>(r.selections.size())) {
        t.ego_selections += r.selections[i];
        t.ego_selection_switches += r.selection_switches[i];
        for (int k = 0; k < 4; ++k) t.ego_chosen_starts[k] += r.chosen_starts[i][k];
        selection_ms.insert(selection_ms.end(), r.selection_ms[i].begin(), r.selection_ms[i].end());
      }
    }
  }
  t.ego_solve_ms = summarize(std::move(ego_ms));
  t.opponent_solve_ms = summarize(std::move(opponent_ms));
  t.ego_selection_ms = summarize(std::move(selection_ms));
  t.races = std::move(races);
  return t;
}

TournamentOptions resolved(TournamentOptions options) {
  if (options.v_max_by_position.empty()) {
    options.v_max_by_position = default_speeds(options.model, options.agents);
  }
  options.planner.deadline_ms = 0;
  return options;
}

Result<std::vector<RaceRecord>> run_races(std::shared_ptr<const Track> track,
                                          TournamentOptions options, const std::vector<int>& races,
                                          const TournamentProgress& progress) {
  if (!track) return make_error(ErrorCode::invalid_argument, "track is missing", "track");
  options = resolved(std::move(options));
  if (auto errors = validate(options); !errors.empty()) return errors.front();
  std::vector<RaceRecord> out;
  out.reserve(races.size());
  for (int k : races) {
    RaceRecord record;
    auto sim = race_simulator(track, options, k, &record);
    if (!sim) return sim.error();
    record_outcome(sim->run(), options.planner.dt, &record);
    out.push_back(std::move(record));
    if (progress) progress(static_cast<int>(out.size()), static_cast<int>(races.size()));
  }
  return out;
}

Result<std::vector<RaceRecord>> run_races_parallel(std::shared_ptr<const Track> track,
                                                   TournamentOptions options,
                                                   const std::vector<int>& races, int threads,
                                                   const TournamentProgress& progress) {
  if (!track) return make_error(ErrorCode::invalid_argument, "track is missing", "track");
  if (threads < 1) {
    return make_error(ErrorCode::invalid_argument, "threads must be >= 1", "threads");
  }
  options = resolved(std::move(options));
  if (auto errors = validate(options); !errors.empty()) return errors.front();
  if (threads > 1 && !runs_on_threads(options)) {
    return make_error(ErrorCode::invalid_argument,
                      std::string("solver ") + solver::to_string(options.planner.solver) +
                          " is not thread-safe: run its races in processes, or on one thread",
                      "solver");
  }
  threads = static_cast<int>(std::min<std::size_t>(threads, races.size()));
  if (threads <= 1) return run_races(std::move(track), std::move(options), races, progress);

  const int total = static_cast<int>(races.size());
  std::vector<RaceRecord> out(races.size());
  std::atomic<std::size_t> next{0};
  std::atomic<bool> stop{false};
  std::mutex mutex;  // guards done, the progress calls, failed and thrown
  int done = 0;
  std::optional<std::pair<std::size_t, Error>> failed;  // position in `races`, its Error
  std::exception_ptr thrown;
  auto work = [&] {
    // Races are taken in the given order and none after a failure, so every race before a failed
    // one was taken and runs to its end: the lowest failed position is run_races's Error.
    while (!stop.load()) {
      const std::size_t i = next.fetch_add(1);
      if (i >= races.size()) return;
      try {
        RaceRecord record;
        auto sim = race_simulator(track, options, races[i], &record);
        if (!sim) {
          stop = true;
          std::lock_guard<std::mutex> lock(mutex);
          if (!failed || i < failed->first) failed.emplace(i, sim.error());
          return;
        }
        record_outcome(sim->run(), options.planner.dt, &record);
        out[i] = std::move(record);
        if (progress) {
          std::lock_guard<std::mutex> lock(mutex);
          progress(++done, total);
        }
      } catch (...) {  // rethrown in the caller's thread, as run_races would let it through
        stop = true;
        std::lock_guard<std::mutex> lock(mutex);
        if (!thrown) thrown = std::current_exception();
        return;
      }
    }
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) {
    try {
      pool.emplace_back(work);
    } catch (const std::system_error&) {
      break;  // no more threads: those started and this one share the races
    }
  }
  work();
  for (std::thread& t : pool) t.join();
  if (thrown) std::rethrow_exception(thrown);
  if (failed) return failed->second;
  return out;
}

std::optional<Error> validate(const Shard& shard) {
  if (shard.count < 1 || shard.count > kMaxShards) {
    return make_error(ErrorCode::out_of_range,
                      "shard count must be in [1, " + std::to_string(kMaxShards) + "]", "shard");
  }
  if (shard.index < 0 || shard.index >= shard.count) {
    return make_error(ErrorCode::out_of_range,
                      "shard index must be in [0, " + std::to_string(shard.count - 1) + "]",
                      "shard");
  }
  return std::nullopt;
}

std::vector<int> shard_races(int starts, const Shard& shard) {
  std::vector<int> races;
  if (shard.count < 1 || shard.index < 0) return races;
  for (int k = shard.index; k < starts; k += shard.count) races.push_back(k);
  return races;
}

Result<TournamentResult> run_tournament(std::shared_ptr<const Track> track,
                                        TournamentOptions options,
                                        const TournamentProgress& progress, int threads,
                                        const Shard& shard) {
  options = resolved(std::move(options));
  if (auto bad = validate(shard)) return *bad;
  const std::vector<int> races = shard_races(options.starts, shard);
  auto records = run_races_parallel(std::move(track), options, races, threads, progress);
  if (!records) return records.error();
  return summarize_tournament(options, std::move(records).value());
}

StartPairs pair_starts(const TournamentResult& t, const TournamentResult& b) {
  StartPairs p;
  for (std::size_t k = 0; k < t.races.size() && k < b.races.size(); ++k) {
    const RaceRecord& x = t.races[k];
    const RaceRecord& y = b.races[k];
    const bool ex = x.winner && *x.winner == x.ego, ey = y.winner && *y.winner == y.ego;
    (ex && ey ? p.both : ex ? p.ego_only : ey ? p.baseline_only : p.neither) += 1;
    p.per_start.push_back(StartPair{x.race, x.ego, ex, ey, static_cast<int>(x.collisions.size()),
                                    static_cast<int>(y.collisions.size())});
  }
  return p;
}

bool runs_on_threads(const TournamentOptions& options) {
  // race_simulator hands every agent the same planner options: resolved(options).planner.
  return thread_safe(resolved(options).planner.solver);
}

const char* to_string(Parallelism p) {
  switch (p) {
    case Parallelism::none:
      return "none";
    case Parallelism::threads:
      return "threads";
    case Parallelism::processes:
      return "processes";
  }
  return "unknown";
}

Parallelism choose_parallelism(const std::vector<TournamentOptions>& runs, int jobs) {
  if (jobs <= 1) return Parallelism::none;
  const bool threads = std::all_of(runs.begin(), runs.end(),
                                   [](const TournamentOptions& o) { return runs_on_threads(o); });
  return threads ? Parallelism::threads : Parallelism::processes;
}

}  // namespace rapid::sim
