// The judge of issue 14 (docs/solver_judge.md): records the corpus of OcpProblems that seeded
// closed-loop races hand to Ipopt, and runs the reference (Ipopt at tol 1e-8, no acceptable stop)
// over it.
//   rapid_judge record --out tests/corpus      regenerate the committed corpus
//   rapid_judge check tests/corpus [--every K] print the reference's summary (JSON)
//   rapid_judge check tests/corpus --solver ipm   our interior-point solver (solver/src/ipm)
//                                  beside the reference, interleaved (docs/solver_ipm.md)
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <random>
#include <set>

#include "ipm/ipm_solver.hpp"
#include "judge_reference.hpp"
#include "ocp_corpus.hpp"
#include "ocp_tnlp.hpp"
#include "rapid/io/track_files.hpp"
#include "rapid/sim/builtin_tracks.hpp"
#include "rapid/sim/simulator.hpp"
#include "rapid/sim/tournament.hpp"

namespace fs = std::filesystem;
namespace sv = rapid::solver;
namespace sm = rapid::sim;
namespace sd = rapid::solver::detail;
namespace io = rapid::io;
using nlohmann::json;

namespace {

// ---------------------------------------------------------------------------------------------
// The scenario registry: each scenario is a few seeded races; each race records the solves of
// its chosen agents' planners over one window of at most kWindow consecutive steps.
constexpr int kWindow = 20;

struct Scenario {
  std::string name;
  std::string track;  // built-in name or a path (the kidney CSV)
  sv::ModelKind model = sv::ModelKind::dubins;
  std::vector<sv::PlannerKind> planners;  // per agent (race order)
  std::vector<double> v_max;              // per agent; empty: tournament defaults
  bool grid = false;                      // grid start (else the tournament's random starts)
  double grid_gap = 1.2, grid_lateral = 0.35, grid_jitter = 0.1;
  std::vector<std::uint64_t> seeds;
  int window_start = 0;    // first recorded step
  std::set<int> recorded;  // agents whose planners are recorded
  int certify_every = 0;   // RAPID agents certify every k-th recorded step (0: never)
};

std::vector<Scenario> scenarios(const std::string& kidney) {
  using sv::ModelKind;
  using P = sv::PlannerKind;
  const auto dubins = ModelKind::dubins, quad = ModelKind::quadrotor;
  const P R = P::rapid, M = P::reactive, S = P::seibr;
  std::vector<Scenario> s;
  // Two and three agents from the tournament's random starts (Tables I, III, IV).
  s.push_back({.name = "oval_dubins_2",
               .track = "oval",
               .model = dubins,
               .planners = {R, M},
               .seeds = {1, 2, 3, 4},
               .recorded = {0, 1},
               .certify_every = 4});
  s.push_back({.name = "hairpin_dubins_2_seibr",
               .track = "hairpin",
               .model = dubins,
               .planners = {S, R},
               .seeds = {5, 6},
               .recorded = {0, 1},
               .certify_every = 5});
  s.push_back({.name = "narrow_dubins_3",
               .track = "narrow",
               .model = dubins,
               .planners = {R, S, M},
               .seeds = {7, 8},
               .recorded = {0, 1, 2},
               .certify_every = 5});
  s.push_back({.name = "kidney_dubins_2",
               .track = kidney,
               .model = dubins,
               .planners = {M, R},
               .seeds = {10, 11, 12},
               .window_start = 10,
               .recorded = {0, 1},
               .certify_every = 4});
  s.push_back({.name = "oval_quadrotor_2",
               .track = "oval",
               .model = quad,
               .planners = {R, M},
               .seeds = {13, 14, 15},
               .recorded = {0, 1},
               .certify_every = 4});
  s.push_back({.name = "hairpin_quadrotor_2_seibr",
               .track = "hairpin",
               .model = quad,
               .planners = {S, M},
               .seeds = {16, 17},
               .recorded = {0, 1}});
  // Larger fields from a jittered grid: joint problems at N = 5 and 10.
  s.push_back({.name = "oval_dubins_5",
               .track = "oval",
               .model = dubins,
               .planners = {R, M, R, M, M},
               .v_max = {2.5, 2.45, 2.4, 2.35, 2.3},
               .grid = true,
               .grid_gap = 1.0,
               .seeds = {18, 19, 20},
               .recorded = {0, 1},
               .certify_every = 5});
  s.push_back({.name = "kidney_dubins_5",
               .track = kidney,
               .model = dubins,
               .planners = {R, M, M, M, M},
               .v_max = {2.5, 2.45, 2.4, 2.35, 2.3},
               .grid = true,
               .grid_gap = 1.0,
               .seeds = {21},
               .recorded = {0, 1},
               .certify_every = 5});
  s.push_back({.name = "narrow_dubins_5_pack",
               .track = "narrow",
               .model = dubins,
               .planners = {M, R, M, S, M},
               .v_max = {1.8, 1.8, 1.8, 1.8, 1.8},
               .grid = true,
               .grid_gap = 0.5,
               .grid_lateral = 0.3,
               .seeds = {22},
               .recorded = {0, 1, 2, 3, 4}});
  s.push_back({.name = "oval_quadrotor_5",
               .track = "oval",
               .model = quad,
               .planners = {R, M, M, M, M},
               .v_max = {1.8, 1.75, 1.7, 1.65, 1.6},
               .grid = true,
               .grid_gap = 0.8,
               .seeds = {24, 25},
               .recorded = {0, 1},
               .certify_every = 5});
  s.push_back({.name = "oval_dubins_10",
               .track = "oval",
               .model = dubins,
               .planners = {R, M, M, M, M, R, M, M, M, M},
               .grid = true,
               .grid_gap = 1.0,
               .seeds = {26, 27},
               .recorded = {0, 5}});
  s.push_back({.name = "kidney_dubins_10",
               .track = kidney,
               .model = dubins,
               .planners = {R, M, M, M, M, M, M, M, M, M},
               .grid = true,
               .grid_gap = 1.0,
               .seeds = {28},
               .recorded = {0, 3}});
  // Soft-problem recoveries: snapshots that violate a constraint (a grid beyond the edge margin,
  // agents closer than d_min).
  s.push_back({.name = "oval_dubins_5_offtrack",
               .track = "oval",
               .model = dubins,
               .planners = {R, M, M, M, R},
               .v_max = {2.5, 2.45, 2.4, 2.35, 2.3},
               .grid = true,
               .grid_gap = 0.7,
               .grid_lateral = 1.15,
               .grid_jitter = 0.05,
               .seeds = {29, 30, 33},
               .recorded = {0, 1, 2, 3, 4}});
  s.push_back({.name = "hairpin_quadrotor_4_overlap",
               .track = "hairpin",
               .model = quad,
               .planners = {R, M, S, R},
               .v_max = {1.8, 1.75, 1.7, 1.65},
               .grid = true,
               .grid_gap = 0.2,
               .grid_lateral = 0.1,
               .grid_jitter = 0.02,
               .seeds = {31},
               .recorded = {0, 1, 2, 3}});
  return s;
}

// ---------------------------------------------------------------------------------------------
// Recording.

struct Sink {
  bool on = false;
  std::string scenario, track;
  std::uint64_t seed = 0;
  int step = 0;
  std::vector<std::string> lines;
  std::map<std::string, int> counts;
  int serial = 0;
};

class Recorder final : public sd::SolveObserver {
 public:
  Recorder(Sink* sink, int agent, sv::PlannerKind kind) : sink_(sink), agent_(agent), kind_(kind) {}

