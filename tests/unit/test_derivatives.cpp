// One finite-difference checker over every differentiable component, listed by a factory:
// the agent models, the track's progress and margin functions, and assembled OCPs (RAPID's joint
// problem, reactive MPC's, a best response with obstacles and attraction, quadrotor and mixed
// fleets). Each component states its outputs, a dense Jacobian, the Hessian of a weighted sum of
// its outputs and their declared sparsity; the checker compares all of them with central
// differences and checks that every nonzero found lies inside the declared sparsity.
// Recorded problems from the judge's corpus join the list. Last, Ipopt's own second-order
// derivative test runs on a small assembled problem.
#include <doctest/doctest.h>

#include <unistd.h>
#include <IpIpoptApplication.hpp>

#include <cstdio>
#include <fstream>
#include <functional>
#include <memory>
#include <random>
#include <set>
#include <sstream>

#include "ocp_corpus.hpp"
#include "ocp_problem.hpp"
#include "ocp_tnlp.hpp"
#include "rapid/sim/builtin_tracks.hpp"
#include "rapid/solver/dynamics.hpp"
#include "support/scene.hpp"

using namespace rapid::solver;
using namespace rapid::sim;
using namespace rapid::solver::detail;
using Eigen::MatrixXd;
using Eigen::VectorXd;

