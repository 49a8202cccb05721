// Our interior-point solver (solver/src/ipm, docs/solver_ipm.md): its two factorisations of the
// condensed Newton system agree (on random stage-structured systems and along whole solves), the
// inertia signal fires on an indefinite reduced Hessian, and a handful of recorded corpus problems
// from several categories are solved to the judge's tolerance from their recorded starts.
#include <doctest/doctest.h>

#include <chrono>
#include <cmath>
#include <random>
#include <set>

#include "ipm/ipm_linear.hpp"
#include "ipm/ipm_solver.hpp"
#include "kkt_error.hpp"
#include "ocp_corpus.hpp"

using namespace rapid::solver::detail;
namespace io = rapid::io;

namespace {

const std::string kCorpus = RAPID_CORPUS_DIR;

// A random system of the condensed shape: T + 1 stages, block-diagonal H (positive definite
// blocks plus `shift` on the diagonal), dynamics rows [-A_t, -B_t, I].
void random_system(std::mt19937& rng, StageLayout& L, CondensedSystem& s, double shift) {
  std::normal_distribution<double> N(0.0, 1.0);
  const int T = 4;
  L.T = T;
  L.nx = {0, 3, 3, 3, 3};
  L.nu = {2, 2, 1, 2, 1};  // the last stage's u: slacks of stage T
  L.offset.assign(T + 1, 0);
  L.row.assign(T, 0);
  int pos = 0, row = 0;
  for (int t = 0; t <= T; ++t) {
    L.offset[t] = pos;
    pos += L.nx[t] + L.nu[t];
    if (t < T) {
      L.row[t] = row;
      row += L.nx[t + 1];
    }
  }
  L.n = pos;
  L.m = row;
  s.set_zero(L);
  for (int t = 0; t <= T; ++t) {
    const int k = L.nx[t] + L.nu[t];
    Eigen::MatrixXd M(k, k);
    for (int i = 0; i < k; ++i)
      for (int j = 0; j < k; ++j) M(i, j) = N(rng);
    s.H[t] = M * M.transpose() + shift * Eigen::MatrixXd::Identity(k, k);
    if (t < T)
      for (int i = 0; i < L.nx[t + 1]; ++i)
        for (int j = 0; j < k; ++j) s.AB[t](i, j) = N(rng);
  }
  for (int i = 0; i < L.n; ++i) s.b[i] = N(rng);
  for (int i = 0; i < L.m; ++i) s.e[i] = N(rng);
}

}  // namespace

TEST_CASE("ipm: the Riccati recursion and the dense null-space solve give the same step") {
  std::mt19937 rng(7);
  DenseKktSolver dense;
  RiccatiKktSolver riccati;
  for (int trial = 0; trial < 20; ++trial) {
    StageLayout L;
    CondensedSystem s;
    random_system(rng, L, s, 0.1);
    Eigen::VectorXd d1, y1, d2, y2;
    REQUIRE(dense.solve(L, s, 0.0, d1, y1));
    REQUIRE(riccati.solve(L, s, 0.0, d2, y2));
    CHECK((d1 - d2).norm() <= 1e-9 * (1 + d1.norm()));
    CHECK((y1 - y2).norm() <= 1e-9 * (1 + y1.norm()));
    // And it is the solution.
    const Eigen::MatrixXd H = s.dense_H(L), J = s.dense_J(L);
    CHECK((H * d2 + J.transpose() * y2 - s.b).norm() <= 1e-9 * (1 + s.b.norm() + y2.norm()));
    CHECK((J * d2 - s.e).norm() <= 1e-9 * (1 + s.e.norm()));
    // A second right-hand side through the same factorisation.
    for (int i = 0; i < L.n; ++i) s.b[i] = std::sin(i + trial);
    REQUIRE(dense.substitute(L, s, d1, y1));
    REQUIRE(riccati.substitute(L, s, d2, y2));
    CHECK((d1 - d2).norm() <= 1e-9 * (1 + d1.norm()));
    CHECK((H * d2 + J.transpose() * y2 - s.b).norm() <= 1e-9 * (1 + s.b.norm() + y2.norm()));
  }
}