  void on_solve(const sd::OcpTnlp& tnlp, const sd::SolveSettings& settings,
                const sd::SolveReport& report) override {
    if (!sink_->on) return;
    io::CorpusEntry e;
    e.problem = tnlp.problem();
    e.track = sink_->track;
    e.warm = settings.warm;
    e.has_duals = settings.warm && tnlp.start_has_duals();
    e.start = {tnlp.start_x(), tnlp.start_z_l(), tnlp.start_z_u(), tnlp.start_lambda()};
    e.max_iterations = settings.max_iterations;
    e.tolerance = settings.tolerance;
    e.source = {sink_->scenario, sink_->seed,          sink_->step,
                agent_,          sv::to_string(kind_), sd::to_string(settings.purpose),
                settings.round};
    io::start_values(e, &e.start_objective, &e.start_g_l1);
    e.production.status = report.status;
    e.production.iterations = report.iterations;
    e.production.objective = tnlp.objective();
    if (tnlp.finalized()) {
      const sd::KktError k = sd::kkt_error(
          e.problem, {tnlp.final_x(), tnlp.final_z_l(), tnlp.final_z_u(), tnlp.final_lambda()});
      e.production.kkt_error = k.value;
      e.production.active_collision_rows = k.active_collision_rows;
    } else {
      e.production.kkt_error = std::nan("");
    }
    // Labels: what solved it, the model, the track, soft recoveries and packs.
    const bool br = settings.purpose == sd::SolvePurpose::best_response_warm ||
                    settings.purpose == sd::SolvePurpose::best_response_cold;
    if (br)
      e.labels.push_back("best_response");
    else if (kind_ == sv::PlannerKind::seibr)
      e.labels.push_back("seibr_round");
    else if (kind_ == sv::PlannerKind::reactive)
      e.labels.push_back("reactive");
    else
      e.labels.push_back("rapid_joint_n" + std::to_string(e.problem.agents.size()));
    e.labels.push_back(sv::to_string(e.problem.agents[0].model->kind()));
    e.labels.push_back(e.problem.track->name());
    if (settings.purpose == sd::SolvePurpose::soft) e.labels.push_back("soft_recovery");
    if (e.production.active_collision_rows >= 2) e.labels.push_back("pack");
    e.id = sink_->scenario + "/" + std::to_string(sink_->seed) + "/" + std::to_string(sink_->step) +
           "/" + std::to_string(agent_) + "/" + std::to_string(sink_->serial++);
    for (const auto& l : e.labels) ++sink_->counts[l];
    sink_->lines.push_back(io::corpus_line(e));
  }

