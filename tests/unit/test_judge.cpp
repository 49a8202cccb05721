// The judge of issue 14 (docs/solver_judge.md): the checker's measure on small NLPs with known
// answers, and a subset of the committed corpus: every recorded problem rebuilds exactly (its
// line reads back to the same line, f and g at the recorded start are the recorded ones) and
// Ipopt's reference solves it to the judge's tolerance.
#include <doctest/doctest.h>

#include <cmath>
#include <fstream>

#include "judge_reference.hpp"
#include "kkt_error.hpp"
#include "ocp_corpus.hpp"
#include "ocp_tnlp.hpp"
#include "rapid/sim/builtin_tracks.hpp"
#include "rapid/sim/simulator.hpp"

using namespace rapid::solver::detail;
namespace io = rapid::io;

namespace {

constexpr double kInf = 1e20;

// min x0^2 + x1  s.t.  x0 + x1 = 2 (row 0),  x0 >= 1 (bound),  x1 <= 5 (bound).
// KKT point: x = (1, 1), lambda = -1 (grad: 2 x0 + lambda - z_L = 0 -> z_L = 1; 1 + lambda = 0).
NlpValues small_nlp(const std::vector<double>& x) {
  NlpValues v;
  v.grad_f = {2 * x[0], 1.0};
  v.g = {x[0] + x[1]};
  v.jac_rows = {0, 0};
  v.jac_cols = {0, 1};
  v.jac_values = {1.0, 1.0};
  v.x_l = {1.0, -kInf};
  v.x_u = {kInf, 5.0};
  v.g_l = {2.0};
  v.g_u = {2.0};
  return v;
}

// min -x  s.t.  x^2 <= 4 (row 0: g_u = 4, g_l = -inf). KKT point x = 2, lambda = 1/4.
NlpValues inequality_nlp(double x) {
  NlpValues v;
  v.grad_f = {-1.0};
  v.g = {x * x};
  v.jac_rows = {0};
  v.jac_cols = {0};
  v.jac_values = {2 * x};
  v.x_l = {-kInf};
  v.x_u = {kInf};
  v.g_l = {-kInf};
  v.g_u = {4.0};
  return v;
}

const std::string kCorpus = RAPID_CORPUS_DIR;

}  // namespace

TEST_CASE("judge: E is zero at a KKT point and measures each perturbation") {
  const NlpPoint kkt{{1.0, 1.0}, {1.0, 0.0}, {0.0, 0.0}, {-1.0}};
  KktError e = kkt_error(small_nlp(kkt.x), kkt);
  CHECK(e.value == 0.0);
  CHECK(e.s_d == 1.0);

  SUBCASE("a wrong bound multiplier is stationarity") {
    NlpPoint p = kkt;
    p.z_l[0] = 1.5;
    e = kkt_error(small_nlp(p.x), p);
    CHECK(e.stationarity == doctest::Approx(0.5));
    CHECK(e.stationarity_at == 0);
    CHECK(e.constraint_violation == 0.0);
    CHECK(e.complementarity == 0.0);  // the bound is active: min(0, 1.5)
    CHECK(e.value == doctest::Approx(0.5));
  }
  SUBCASE("large multipliers scale stationarity by s_d") {
    // ||lambda||_1 + ||z||_1 = 1 + 2000 over m + n = 3 variables and rows: s_d = 667 / 100.
    NlpPoint p = kkt;
    p.z_u[1] = 1000.0;
    p.z_l[1] = 1000.0;
    e = kkt_error(small_nlp(p.x), p);
    CHECK(e.s_d == doctest::Approx(2002.0 / 3.0 / 100.0));
    CHECK(e.stationarity_unscaled == 0.0);  // z_u and z_l cancel
    // z_L of an infinite bound counts as itself; z_U = 1000 against slack 4.
    CHECK(e.complementarity == doctest::Approx(1000.0));
  }
  SUBCASE("off the bound with its multiplier: complementarity min(slack, multiplier)") {
    NlpPoint p = kkt;
    p.x = {1.1, 0.9};  // still on the equality row
    p.z_l[0] = 1.2;    // 2 x0 - 1 - z = 0
    e = kkt_error(small_nlp(p.x), p);
    CHECK(e.stationarity == doctest::Approx(0.0));
    CHECK(e.constraint_violation == doctest::Approx(0.0));
    CHECK(e.complementarity == doctest::Approx(0.1));  // min(0.1, 1.2)
    CHECK(e.complementarity_product == doctest::Approx(0.12));
    CHECK(e.complementarity_at == 0);
  }
  SUBCASE("an equality row and a bound violated") {
    NlpPoint p = kkt;
    p.x = {0.9, 1.0};
    p.z_l[0] = 0.8;
    e = kkt_error(small_nlp(p.x), p);
    CHECK(e.constraint_violation == doctest::Approx(0.1));
    CHECK(e.stationarity == doctest::Approx(0.0));
    CHECK(e.complementarity == doctest::Approx(0.1));  // |min(-0.1, 0.8)|
  }
  SUBCASE("a negative bound multiplier is complementarity") {
    NlpPoint p = kkt;
    p.z_u[1] = -0.25;
    p.lambda[0] = -0.75;  // 1 + lambda + z_u = 0 and 2 x0 + lambda - z_l = 0: stationary
    p.z_l[0] = 1.25;
    e = kkt_error(small_nlp(p.x), p);
    CHECK(e.stationarity == doctest::Approx(0.0));
    CHECK(e.complementarity == doctest::Approx(0.25));  // |min(4, -0.25)|
  }
  SUBCASE("fixed variables are parameters") {
    NlpValues v = small_nlp(kkt.x);
    v.x_l[1] = v.x_u[1] = 1.0;
    NlpPoint p = kkt;
    p.lambda[0] = -3.0;  // row 0's stationarity in x1 is not checked; x0's is 2 - 3 - z
    p.z_l[0] = 0.0;
    e = kkt_error(v, p);
    CHECK(e.stationarity == doctest::Approx(1.0));
    CHECK(e.stationarity_at == 0);
  }
}