namespace {

// A vector function y = F(z) with derivatives, as the checker sees it.
struct Component {
  std::string name;
  int n_in = 0, n_out = 0;
  VectorXd z0;  // where to check
  std::function<VectorXd(const VectorXd&)> value;
  std::function<MatrixXd(const VectorXd&)> jacobian;                  // n_out x n_in
  std::function<MatrixXd(const VectorXd&, const VectorXd&)> hessian;  // of w^T F, n_in x n_in
  std::set<std::pair<int, int>> jac_pattern;                          // declared (row, col)
  std::set<std::pair<int, int>> hess_pattern;  // declared, lower triangle (row >= col)
  double step = 1e-5;
  double tol = 1e-5;  // on |exact - fd| / max(1, |exact|)
};

using rapid::test::track_named;

Component dynamics_component(ModelKind kind, std::mt19937_64& rng) {
  auto model = make_dynamics(kind);
  const int nx = model->nx(), nu = model->nu();
  const double dt = 0.1;
  std::uniform_real_distribution<double> U(-2, 2);
  Component c;
  c.name = std::string("dynamics/") + to_string(kind);
  c.n_in = nx + nu;
  c.n_out = nx;
  c.z0 = VectorXd::NullaryExpr(c.n_in, [&] { return U(rng); });
  c.value = [=](const VectorXd& z) {
    VectorXd y(nx);
    model->step(z.data(), z.data() + nx, dt, y.data());
    return y;
  };
  c.jacobian = [=](const VectorXd& z) {
    std::vector<double> v(model->jacobian_pattern().size());
    model->jacobian(z.data(), z.data() + nx, dt, v.data());
    MatrixXd J = MatrixXd::Zero(nx, nx + nu);
    for (size_t e = 0; e < v.size(); ++e)
      J(model->jacobian_pattern()[e].first, model->jacobian_pattern()[e].second) += v[e];
    return J;
  };
  c.hessian = [=](const VectorXd& z, const VectorXd& w) {
    std::vector<double> v(model->hessian_pattern().size());
    model->hessian(z.data(), z.data() + nx, dt, w.data(), v.data());
    MatrixXd H = MatrixXd::Zero(nx + nu, nx + nu);
    for (size_t e = 0; e < v.size(); ++e) {
      auto [r, col] = model->hessian_pattern()[e];
      H(r, col) += v[e];
      if (r != col) H(col, r) += v[e];
    }
    return H;
  };
  for (auto p : model->jacobian_pattern()) c.jac_pattern.insert(p);
  for (auto p : model->hessian_pattern()) c.hess_pattern.insert(p);
  return c;
}

// [s(p), margin_left(p), margin_right(p)] of a track near a point on its asphalt.
Component track_component(const std::string& name, double s_at, double e_frac) {
  auto track = track_named(name);
  Component c;
  c.name = "track/" + name + "@" + std::to_string(s_at);
  c.n_in = 2;
  c.n_out = 3;
  const double e = e_frac * (e_frac > 0 ? track->width_left(s_at) : track->width_right(s_at));
  const Eigen::Vector2d p = track->position(s_at) + e * track->normal(s_at);
  c.z0 = p;
  auto F = [=](const VectorXd& z) { return track->project(z[0], z[1], s_at); };
  c.value = [=](const VectorXd& z) {
    const TrackFrame f = F(z);
    return VectorXd((VectorXd(3) << f.s, f.w_left - f.e, f.w_right + f.e).finished());
  };
  c.jacobian = [=](const VectorXd& z) {
    const TrackFrame f = F(z);
    MatrixXd J(3, 2);
    J.row(0) = f.ds_dp.transpose();
    J.row(1) = (f.dwl_ds * f.ds_dp - f.de_dp).transpose();
    J.row(2) = (f.dwr_ds * f.ds_dp + f.de_dp).transpose();
    return J;
  };
  c.hessian = [=](const VectorXd& z, const VectorXd& w) {
    const TrackFrame f = F(z);
    const Eigen::Matrix2d dsds = f.ds_dp * f.ds_dp.transpose();
    MatrixXd H = w[0] * f.d2s_dp2 + w[1] * (f.d2wl_ds2 * dsds + f.dwl_ds * f.d2s_dp2 - f.d2e_dp2) +
                 w[2] * (f.d2wr_ds2 * dsds + f.dwr_ds * f.d2s_dp2 + f.d2e_dp2);
    return H;
  };
  c.jac_pattern = {{0, 0}, {0, 1}, {1, 0}, {1, 1}, {2, 0}, {2, 1}};
  c.hess_pattern = {{0, 0}, {1, 0}, {1, 1}};
  c.step = 1e-5;
  c.tol = 2e-5;
  return c;
}

// An assembled OCP as a component: outputs [f, g_1..g_m], Hessian of sigma f + lambda^T g.
struct OcpHolder {
  std::shared_ptr<const Track> track;
  OcpProblem problem;
  Ipopt::SmartPtr<OcpTnlp> tnlp;
  std::vector<std::shared_ptr<const Dynamics>> models;
};

// `at`: where to check (a recorded start); default a cold guess. Either is perturbed.
Component ocp_component(const std::string& name, std::shared_ptr<OcpHolder> h, std::mt19937_64& rng,
                        const std::vector<double>* at = nullptr) {
  h->problem.track = h->track.get();
  h->tnlp = new OcpTnlp(h->problem);
  OcpSolution start;
  start.T = h->problem.T;
  for (const auto& a : h->problem.agents)
    start.agents.push_back(cold_guess(*h->track, a, h->problem.T, h->problem.dt));
  const int n = h->tnlp->num_variables(), m = h->tnlp->num_constraints();
  std::vector<double> x(n), zl(n), zu(n), lam(m);
  h->tnlp->pack(start, x.data(), zl.data(), zu.data(), lam.data());
  if (at != nullptr) x = *at;
  // Perturb the guess so that no term sits at a special point (dynamics residuals nonzero).
  std::normal_distribution<double> N(0, 0.02);
  for (double& v : x) v += N(rng);

  Component c;
  c.name = "ocp/" + name;
  c.n_in = n;
  c.n_out = 1 + m;
  c.z0 = Eigen::Map<VectorXd>(x.data(), n);
  c.value = [h, n, m](const VectorXd& z) {
    VectorXd y(1 + m);
    double f = 0;
    h->tnlp->eval_f(n, z.data(), true, f);
    y[0] = f;
    h->tnlp->eval_g(n, z.data(), true, m, y.data() + 1);
    return y;
  };
  Ipopt::Index nn, mm, nj, nh;
  Ipopt::TNLP::IndexStyleEnum style;
  h->tnlp->get_nlp_info(nn, mm, nj, nh, style);
  std::vector<int> jr(nj), jc(nj), hr(nh), hc(nh);
  h->tnlp->eval_jac_g(n, nullptr, false, m, nj, jr.data(), jc.data(), nullptr);
  h->tnlp->eval_h(n, nullptr, false, 1.0, m, nullptr, false, nh, hr.data(), hc.data(), nullptr);
  for (int e = 0; e < nj; ++e) c.jac_pattern.insert({jr[e] + 1, jc[e]});
  for (int j = 0; j < n; ++j) c.jac_pattern.insert({0, j});  // the gradient is dense
  for (int e = 0; e < nh; ++e) {
    CHECK_MESSAGE(hr[e] >= hc[e], "Hessian entry above the diagonal");
    c.hess_pattern.insert({hr[e], hc[e]});
  }
  c.jacobian = [h, n, m, nj, jr, jc](const VectorXd& z) {
    MatrixXd J = MatrixXd::Zero(1 + m, n);
    VectorXd g(n);
    h->tnlp->eval_grad_f(n, z.data(), true, g.data());
    J.row(0) = g.transpose();
    std::vector<double> v(nj);
    h->tnlp->eval_jac_g(n, z.data(), false, m, nj, nullptr, nullptr, v.data());
    for (int e = 0; e < nj; ++e) J(jr[e] + 1, jc[e]) += v[e];
    return J;
  };
  c.hessian = [h, n, m, nh, hr, hc](const VectorXd& z, const VectorXd& w) {
    std::vector<double> v(nh);
    h->tnlp->eval_h(n, z.data(), true, w[0], m, w.data() + 1, true, nh, nullptr, nullptr, v.data());
    MatrixXd H = MatrixXd::Zero(n, n);
    for (int e = 0; e < nh; ++e) {
      H(hr[e], hc[e]) += v[e];
      if (hr[e] != hc[e]) H(hc[e], hr[e]) += v[e];
    }
    return H;
  };
  c.step = 1e-5;
  c.tol = 5e-5;
  return c;
}

OcpAgent agent_on(const Track& track, int id, ModelKind kind, double s, double e, double v, int T) {
  static std::vector<std::shared_ptr<const Dynamics>> keep;
  auto model = make_dynamics(kind);
  keep.push_back(model);
  OcpAgent a;
  a.id = id;
  a.model = model.get();
  a.limits = default_limits(kind);
  const Eigen::Vector2d p = track.position(s) + e * track.normal(s);
  a.x0 = VectorXd::Zero(model->nx());
  a.x0[0] = p.x();
  a.x0[1] = p.y();
  if (kind == ModelKind::dubins) {
    a.x0[2] = v;
    a.x0[3] = track.heading(s);
  } else {
    a.x0[2] = 0.5;
    a.x0[5] = track.heading(s);
  }
  a.s_hint.assign(T + 1, s);
  for (int t = 0; t <= T; ++t) a.s_hint[t] = s + t * 0.1 * std::max(v, 1.0);
  return a;
}

std::shared_ptr<OcpHolder> joint_problem(const std::string& track_name,
                                         std::vector<ModelKind> kinds, double alpha) {
  auto h = std::make_shared<OcpHolder>();
  h->track = track_named(track_name);
  OcpProblem& p = h->problem;
  p.T = 5;
  p.dt = 0.1;
  const double s0 = h->track->start_s() + 1.0;
  for (size_t i = 0; i < kinds.size(); ++i) {
    p.agents.push_back(agent_on(*h->track, static_cast<int>(i), kinds[i], s0 - 0.8 * i,
                                (i % 2 ? -0.3 : 0.3), 2.0, p.T));
  }
  for (size_t a = 0; a < kinds.size(); ++a) {
    for (size_t b = a + 1; b < kinds.size(); ++b) {
      for (int t = 1; t < p.T; ++t) p.pair_costs.push_back({int(a), {false, int(b)}, t, alpha});
      for (int t = 1; t <= p.T; ++t) p.collisions.push_back({int(a), {false, int(b)}, t, 0.3});
    }
  }
  return h;
}

std::shared_ptr<OcpHolder> single_with_obstacles(double alpha, bool linear) {
  auto h = std::make_shared<OcpHolder>();
  h->track = track_named("hairpin");
  OcpProblem& p = h->problem;
  p.T = 5;
  p.dt = 0.1;
  const double s0 = h->track->start_s() + 2.0;
  p.agents.push_back(agent_on(*h->track, 0, ModelKind::dubins, s0, 0.2, 2.0, p.T));
  for (int j = 1; j <= 2; ++j) {
    OcpObstacle o;
    o.id = j;
    for (int t = 0; t <= p.T; ++t)
      o.p.push_back(h->track->position(s0 + 0.6 * j + 0.2 * t) +
                    (j == 1 ? -0.4 : 0.5) * h->track->normal(s0 + 0.6 * j));
    p.obstacles.push_back(o);
    for (int t = 2; t <= p.T; ++t) p.collisions.push_back({0, {true, j - 1}, t, 0.3});
    if (alpha > 0)
      for (int t = 1; t < p.T; ++t) p.pair_costs.push_back({0, {true, j - 1}, t, alpha});
  }
  if (linear) {
    for (int t = 2; t <= p.T; ++t) p.linear_costs.push_back({0, t, Eigen::Vector2d(0.3, -0.2)});
    for (int t = 2; t <= p.T; ++t) {
      OcpHalfPlane h;
      h.a = 0;
      h.t = t;
      h.other_id = 1;
      h.n = Eigen::Vector2d(0.6, -0.8);
      h.b = -5.0;
      h.soft = t == p.T;
      p.half_planes.push_back(h);
    }
  }
  return h;
}

void check_component(const Component& c, std::mt19937_64& rng) {
  INFO("component " << c.name);
  const VectorXd z = c.z0;
  const VectorXd y = c.value(z);
  REQUIRE(y.size() == c.n_out);
  CHECK(y.allFinite());
  const MatrixXd J = c.jacobian(z);
  MatrixXd Jfd(c.n_out, c.n_in);
  for (int j = 0; j < c.n_in; ++j) {
    VectorXd zp = z, zm = z;
    zp[j] += c.step;
    zm[j] -= c.step;
    Jfd.col(j) = (c.value(zp) - c.value(zm)) / (2 * c.step);
  }
  int jac_bad = 0, jac_outside = 0;
  for (int r = 0; r < c.n_out; ++r) {
    for (int j = 0; j < c.n_in; ++j) {
      const double err = std::abs(J(r, j) - Jfd(r, j)) / std::max(1.0, std::abs(J(r, j)));
      if (err > c.tol) {
        ++jac_bad;
        if (jac_bad <= 5)
          MESSAGE("jacobian (" << r << "," << j << ") exact " << J(r, j) << " fd " << Jfd(r, j));
      }
      if (std::abs(Jfd(r, j)) > 1e-7 && !c.jac_pattern.count({r, j})) ++jac_outside;
    }
  }
  CHECK(jac_bad == 0);
  CHECK(jac_outside == 0);

  std::normal_distribution<double> N(0, 1);
  const VectorXd w = VectorXd::NullaryExpr(c.n_out, [&] { return N(rng); });
  const MatrixXd H = c.hessian(z, w);
  MatrixXd Hfd(c.n_in, c.n_in);
  for (int j = 0; j < c.n_in; ++j) {
    VectorXd zp = z, zm = z;
    zp[j] += c.step;
    zm[j] -= c.step;
    Hfd.col(j) = (c.jacobian(zp).transpose() * w - c.jacobian(zm).transpose() * w) / (2 * c.step);
  }
  int hess_bad = 0, hess_outside = 0;
  for (int r = 0; r < c.n_in; ++r) {
    for (int j = 0; j <= r; ++j) {
      const double err = std::abs(H(r, j) - Hfd(r, j)) / std::max(1.0, std::abs(H(r, j)));
      if (err > c.tol) {
        ++hess_bad;
        if (hess_bad <= 5)
          MESSAGE("hessian (" << r << "," << j << ") exact " << H(r, j) << " fd " << Hfd(r, j));
      }
      if (std::abs(Hfd(r, j)) > 1e-6 && !c.hess_pattern.count({r, j})) ++hess_outside;
    }
  }
  CHECK(hess_bad == 0);
  CHECK(hess_outside == 0);
  CHECK(H.isApprox(H.transpose()));
}

// Problems the planners really built, from the judge's corpus (tests/corpus): one of each kind
// (SE-IBR's half-planes with the sensitivity term, a soft recovery, a certificate best response,
// a pack, a quadrotor reactive MPC, the kidney track), checked at their recorded starts.
void add_recorded(std::vector<Component>& list, std::mt19937_64& rng) {
  auto corpus = rapid::io::load_corpus(RAPID_CORPUS_DIR, 5);
  REQUIRE_MESSAGE(corpus.ok(), (corpus.ok() ? "" : corpus.error().message));
  for (const std::string label :
       {"seibr_round", "soft_recovery", "best_response", "pack", "quadrotor", "kidney"}) {
    const rapid::io::CorpusEntry* pick = nullptr;
    for (const auto& e : corpus->entries) {
      const bool has_rows = !e.problem.collisions.empty() || !e.problem.half_planes.empty();
      if (e.has(label) && has_rows && e.start.x.size() <= 160 &&
          (label != "seibr_round" || !e.problem.linear_costs.empty()) &&
          (label != "quadrotor" || e.has("reactive"))) {
        pick = &e;
        break;
      }
    }
    REQUIRE_MESSAGE(pick != nullptr, "no recorded " << label << " problem");
    auto h = std::make_shared<OcpHolder>();
    h->track = pick->track_owner;
    h->models = pick->model_owners;
    h->problem = pick->problem;
    list.push_back(ocp_component("recorded-" + label + "/" + pick->id, h, rng, &pick->start.x));
  }
}

// Every component of the library, in one list.
std::vector<Component> all_components(std::mt19937_64& rng) {
  std::vector<Component> list;
  list.push_back(dynamics_component(ModelKind::dubins, rng));
  list.push_back(dynamics_component(ModelKind::quadrotor, rng));
  for (const std::string name : {"oval", "hairpin", "narrow"}) {
    auto t = track_named(name);
    for (double f : {0.13, 0.37, 0.61, 0.89})
      list.push_back(track_component(name, t->start_s() + f * (t->finish_s() - t->start_s()),
                                     f > 0.5 ? -0.6 : 0.5));
  }
  list.push_back(
      ocp_component("rapid-joint-2-dubins",
                    joint_problem("hairpin", {ModelKind::dubins, ModelKind::dubins}, 0.1), rng));
  list.push_back(ocp_component(
      "rapid-joint-3-dubins-oval",
      joint_problem("oval", {ModelKind::dubins, ModelKind::dubins, ModelKind::dubins}, 0.2), rng));
  list.push_back(ocp_component(
      "rapid-joint-2-quadrotor",
      joint_problem("hairpin", {ModelKind::quadrotor, ModelKind::quadrotor}, 0.1), rng));
  list.push_back(
      ocp_component("rapid-joint-mixed",
                    joint_problem("narrow", {ModelKind::quadrotor, ModelKind::dubins}, 0.1), rng));
  {
    auto soft = joint_problem("hairpin", {ModelKind::dubins, ModelKind::dubins}, 0.1);
    for (auto& c : soft->problem.collisions) c.soft = true;
    for (auto& a : soft->problem.agents) a.soft_track = true;
    list.push_back(ocp_component("soft-rows-with-slacks", soft, rng));
  }
  list.push_back(ocp_component("reactive-obstacles", single_with_obstacles(0.0, false), rng));
  list.push_back(
      ocp_component("best-response-attraction", single_with_obstacles(0.15, false), rng));
  list.push_back(
      ocp_component("seibr-linear-term-and-half-planes", single_with_obstacles(0.0, true), rng));
  add_recorded(list, rng);
  return list;
}

}  // namespace