 private:
  Sink* sink_;
  int agent_;
  sv::PlannerKind kind_;
};

// Asks for the certificate every k-th call while recording (RAPID only).
class CertifyingPlanner final : public sv::Planner {
 public:
  CertifyingPlanner(std::unique_ptr<sv::Planner> inner, const Sink* sink, int every)
      : inner_(std::move(inner)), sink_(sink), every_(every) {}
  sv::PlannerKind kind() const override { return inner_->kind(); }
  int ego() const override { return inner_->ego(); }
  void reset() override { inner_->reset(); }
  sv::Result<sv::PlanResult> plan(const sv::PlanRequest& request) override {
    sv::PlanRequest r = request;
    if (sink_->on && every_ > 0) r.certify = calls_++ % every_ == 0;
    return inner_->plan(r);
  }

 private:
  std::unique_ptr<sv::Planner> inner_;
  const Sink* sink_;
  int every_, calls_ = 0;
};

sv::Result<sv::Track> load_track(const std::string& name) {
  return io::resolve_track(name);
}

int record(const std::string& out, const std::string& kidney, bool quick) {
  const auto t0 = std::chrono::steady_clock::now();
  fs::create_directories(fs::path(out) / "tracks");
  for (const auto& f : fs::directory_iterator(out))
    if (f.path().extension() == ".jsonl") fs::remove(f.path());
  json manifest;
  std::map<std::string, int> totals;
  int total = 0;
  std::set<std::string> tracks_written;
  for (const Scenario& sc : scenarios(kidney)) {
    auto track_r = load_track(sc.track);
    if (!track_r) {
      std::cerr << "track " << sc.track << ": " << track_r.error().message << "\n";
      return 1;
    }
    auto track = std::make_shared<const sv::Track>(std::move(*track_r));
    if (tracks_written.insert(track->name()).second) {
      std::ofstream(fs::path(out) / "tracks" / (track->name() + ".json"))
          << io::track_to_json(*track) << "\n";
    }
    const int n = static_cast<int>(sc.planners.size());
    Sink sink;
    sink.scenario = sc.name;
    sink.track = track->name();
    const auto seeds = quick ? std::vector<std::uint64_t>{sc.seeds.front()} : sc.seeds;
    for (std::uint64_t seed : seeds) {
      sink.seed = seed;
      std::vector<sm::SimAgent> agents;
      std::vector<double> vmax = sc.v_max.empty() ? sm::default_speeds(sc.model, n) : sc.v_max;
      for (int i = 0; i < n; ++i) {
        sm::SimAgent a;
        a.spec.id = "a" + std::to_string(i);
        a.spec.model = sc.model;
        a.spec.limits = sv::default_limits(sc.model);
        a.spec.limits.v_max = vmax[i];
        a.planner = sc.planners[i];
        agents.push_back(a);
      }
      sv::PlannerOptions po;
      // The corpus was recorded from Ipopt-driven races (tests/corpus, recorded at 79325f9):
      // pinned, so that `record` regenerates it whatever the planners' default solver.
      po.solver = sv::SolverKind::ipopt;
      po.horizon = 5;
      sm::SimOptions so;
      so.seed = seed;
      so.max_steps = sc.window_start + kWindow;
      if (sc.grid) {
        so.grid.gap = sc.grid_gap;
        so.grid.lateral = sc.grid_lateral;
        so.grid.jitter = sc.grid_jitter;
      } else {
        std::mt19937_64 rng(sm::race_seed(seed, 0));
        std::vector<sv::AgentSpec> specs;
        auto starts = sm::sample_starts(*track, sc.model, n, agents[0].spec.limits.radius,
                                        sm::StartSampling{}, rng);
        if (!starts) {
          std::cerr << sc.name << ": " << starts.error().message << "\n";
          return 1;
        }
        so.initial_states = *starts;
      }
      auto factory = [&](sv::PlannerKind kind, const sv::RaceSetup& setup,
                         int ego) -> sv::Result<std::unique_ptr<sv::Planner>> {
        sv::RaceSetup s = setup;
        if (sc.recorded.count(ego)) s.solve_observer = std::make_shared<Recorder>(&sink, ego, kind);
        auto p = sv::make_planner(kind, s, ego);
        if (!p) return p.error();
        if (kind == sv::PlannerKind::rapid && sc.certify_every > 0 && sc.recorded.count(ego))
          return std::unique_ptr<sv::Planner>(
              new CertifyingPlanner(std::move(*p), &sink, sc.certify_every));
        return std::move(*p);
      };
      auto session = sm::SimSession::create(track, agents, po, so, factory);
      if (!session) {
        std::cerr << sc.name << ": " << session.error().field << ": " << session.error().message
                  << "\n";
        return 1;
      }
      while (!session->done()) {
        sink.step = session->steps();
        sink.on = sink.step >= sc.window_start && sink.step < sc.window_start + kWindow;
        auto r = session->step();
        if (!r) break;
      }
      sink.on = false;
    }
    std::ofstream f(fs::path(out) / (sc.name + ".jsonl"));
    for (const auto& l : sink.lines) f << l << "\n";
    manifest["scenarios"][sc.name] = {{"problems", sink.lines.size()}, {"labels", sink.counts}};
    for (const auto& [l, c] : sink.counts) totals[l] += c;
    total += static_cast<int>(sink.lines.size());
    std::cerr << sc.name << ": " << sink.lines.size() << " problems\n";
  }
  manifest["problems"] = total;
  manifest["labels"] = totals;
  manifest["command"] = "rapid_judge record --out " + out;
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::ofstream(fs::path(out) / "manifest.json") << manifest.dump(2) << "\n";
  json report = manifest;
  report["wall_s"] = secs;
  std::cout << report.dump(2) << "\n";
  return 0;
}

// ---------------------------------------------------------------------------------------------
// The reference over the corpus.

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  return v[static_cast<size_t>(std::min<double>(v.size() - 1, std::floor(q * v.size())))];
}