TEST_CASE("judge: the sign of an inequality row's multiplier") {
  NlpPoint p{{2.0}, {0.0}, {0.0}, {0.25}};
  KktError e = kkt_error(inequality_nlp(2.0), p);
  CHECK(e.value == doctest::Approx(0.0));
  // The wrong sign: a lower-bound multiplier of a row without a lower bound.
  p.lambda[0] = -0.25;
  e = kkt_error(inequality_nlp(2.0), p);
  CHECK(e.complementarity == doctest::Approx(0.25));
  CHECK(e.stationarity == doctest::Approx(2.0));  // -1 - 4 * 0.25
  // Inside the row at x = 1: slack 3, multiplier 0.5 -> 0.5.
  p = {{1.0}, {0.0}, {0.0}, {0.5}};
  e = kkt_error(inequality_nlp(1.0), p);
  CHECK(e.stationarity == doctest::Approx(0.0));
  CHECK(e.complementarity == doctest::Approx(0.5));
}

TEST_CASE("judge: a corrupt corpus line is an error naming what is wrong") {
  auto corpus = io::load_corpus(kCorpus, 1000);
  REQUIRE(corpus.ok());
  REQUIRE(!corpus->entries.empty());
  const std::string good = io::corpus_line(corpus->entries.front());
  CHECK(!io::parse_corpus_line("{}", corpus->tracks).ok());
  CHECK(!io::parse_corpus_line(good.substr(0, good.size() / 2), corpus->tracks).ok());
  // An unknown track, and a collision row naming an agent the problem does not have.
  io::CorpusEntry e = corpus->entries.front();
  e.track = "nowhere";
  auto r = io::parse_corpus_line(io::corpus_line(e), corpus->tracks);
  REQUIRE(!r.ok());
  CHECK(r.error().field == "problem.track");
  e = corpus->entries.front();
  e.problem.collisions.push_back({0, {false, 99}, 1, 0.3, false});
  r = io::parse_corpus_line(io::corpus_line(e), corpus->tracks);
  REQUIRE(!r.ok());
  CHECK(r.error().field == "problem.collisions");
}

TEST_CASE("judge: recorded problems rebuild exactly and the reference solves them") {
  // Every 40th problem of each file: a few dozen, every scenario.
  auto corpus = io::load_corpus(kCorpus, 40);
  REQUIRE_MESSAGE(corpus.ok(), (corpus.ok() ? "" : corpus.error().message));
  REQUIRE(corpus->entries.size() >= 30);
  IpoptRunner runner;
  int converged = 0, bound_checked = 0;
  for (const auto& e : corpus->entries) {
    CAPTURE(e.id);
    // The reader's problem writes back to the same line.
    auto again = io::parse_corpus_line(io::corpus_line(e), corpus->tracks);
    REQUIRE(again.ok());
    CHECK(io::corpus_line(*again) == io::corpus_line(e));
    // The same NLP: f and sum |g| at the start are bit for bit the recorder's.
    double f = 0, g = 0;
    io::start_values(e, &f, &g);
    CHECK(f == e.start_objective);
    CHECK(g == e.start_g_l1);

    // The reference at the judge's tol: where Ipopt converges, feasible and stationary; the
    // complementarity part min(slack, multiplier) can stay near sqrt(mu) at tol 1e-8 for a
    // weakly active bound (docs/solver_judge.md), so E <= 1e-6 is asked of the reference at
    // tol 1e-12, which reaches it wherever it converges.
    const io::ReferenceResult r = io::reference_solve(e, runner);
    if (!r.converged) continue;
    ++converged;
    CHECK(r.kkt.constraint_violation <= kJudgeTolerance);
    CHECK(r.kkt.stationarity <= kJudgeTolerance);
    const io::ReferenceResult tight =
        io::reference_solve(e, runner, io::kReferenceMaxIterations, 1e-12);
    REQUIRE(tight.converged);
    CHECK(tight.kkt.value <= kJudgeTolerance);

    // A known perturbation of a real problem: a Dubins variable at its upper bound (a speed or
    // an acceleration) pushed 0.01 past it. Its dynamics rows move by 0.01 or 0.01 dt, so the
    // violation is 0.01.
    if (e.problem.agents[0].model->kind() != rapid::solver::ModelKind::dubins) continue;
    NlpValues v = evaluate_nlp(e.problem, tight.point.x, nullptr);
    for (size_t i = 0; i < v.x_u.size(); ++i) {
      if (v.x_u[i] < 1e19 && v.x_l[i] != v.x_u[i] && v.x_u[i] - tight.point.x[i] <= 1e-6) {
        NlpPoint p = tight.point;
        p.x[i] = v.x_u[i] + 0.01;
        const KktError k = kkt_error(e.problem, p);
        CHECK(k.constraint_violation == doctest::Approx(0.01).epsilon(1e-3));
        ++bound_checked;
        break;
      }
    }
  }
  CHECK(converged >= static_cast<int>(corpus->entries.size()) - 2);
  CHECK(bound_checked >= 10);
}