TEST_CASE("every component's derivatives match finite differences and its declared sparsity") {
  std::mt19937_64 rng(42);
  for (const Component& c : all_components(rng)) check_component(c, rng);
}

TEST_CASE("Ipopt's own second-order derivative test passes on an assembled joint problem") {
  auto h = joint_problem("hairpin", {ModelKind::dubins, ModelKind::dubins}, 0.1);
  h->problem.track = h->track.get();
  h->tnlp = new OcpTnlp(h->problem);
  OcpSolution start;
  start.T = h->problem.T;
  for (const auto& a : h->problem.agents)
    start.agents.push_back(cold_guess(*h->track, a, h->problem.T, h->problem.dt));
  h->tnlp->set_start(start);
  Ipopt::SmartPtr<Ipopt::IpoptApplication> app = IpoptApplicationFactory();
  const std::string out = "/tmp/rapid_derivative_test_" + std::to_string(::getpid()) + ".txt";
  app->Options()->SetStringValue("derivative_test", "second-order");
  app->Options()->SetNumericValue("derivative_test_perturbation", 1e-7);
  app->Options()->SetNumericValue("derivative_test_tol", 1e-4);
  app->Options()->SetIntegerValue("max_iter", 0);
  app->Options()->SetIntegerValue("print_level", 0);
  app->Options()->SetStringValue("sb", "yes");
  app->Options()->SetStringValue("output_file", out);
  app->Options()->SetIntegerValue("file_print_level", 4);
  REQUIRE(app->Initialize("") == Ipopt::Solve_Succeeded);
  app->OptimizeTNLP(Ipopt::SmartPtr<Ipopt::TNLP>(Ipopt::GetRawPtr(h->tnlp)));
  std::ifstream in(out);
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string text = ss.str();
  std::remove(out.c_str());
  REQUIRE(text.find("Starting derivative checker") != std::string::npos);
  const bool clean = text.find("No errors detected by derivative checker") != std::string::npos;
  CHECK_MESSAGE(clean, text.substr(0, 4000));
}