int check(const std::string& folder, int every, int max_iterations, double tol,
          bool list_failures) {
  const auto t0 = std::chrono::steady_clock::now();
  auto corpus = io::load_corpus(folder, every);
  if (!corpus) {
    std::cerr << corpus.error().message << "\n";
    return 1;
  }
  sd::IpoptRunner runner;
  struct Acc {
    int count = 0, converged = 0, solved = 0, production_solved = 0, rebuilt = 0;
    std::vector<double> iterations, e, active, product;
  };
  std::map<std::string, Acc> by;
  json failures = json::array();
  for (const auto& e : corpus->entries) {
    double f0 = 0, g0 = 0;
    io::start_values(e, &f0, &g0);
    const bool rebuilt = f0 == e.start_objective && g0 == e.start_g_l1;
    const io::ReferenceResult r = io::reference_solve(e, runner, max_iterations, tol);
    const bool solved = r.kkt.value <= sd::kJudgeTolerance;
    std::vector<std::string> labels = e.labels;
    labels.push_back("all");
    for (const auto& l : labels) {
      Acc& a = by[l];
      ++a.count;
      a.converged += r.converged;
      a.solved += solved;
      a.production_solved += e.production.kkt_error <= sd::kJudgeTolerance;
      a.rebuilt += rebuilt;
      a.iterations.push_back(r.iterations);
      a.e.push_back(r.kkt.value);
      a.active.push_back(r.kkt.active_collision_rows);
      if (r.converged) a.product.push_back(r.kkt.complementarity_product);
    }
    if (list_failures && (!solved || !rebuilt))
      failures.push_back({{"id", e.id},
                          {"status", r.status},
                          {"E", r.kkt.value},
                          {"violation", r.kkt.constraint_violation},
                          {"stationarity", r.kkt.stationarity},
                          {"complementarity", r.kkt.complementarity},
                          {"complementarity_at", r.kkt.complementarity_at},
                          {"n", r.point.x.size()},
                          {"x_at", r.kkt.complementarity_at >= 0 &&
                                           r.kkt.complementarity_at < (int)r.point.x.size()
                                       ? r.point.x[r.kkt.complementarity_at]
                                       : 0.0},
                          {"collision_row", sd::OcpTnlp(e.problem).collision_row()},
                          {"rebuilt", rebuilt}});
  }
  json out;
  for (auto& [l, a] : by) {
    out["categories"][l] = {{"count", a.count},
                            {"reference_converged", a.converged},
                            {"reference_E_le_1e-6", a.solved},
                            {"production_E_le_1e-6", a.production_solved},
                            {"rebuilt_exactly", a.rebuilt},
                            {"iterations",
                             {{"median", quantile(a.iterations, 0.5)},
                              {"p90", quantile(a.iterations, 0.9)},
                              {"max", quantile(a.iterations, 1.0)}}},
                            {"E",
                             {{"median", quantile(a.e, 0.5)},
                              {"p90", quantile(a.e, 0.9)},
                              {"max", quantile(a.e, 1.0)}}},
                            {"complementarity_product_max_converged", quantile(a.product, 1.0)},
                            {"active_collision_rows_max", quantile(a.active, 1.0)}};
  }
  out["every"] = every;
  out["max_iterations"] = max_iterations;
  out["tol"] = tol;
  out["wall_s"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (list_failures) out["failures"] = failures;
  std::cout << out.dump(2) << "\n";
  return 0;
}

// Our interior-point solver (solver/src/ipm) from each recorded start at the problem's own
// (production) iteration cap, beside the reference, solve by solve (interleaved: the same load).
int check_ipm(const std::string& folder, int every, int max_iterations, double tol,
              bool list_failures, const std::string& linear, bool warm_check,
              std::optional<double> warm_mu) {
  using Clock = std::chrono::steady_clock;
  const auto t0 = Clock::now();
  auto corpus = io::load_corpus(folder, every);
  if (!corpus) {
    std::cerr << corpus.error().message << "\n";
    return 1;
  }
  sd::IpoptRunner runner;
  sd::IpmWorkspace workspace;
  sd::IpmOptions opt;
  if (linear == "dense") opt.linear_solver = sd::IpmLinearSolver::dense;
  struct Acc {
    int count = 0, ref_solved = 0, ipm_solved = 0, ipm_solved_where_ref = 0, converged = 0;
    int same = 0, better = 0, worse = 0;
    std::map<std::string, int> statuses;
    std::vector<double> it, ref_it, t, ref_t, t_it, ref_t_it;
    int warm_checked = 0, warm_ok = 0;
    std::vector<double> warm_it, warm_moved;
  };
  std::map<std::string, Acc> by;
  json failures = json::array(), warm_misses = json::array();
  for (const auto& e : corpus->entries) {
    auto a0 = Clock::now();
    const io::ReferenceResult r = io::reference_solve(e, runner, max_iterations, tol);
    const double ref_s = std::chrono::duration<double>(Clock::now() - a0).count();
    sd::IpmStart start{e.start.x, e.start.z_l, e.start.z_u, e.start.lambda, e.has_duals, e.warm};
    opt.max_iterations = e.max_iterations;
    a0 = Clock::now();
    const sd::IpmResult q = sd::ipm_solve(e.problem, start, opt, workspace);
    const double ipm_s = std::chrono::duration<double>(Clock::now() - a0).count();
    const sd::KktError k = q.point.x.size() == e.start.x.size() ? sd::kkt_error(e.problem, q.point)
                                                                : sd::KktError{.value = INFINITY};
    const bool ref_ok = r.kkt.value <= sd::kJudgeTolerance, ok = k.value <= sd::kJudgeTolerance;
    double scale = 1;
    for (double v : r.point.lambda) scale += std::abs(v);
    for (double v : r.point.z_l) scale += std::abs(v);
    for (double v : r.point.z_u) scale += std::abs(v);
    const double df = q.objective - r.objective;
    // Acceptance check of issue 14: Ipopt warm-started at our point stops within 5 iterations
    // without moving more than 1e-5.
    int ws_iterations = -1;
    double ws_moved = 0;
    if (ok && warm_check) {
      io::CorpusEntry w = e;
      w.start = q.point;
      w.has_duals = w.warm = true;
      const io::ReferenceResult rw = io::reference_solve(w, runner, max_iterations, tol, warm_mu);
      ws_iterations = rw.iterations;
      for (size_t i = 0; i < q.point.x.size(); ++i)
        ws_moved = std::max(ws_moved, std::abs(rw.point.x[i] - q.point.x[i]));
    }
    if (ws_iterations >= 0 && !(ws_iterations <= 5 && ws_moved <= 1e-5))
      warm_misses.push_back({{"id", e.id},
                             {"reference_solved", ref_ok},
                             {"E", k.value},
                             {"ipopt_iterations", ws_iterations},
                             {"moved", ws_moved}});
    std::vector<std::string> labels = e.labels;
    labels.push_back("all");
    for (const auto& l : labels) {
      Acc& a = by[l];
      ++a.count;
      a.ref_solved += ref_ok;
      a.ipm_solved += ok;
      a.ipm_solved_where_ref += ok && ref_ok;
      a.converged += q.status == sd::IpmStatus::converged;
      if (ws_iterations >= 0) {
        ++a.warm_checked;
        a.warm_ok += ws_iterations <= 5 && ws_moved <= 1e-5;
        a.warm_it.push_back(ws_iterations);
        a.warm_moved.push_back(ws_moved);
      }
      ++a.statuses[sd::to_string(q.status)];
      if (ok && ref_ok) {
        if (std::abs(df) <= 1e-6 * scale)
          ++a.same;
        else if (df < 0)
          ++a.better;
        else
          ++a.worse;
      }
      a.it.push_back(q.iterations);
      a.ref_it.push_back(r.iterations);
      a.t.push_back(ipm_s * 1e3);
      a.ref_t.push_back(ref_s * 1e3);
      a.t_it.push_back(ipm_s * 1e6 / std::max(1, q.iterations));
      a.ref_t_it.push_back(ref_s * 1e6 / std::max(1, r.iterations));
    }
    if (list_failures && ((ref_ok && !ok) || q.status != sd::IpmStatus::converged)) {
      json tail = json::array();
      for (size_t i = q.trace.size() > 3 ? q.trace.size() - 3 : 0; i < q.trace.size(); ++i) {
        const auto& t = q.trace[i];
        tail.push_back({t.objective, t.inf_pr, t.inf_du, t.mu, t.alpha_pr, t.alpha_du, t.delta_w,
                        t.ls_trials});
      }
      failures.push_back({{"id", e.id},
                          {"trace_tail", tail},
                          {"reference_solved", ref_ok},
                          {"reference_status", r.status},
                          {"status", sd::to_string(q.status)},
                          {"iterations", q.iterations},
                          {"E", k.value},
                          {"violation", k.constraint_violation},
                          {"stationarity", k.stationarity},
                          {"stationarity_at", k.stationarity_at},
                          {"violation_at", k.violation_at},
                          {"complementarity_at", k.complementarity_at},
                          {"n", q.point.x.size()},
                          {"complementarity", k.complementarity},
                          {"reference_iterations", r.iterations}});
    }
  }
  auto stats = [](const std::vector<double>& v) {
    return json{{"median", quantile(v, 0.5)}, {"p90", quantile(v, 0.9)}, {"max", quantile(v, 1.0)}};
  };
  json out;
  for (auto& [l, a] : by) {
    out["categories"][l] = {{"count", a.count},
                            {"reference_E_le_1e-6", a.ref_solved},
                            {"ipm_E_le_1e-6", a.ipm_solved},
                            {"ipm_E_le_1e-6_where_reference", a.ipm_solved_where_ref},
                            {"ipm_converged", a.converged},
                            {"ipm_status", a.statuses},
                            {"objective_same_better_worse", {a.same, a.better, a.worse}},
                            {"ipm_iterations", stats(a.it)},
                            {"reference_iterations", stats(a.ref_it)},
                            {"ipm_ms_per_solve", stats(a.t)},
                            {"reference_ms_per_solve", stats(a.ref_t)},
                            {"ipm_us_per_iteration", stats(a.t_it)},
                            {"reference_us_per_iteration", stats(a.ref_t_it)}};
    if (warm_check)
      out["categories"][l]["ipopt_from_ipm"] = {{"checked", a.warm_checked},
                                                {"within_5_iterations_and_1e-5", a.warm_ok},
                                                {"iterations", stats(a.warm_it)},
                                                {"moved", stats(a.warm_moved)}};
  }
  out["every"] = every;
  out["linear_solver"] = linear;
  out["reference_tol"] = tol;
  if (warm_check) {
    out["ipopt_from_ipm_warm_mu"] = warm_mu ? *warm_mu : sd::SolveSettings{}.warm_mu_init;
    out["ipopt_from_ipm_misses"] = warm_misses;
  }
  out["wall_s"] = std::chrono::duration<double>(Clock::now() - t0).count();
  if (list_failures) out["failures"] = failures;
  std::cout << out.dump(2) << "\n";
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"The judge of issue 14: the corpus of recorded OCPs and Ipopt's reference"};
  app.require_subcommand(1);
  std::string out = "tests/corpus", kidney = "tests/data/kidney.csv", folder = "tests/corpus";
  bool quick = false, failures = false;
  int every = 1, max_iterations = io::kReferenceMaxIterations;
  double tol = io::kReferenceTolerance;
  auto* rec = app.add_subcommand("record", "run the scenarios' races and write the corpus");
  rec->add_option("--out", out, "corpus folder (its *.jsonl are replaced)");
  rec->add_option("--kidney", kidney, "the kidney track's CSV");
  rec->add_flag("--quick", quick, "one race per scenario (a smoke run)");
  auto* chk = app.add_subcommand("check", "run the reference over a corpus; JSON summary");
  chk->add_option("folder", folder, "corpus folder");
  chk->add_option("--every", every, "every k-th problem of each file");
  chk->add_option("--max-iter", max_iterations, "the reference's iteration cap");
  chk->add_option("--tol", tol, "the reference's Ipopt tol (the judge's is 1e-8)");
  chk->add_flag("--failures", failures, "list the problems the reference does not solve");
  std::string solver = "ipopt", linear = "riccati";
  chk->add_option("--solver", solver, "ipopt (the reference alone) or ipm (ours beside it)")
      ->check(CLI::IsMember({"ipopt", "ipm"}));
  chk->add_option("--linear", linear, "ipm's factorisation: riccati or dense")
      ->check(CLI::IsMember({"riccati", "dense"}));
  bool warm_check = false;
  chk->add_flag("--ipopt-from-ipm", warm_check,
                "with --solver ipm: Ipopt warm-started at each of ipm's solved points (iterations, "
                "how far it moves)");
  double warm_mu = 0;
  chk->add_option("--warm-mu", warm_mu,
                  "with --ipopt-from-ipm: Ipopt's initial mu and bound pushes there (default: the "
                  "planners' warm start, 1e-6)")
      ->check(CLI::PositiveNumber);
  CLI11_PARSE(app, argc, argv);
  if (rec->parsed()) return record(out, kidney, quick);
  if (solver == "ipm")
    return check_ipm(folder, every, max_iterations, tol, failures, linear, warm_check,
                     warm_mu > 0 ? std::optional<double>(warm_mu) : std::nullopt);
  return check(folder, every, max_iterations, tol, failures);
}