namespace {

// Counts the solves it sees, by purpose.
class CountingObserver final : public SolveObserver {
 public:
  void on_solve(const OcpTnlp& tnlp, const SolveSettings& settings, const SolveReport&) override {
    ++count;
    if (settings.purpose == SolvePurpose::best_response_warm) ++best_responses;
    if (settings.round > 0) ++later_rounds;
    CHECK(tnlp.start_x().size() == static_cast<size_t>(tnlp.num_variables()));
  }
  int count = 0, best_responses = 0, later_rounds = 0;
};

// A planner that asks for the certificate on every call.
class Certifying final : public rapid::solver::Planner {
 public:
  explicit Certifying(std::unique_ptr<rapid::solver::Planner> p) : p_(std::move(p)) {}
  rapid::solver::PlannerKind kind() const override { return p_->kind(); }
  int ego() const override { return p_->ego(); }
  void reset() override { p_->reset(); }
  rapid::solver::Result<rapid::solver::PlanResult> plan(
      const rapid::solver::PlanRequest& r) override {
    rapid::solver::PlanRequest c = r;
    c.certify = true;
    return p_->plan(c);
  }

 private:
  std::unique_ptr<rapid::solver::Planner> p_;
};

}  // namespace

TEST_CASE("judge: an observer sees every solve and changes no plan") {
  namespace sv = rapid::solver;
  namespace sm = rapid::sim;
  auto track = std::make_shared<const sv::Track>(*sm::builtin_track("hairpin"));
  std::vector<sm::SimAgent> agents(3);
  const sv::PlannerKind kinds[] = {sv::PlannerKind::rapid, sv::PlannerKind::seibr,
                                   sv::PlannerKind::reactive};
  for (int i = 0; i < 3; ++i) {
    agents[i].spec.id = "a" + std::to_string(i);
    agents[i].spec.limits.v_max = 2.3 + 0.1 * i;
    agents[i].planner = kinds[i];
  }
  sm::SimOptions so;
  const int steps = 12;
  so.max_steps = steps;
  so.grid.gap = 0.8;
  auto run = [&](bool observed, std::vector<std::shared_ptr<CountingObserver>>* seen) {
    auto factory = [&](sv::PlannerKind kind, const sv::RaceSetup& setup,
                       int ego) -> sv::Result<std::unique_ptr<sv::Planner>> {
      sv::RaceSetup s = setup;
      if (observed) {
        seen->push_back(std::make_shared<CountingObserver>());
        s.solve_observer = seen->back();
      }
      auto p = sv::make_planner(kind, s, ego);
      if (!p) return p.error();
      if (kind != sv::PlannerKind::rapid) return std::move(*p);
      return std::unique_ptr<sv::Planner>(new Certifying(std::move(*p)));
    };
    auto session = sm::SimSession::create(track, agents, {}, so, factory);
    REQUIRE(session.ok());
    while (!session->done()) REQUIRE(session->step().ok());
    return session->result();
  };
  std::vector<std::shared_ptr<CountingObserver>> seen;
  const sm::SimResult plain = run(false, nullptr);
  const sm::SimResult observed = run(true, &seen);
  REQUIRE(plain.log.size() == observed.log.size());
  for (size_t k = 0; k < plain.log.size(); ++k) {
    for (size_t i = 0; i < plain.log[k].states.size(); ++i)
      CHECK(plain.log[k].states[i] == observed.log[k].states[i]);  // bit for bit
    CHECK(plain.log[k].iterations == observed.log[k].iterations);
  }
  REQUIRE(seen.size() == 3);
  // RAPID: at least one joint solve and two certificate best responses per step; SE-IBR: one
  // best response per member and round; reactive: one solve per step (or two, with a retry).
  CHECK(seen[0]->count >= 3 * steps);
  CHECK(seen[0]->best_responses >= 2 * steps);
  CHECK(seen[1]->count >= 2 * steps);
  CHECK(seen[1]->later_rounds > 0);
  CHECK(seen[2]->count >= steps);
}