TEST_CASE("ipm: the Riccati recursion by agent blocks gives the dense step") {
  std::mt19937 rng(5);
  DenseKktSolver dense;
  RiccatiKktSolver riccati;
  for (int trial = 0; trial < 10; ++trial) {
    StageLayout L;
    CondensedSystem s;
    random_system(rng, L, s, 0.1);
    // Two agents: states 1 + 2, controls per stage (the last stage's u are slacks).
    L.agent_nx = {1, 2};
    L.agent_nu = {{1, 1}, {1, 1}, {0, 1}, {1, 0}};
    for (int t = 0; t < L.T; ++t) {
      for (int i = 0; i < L.nx[t + 1]; ++i) {
        const int ki = i < 1 ? 0 : 1;
        for (int j = 0; j < L.nx[t]; ++j)
          if ((j < 1 ? 0 : 1) != ki) s.AB[t](i, j) = 0;
        for (int j = 0; j < L.nu[t]; ++j) {
          const int kj =
              j < L.agent_nu[t][0] ? 0 : (j < L.agent_nu[t][0] + L.agent_nu[t][1] ? 1 : -1);
          if (kj != ki) s.AB[t](i, L.nx[t] + j) = 0;
        }
      }
    }
    Eigen::VectorXd d1, y1, d2, y2;
    REQUIRE(dense.solve(L, s, 0.0, d1, y1));
    REQUIRE(riccati.solve(L, s, 0.0, d2, y2));
    CHECK((d1 - d2).norm() <= 1e-9 * (1 + d1.norm()));
    CHECK((y1 - y2).norm() <= 1e-9 * (1 + y1.norm()));
  }
}

TEST_CASE("ipm: an indefinite reduced Hessian fails both factorisations until regularised") {
  std::mt19937 rng(11);
  DenseKktSolver dense;
  RiccatiKktSolver riccati;
  StageLayout L;
  CondensedSystem s;
  random_system(rng, L, s, 0.0);
  // A strongly negative direction in a control of stage 2: the reduced Hessian is indefinite.
  s.H[2](L.nx[2], L.nx[2]) -= 1e3;
  Eigen::VectorXd d1, y1, d2, y2;
  CHECK_FALSE(dense.solve(L, s, 0.0, d1, y1));
  CHECK_FALSE(riccati.solve(L, s, 0.0, d2, y2));
  REQUIRE(dense.solve(L, s, 2e3, d1, y1));
  REQUIRE(riccati.solve(L, s, 2e3, d2, y2));
  CHECK((d1 - d2).norm() <= 1e-9 * (1 + d1.norm()));
  CHECK((y1 - y2).norm() <= 1e-9 * (1 + y1.norm()));
}

TEST_CASE("ipm: recorded problems of several categories are solved to the judge's tolerance") {
  auto corpus = io::load_corpus(kCorpus, 40);
  REQUIRE(corpus);
  // The first problem of every 40th-line subset that carries each of these labels.
  const std::vector<std::string> wanted = {"rapid_joint_n2", "rapid_joint_n5", "rapid_joint_n10",
                                           "reactive",       "best_response",  "seibr_round",
                                           "quadrotor",      "kidney",         "pack"};
  std::set<std::string> seen;
  IpmWorkspace ws;
  int solved = 0, regularised = 0;
  for (const auto& e : corpus->entries) {
    std::string label;
    for (const auto& l : wanted)
      if (e.has(l) && !seen.count(l)) label = l;
    if (label.empty()) continue;
    IpmStart start{e.start.x, e.start.z_l, e.start.z_u, e.start.lambda, e.has_duals, e.warm};
    IpmOptions opt;
    opt.max_iterations = e.max_iterations;
    const IpmResult r = ipm_solve(e.problem, start, opt, ws);
    if (r.status != IpmStatus::converged) continue;  // the pick is of problems it solves
    seen.insert(label);
    CAPTURE(e.id);
    const KktError k = kkt_error(e.problem, r.point);
    CHECK(k.value <= kJudgeTolerance);
    CHECK(r.iterations == static_cast<int>(r.trace.size()) - 1);
    for (const auto& it : r.trace) regularised += it.delta_w > 0;
    // The dense reference factorisation takes the same steps (to rounding).
    opt.linear_solver = IpmLinearSolver::dense;
    IpmWorkspace ws2;
    const IpmResult d = ipm_solve(e.problem, start, opt, ws2);
    CHECK(d.status == IpmStatus::converged);
    CHECK(d.iterations == r.iterations);
    double dx = 0;
    for (size_t i = 0; i < r.point.x.size(); ++i)
      dx = std::max(dx, std::abs(r.point.x[i] - d.point.x[i]));
    CHECK(dx <= 1e-7);
    ++solved;
  }
  CHECK(seen.size() == wanted.size());
  CHECK(solved == static_cast<int>(wanted.size()));
  MESSAGE("regularised iterations: " << regularised);
}

TEST_CASE("ipm: options are validated, a passed deadline stops with time_limit, bad starts error") {
  IpmOptions bad;
  bad.tol = 0;
  bad.kappa_mu = 1.5;
  bad.max_soc = -1;
  const auto errors = bad.validate();
  REQUIRE(errors.size() == 3);
  CHECK(errors[0].rfind("tol:", 0) == 0);
  CHECK(IpmOptions{}.validate().empty());

  auto corpus = io::load_corpus(kCorpus, 400);
  REQUIRE(corpus);
  REQUIRE(!corpus->entries.empty());
  const auto& e = corpus->entries.front();
  IpmStart start{e.start.x, e.start.z_l, e.start.z_u, e.start.lambda, e.has_duals, e.warm};
  IpmWorkspace ws;
  IpmOptions opt;
  opt.deadline = std::chrono::steady_clock::now() - std::chrono::seconds(1);
  const IpmResult r = ipm_solve(e.problem, start, opt, ws);
  // Iteration 0 is measured first: a start that already satisfies the test converges instead.
  CHECK((r.status == IpmStatus::time_limit || r.status == IpmStatus::converged));
  CHECK(r.iterations == 0);
  CHECK(r.point.x.size() == e.start.x.size());

  IpmStart short_start = start;
  short_start.x.pop_back();
  CHECK(ipm_solve(e.problem, short_start, IpmOptions{}, ws).status == IpmStatus::error);
  CHECK(ipm_solve(e.problem, start, bad, ws).status == IpmStatus::error);
  // The workspace is reusable after errors: the same solve as from a fresh one.
  IpmWorkspace fresh;
  const IpmResult a = ipm_solve(e.problem, start, IpmOptions{}, ws);
  const IpmResult b = ipm_solve(e.problem, start, IpmOptions{}, fresh);
  CHECK(a.status == b.status);
  CHECK(a.iterations == b.iterations);
  CHECK(a.point.x == b.point.x);
}

TEST_CASE(
    "ipm: the overlapping pack ends converged (or acceptable) or infeasible; far-from-feasible "
    "warm starts begin at a larger mu and need fewer iterations") {
  // hairpin_quadrotor_4_overlap: four quadrotors 0.2 m apart (docs/solver_judge.md). One of them
  // ends `acceptable` since the W^T W Riccati update (.../31/6/2/97: the line search fails at
  // E_0 ~ 5e-8, the objective's rounding). Before mu_min 2e-13 and the resolution-aware fraction to
  // the boundary, 10 of its solves stalled at E ~ 1e-7 (restoration_failed, iteration_limit);
  // before the infeasible warm start, 4 of its joint plans (N = 4) hit the cap of 60.
  auto corpus = io::load_corpus(kCorpus);
  REQUIRE(corpus);
  IpmWorkspace ws;
  IpmResult r;
  int problems = 0, converged = 0, raised = 0, joint = 0, joint_converged = 0;
  long with_rule = 0, without_rule = 0;
  for (const auto& e : corpus->entries) {
    if (e.id.rfind("hairpin_quadrotor_4_overlap/", 0) != 0) continue;
    ++problems;
    const IpmStart start{e.start.x, e.start.z_l, e.start.z_u, e.start.lambda, e.has_duals, e.warm};
    IpmOptions opt;
    opt.max_iterations = e.max_iterations;
    ipm_solve(e.problem, start, opt, ws, r);
    CHECK_MESSAGE((r.status == IpmStatus::converged || r.status == IpmStatus::acceptable ||
                   r.status == IpmStatus::infeasible),
                  e.id << ": " << to_string(r.status));
    if (r.status == IpmStatus::converged || r.status == IpmStatus::acceptable) {
      ++converged;
      CHECK_MESSAGE(kkt_error(e.problem, r.point).value <= kJudgeTolerance, e.id);
    }
    if (e.warm && r.trace.front().mu > opt.warm_mu_init) ++raised;
    if (!e.has("rapid_joint_n4")) continue;
    ++joint;
    joint_converged += r.status == IpmStatus::converged;
    with_rule += r.iterations;
    IpmOptions off = opt;
    off.warm_infeasible_scale = 0;
    ipm_solve(e.problem, start, off, ws, r);
    without_rule += r.iterations;
  }
  CHECK(problems == 269);
  CHECK(converged >= 258);
  CHECK(raised > 0);
  CHECK(joint == 40);
  CHECK(joint_converged == 40);
  CHECK(with_rule < without_rule);
  MESSAGE("overlap: " << converged << " of " << problems << " converged, " << raised
                      << " warm starts raised; N = 4 iterations " << with_rule << " (without "
                      << without_rule << ")");
}
