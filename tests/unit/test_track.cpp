// Track geometry: arc length, projection against brute force, exact derivatives against central
// differences, seam unwrapping, curvature and overlap checks, validation errors.
#include <doctest/doctest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <new>
#include <numbers>
#include <random>

#include "rapid/sim/builtin_tracks.hpp"
#include "rapid/solver/track.hpp"
#include "spline.hpp"

using namespace rapid::solver;
using namespace rapid::sim;
using Eigen::Vector2d;

// Counts heap allocations so that project() can be checked to allocate nothing.
static std::atomic<long> g_allocations{0};
void* operator new(std::size_t n) {
  ++g_allocations;
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept {
  std::free(p);
}
void operator delete(void* p, std::size_t) noexcept {
  std::free(p);
}

namespace {

Track builtin(const std::string& name) {
  auto t = builtin_track(name);
  REQUIRE_MESSAGE(t.ok(), (t.ok() ? std::string() : t.error().message));
  return std::move(t).value();
}

// A random point on the asphalt (or up to `extra` metres beyond the edges) near arc length s.
Vector2d point_near(const Track& t, double s, double u) {
  const double e = u > 0 ? u * t.width_left(s) : u * t.width_right(s);
  return t.position(s) + e * t.normal(s);
}

// Brute force: the closest of dense samples every 1 mm over the whole centerline.
double brute_force_s(const Track& t, const Vector2d& p) {
  double best = 0, best_d = 1e300;
  const int n = static_cast<int>(t.length() / 1e-3);
  for (int i = 0; i <= n; ++i) {
    const double s = t.length() * i / n;
    const double d = (t.position(s) - p).squaredNorm();
    if (d < best_d) {
      best_d = d;
      best = s;
    }
  }
  return best;
}

// Polyline of straights and arcs, one point every 0.25 m, for synthetic tracks.
struct Path {
  std::vector<TrackPoint> pts;
  double x = 0, y = 0, th = 0, w = 1.0;
  Path(double w_) : w(w_) { pts.push_back({x, y, w, w}); }
  void straight(double len) {
    const int n = static_cast<int>(std::round(len / 0.25));
    for (int i = 0; i < n; ++i) {
      x += len / n * std::cos(th);
      y += len / n * std::sin(th);
      pts.push_back({x, y, w, w});
    }
  }
  void arc(double r, double deg) {
    const double a = deg * std::numbers::pi / 180, sg = a > 0 ? 1 : -1;
    const double cx = x - sg * r * std::sin(th), cy = y + sg * r * std::cos(th), th0 = th;
    const int n = std::max(2, static_cast<int>(std::round(r * std::abs(a) / 0.25)));
    for (int i = 1; i <= n; ++i) {
      th = th0 + a * i / n;
      x = cx + sg * r * std::sin(th);
      y = cy - sg * r * std::cos(th);
      pts.push_back({x, y, w, w});
    }
  }
};

}  // namespace

TEST_CASE("built-in tracks build, pass their curvature check and have sensible sizes") {
  const auto names = builtin_track_names();
  REQUIRE(names.size() == 5);
  for (const auto& name : names) {
    CAPTURE(name);
    const Track t = builtin(name);
    CHECK(t.name() == name);
    CHECK(t.curvature_issues(0.15).empty());
    // Margin: the tightest corner clears inner half-width + 0.15 m by at least 0.5 m.
    CHECK(t.curvature_issues(0.65).empty());
  }
  const Track oval = builtin("oval");
  CHECK(oval.closed());
  CHECK(oval.length() == doctest::Approx(30 + 10 * std::numbers::pi).epsilon(1e-4));
  CHECK(oval.start_s() == 0);
  CHECK(oval.finish_s() == doctest::Approx(oval.length()));
  CHECK(std::abs(oval.curvature(0.0)) < 1e-3);  // start on a straight
  for (const char* name : {"hairpin", "narrow"}) {
    const Track t = builtin(name);
    CHECK(!t.closed());
    CHECK(t.length() > 20);
    CHECK(t.length() < 40);
    CHECK(t.start_s() == kDefaultOpenStartOffset);
    CHECK(t.finish_s() == doctest::Approx(t.length()));
    CHECK(t.min_radius_of_curvature() > 1.5);
    CHECK(t.min_radius_of_curvature() < 2.5);  // the hairpin is the sharp first corner
  }
  CHECK(builtin("narrow").width_left(10) == doctest::Approx(0.75));
  // The lab tracks fit a motion-capture room: outer edges within 6 x 4 m around the origin.
  for (const char* name : {"lab", "lab_narrow"}) {
    CAPTURE(name);
    const Track t = builtin(name);
    CHECK(t.closed());
    CHECK(t.length() == doctest::Approx(4 + 2 * std::numbers::pi * 1.4).epsilon(1e-4));
    double x_lo = 1e9, x_hi = -1e9, y_lo = 1e9, y_hi = -1e9;
    for (int i = 0; i < 2000; ++i) {
      const double s = t.length() * i / 2000;
      for (double side : {-1.0, 1.0}) {
        const double w = side > 0 ? t.width_left(s) : t.width_right(s);
        const Eigen::Vector2d p = t.position(s) + side * w * t.normal(s);
        x_lo = std::min(x_lo, p.x());
        x_hi = std::max(x_hi, p.x());
        y_lo = std::min(y_lo, p.y());
        y_hi = std::max(y_hi, p.y());
      }
    }
    // (the quintic through the points overshoots the arcs by ~2 mm)
    CHECK(x_hi - x_lo <= 6.0 + 0.01);
    CHECK(y_hi - y_lo <= 4.0 + 0.01);
    CHECK(x_hi - x_lo > 5.5);
    CHECK(std::abs(x_hi + x_lo) < 1e-3);
    CHECK(std::abs(y_hi + y_lo) < 1e-3);
    CHECK(std::abs(t.curvature(0.0)) < 0.01);  // the start line on the (short) straight
  }
  CHECK(builtin("lab").width_left(1) == doctest::Approx(0.6));
  CHECK(builtin("lab_narrow").width_left(1) == doctest::Approx(0.45));
  auto bad = builtin_track("nope");
  REQUIRE(!bad.ok());
  CHECK(bad.error().field == "track");
  CHECK(bad.error().message.find("oval") != std::string::npos);
}

TEST_CASE("arc length: |c'(s)| is 1 to within 1e-5") {
  for (const auto& name : builtin_track_names()) {
    CAPTURE(name);
    const Track t = builtin(name);
    double worst = 0;
    for (int i = 1; i < 20000; ++i) {
      const double s = t.length() * i / 20000, d = 1e-5;
      const double speed = (t.position(s + d) - t.position(s - d)).norm() / (2 * d);
      worst = std::max(worst, std::abs(speed - 1));
    }
    MESSAGE(name << ": max | |c'| - 1 | = " << worst);
    CHECK(worst < 1e-5);
    CHECK(t.tangent(1.0).norm() == doctest::Approx(1.0));
    CHECK(t.tangent(1.0).dot(t.normal(1.0)) == doctest::Approx(0.0));
  }
}

TEST_CASE("project and locate agree with brute force on every built-in track") {
  std::mt19937 rng(42);
  std::uniform_real_distribution<double> uni(0, 1);
  for (const auto& name : builtin_track_names()) {
    CAPTURE(name);
    const Track t = builtin(name);
    for (int i = 0; i < 60; ++i) {
      const double s_true = t.length() * uni(rng);
      const Vector2d p = point_near(t, s_true, 2 * uni(rng) - 1);
      const double bf = brute_force_s(t, p);
      const double hint = s_true + 2 * uni(rng) - 1;
      CAPTURE(s_true);
      const TrackFrame f = t.project(p.x(), p.y(), hint);
      CHECK(f.converged);
      double ds = f.s - bf;
      if (t.closed()) ds -= t.length() * std::round(ds / t.length());
      CHECK(std::abs(ds) < 1e-3);  // brute force resolves 1 mm
      const double e_bf = (p - t.position(bf)).dot(t.normal(bf));
      CHECK(f.e == doctest::Approx(e_bf).epsilon(1e-6).scale(1.0));
      // Exact orthogonality at the returned s.
      CHECK(std::abs((p - t.position(f.s)).dot(t.tangent(f.s))) < 1e-9);
      const TrackFrame g = t.locate(p.x(), p.y());
      CHECK(g.converged);
      CHECK(std::abs(t.wrap(g.s) - t.wrap(f.s)) < 1e-8);
      if (t.closed()) CHECK((g.s >= 0 && g.s < t.length()));
    }
  }
}

TEST_CASE("exact derivatives of s, e and the widths match central differences") {
  // Central differences with step 1e-5 m carry ~1e-10 truncation and ~1e-11 rounding error, so
  // we ask for 1e-6 absolute + 1e-5 relative on gradients and 1e-5 + 1e-4 relative on Hessians
  // (differences of gradients).
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> uni(0, 1);
  const double h = 1e-5;
  for (const auto& name : builtin_track_names()) {
    CAPTURE(name);
    const Track t = builtin(name);
    for (int i = 0; i < 100; ++i) {
      const double s0 = t.length() * uni(rng);
      const Vector2d p = point_near(t, s0, 2.2 * uni(rng) - 1.1);
      const TrackFrame f = t.project(p.x(), p.y(), s0);
      REQUIRE(f.converged);
      for (int j = 0; j < 2; ++j) {
        Vector2d dp = Vector2d::Zero();
        dp[j] = h;
        const TrackFrame fp = t.project(p.x() + dp.x(), p.y() + dp.y(), s0);
        const TrackFrame fm = t.project(p.x() - dp.x(), p.y() - dp.y(), s0);
        const double ds = (fp.s - fm.s) / (2 * h), de = (fp.e - fm.e) / (2 * h);
        CHECK(std::abs(ds - f.ds_dp[j]) < 1e-6 + 1e-5 * std::abs(ds));
        CHECK(std::abs(de - f.de_dp[j]) < 1e-6 + 1e-5 * std::abs(de));
        for (int k = 0; k < 2; ++k) {
          const double d2s = (fp.ds_dp[k] - fm.ds_dp[k]) / (2 * h);
          const double d2e = (fp.de_dp[k] - fm.de_dp[k]) / (2 * h);
          CHECK(std::abs(d2s - f.d2s_dp2(k, j)) < 1e-5 + 1e-4 * std::abs(d2s));
          CHECK(std::abs(d2e - f.d2e_dp2(k, j)) < 1e-5 + 1e-4 * std::abs(d2e));
        }
      }
      CHECK(f.d2s_dp2(0, 1) == doctest::Approx(f.d2s_dp2(1, 0)));
      const double s = f.s;
      CHECK(f.w_left == doctest::Approx(t.width_left(s)));
      CHECK(f.w_right == doctest::Approx(t.width_right(s)));
      const double sh = 1e-4;
      const double dwl = (t.width_left(s + sh) - t.width_left(s - sh)) / (2 * sh);
      const double dwr = (t.width_right(s + sh) - t.width_right(s - sh)) / (2 * sh);
      CHECK(std::abs(dwl - f.dwl_ds) < 1e-6);
      CHECK(std::abs(dwr - f.dwr_ds) < 1e-6);
      const TrackFrame fs = t.project(t.position(s + sh).x(), t.position(s + sh).y(), s);
      const TrackFrame fs2 = t.project(t.position(s - sh).x(), t.position(s - sh).y(), s);
      CHECK(std::abs((fs.dwl_ds - fs2.dwl_ds) / (2 * sh) - f.d2wl_ds2) < 1e-4);
      CHECK(std::abs((fs.dwr_ds - fs2.dwr_ds) / (2 * sh) - f.d2wr_ds2) < 1e-4);
    }
  }
}

TEST_CASE("width derivatives are non-trivial on a track with varying widths") {
  Path path(1.0);
  path.straight(6);
  path.arc(4, 90);
  path.straight(6);
  for (size_t i = 0; i < path.pts.size(); ++i) {
    path.pts[i].w_left = 1.0 + 0.3 * std::sin(0.2 * i);
    path.pts[i].w_right = 1.2 + 0.2 * std::cos(0.15 * i);
  }
  TrackSpec spec;
  spec.points = path.pts;
  auto t = Track::build(spec);
  REQUIRE(t.ok());
  for (double s : {1.0, 4.3, 7.7, 12.0, 15.5}) {
    const Vector2d p = t->position(s) + 0.3 * t->normal(s);
    const TrackFrame f = t->project(p.x(), p.y(), s);
    const double sh = 1e-4;
    auto frame_at = [&](double ss) {
      const Vector2d q = t->position(ss) + 0.3 * t->normal(ss);
      return t->project(q.x(), q.y(), ss);
    };
    const TrackFrame a = frame_at(f.s + sh), b = frame_at(f.s - sh);
    CHECK(std::abs(f.dwl_ds) > 1e-3);
    CHECK(f.dwl_ds == doctest::Approx((a.w_left - b.w_left) / (2 * sh)).epsilon(1e-5));
    CHECK(f.dwr_ds == doctest::Approx((a.w_right - b.w_right) / (2 * sh)).epsilon(1e-5));
    CHECK(f.d2wl_ds2 == doctest::Approx((a.dwl_ds - b.dwl_ds) / (2 * sh)).epsilon(1e-4));
    CHECK(f.d2wr_ds2 == doctest::Approx((a.dwr_ds - b.dwr_ds) / (2 * sh)).epsilon(1e-4));
  }
}

TEST_CASE("closed track seam: progress is unwrapped relative to the hint") {
  const Track t = builtin("oval");
  const double len = t.length();
  for (double hint : {2 * len - 0.5, 2 * len, 2 * len + 0.5, 2 * len + 1.0}) {
    CAPTURE(hint);
    for (double off : {-0.4, -0.1, 0.1, 0.4}) {
      const Vector2d p = t.position(off) + 0.5 * t.normal(off);
      const TrackFrame f = t.project(p.x(), p.y(), hint);
      CHECK(f.converged);
      CHECK(f.s == doctest::Approx(2 * len + off).epsilon(1e-10));
      CHECK(t.lap_of(f.s) == (off < 0 ? 1 : 2));
      CHECK(t.wrap(f.s) == doctest::Approx(off < 0 ? len + off : off));
    }
  }
  // Behind the seam before the first lap.
  const Vector2d p = t.position(-0.3);
  CHECK(t.project(p.x(), p.y(), 0.0).s == doctest::Approx(-0.3));
  CHECK(t.lap_of(-0.3) == -1);
  CHECK(t.wrap(-0.3) == doctest::Approx(len - 0.3));
  CHECK(t.position(len + 2.0).isApprox(t.position(2.0), 1e-12));
  // Derivatives are continuous across the seam.
  const Vector2d a = t.position(-1e-7), b = t.position(1e-7);
  const TrackFrame fa = t.project(a.x(), a.y(), 0), fb = t.project(b.x(), b.y(), 0);
  CHECK((fa.d2s_dp2 - fb.d2s_dp2).norm() < 1e-5);
}

TEST_CASE("open track: projection beyond the ends follows the straight extension") {
  const Track t = builtin("hairpin");
  CHECK(t.wrap(50.0) == 50.0);
  CHECK(t.lap_of(50.0) == 0);
  const Vector2d behind = t.position(0) - 1.0 * t.tangent(0) + 0.2 * t.normal(0);
  const TrackFrame f = t.project(behind.x(), behind.y(), 0.5);
  CHECK(f.converged);
  CHECK(f.s == doctest::Approx(-1.0));
  CHECK(f.e == doctest::Approx(0.2));
  CHECK(f.w_left == doctest::Approx(t.width_left(0)));
}

TEST_CASE("project allocates nothing") {
  const Track t = builtin("hairpin");
  const Vector2d p = t.position(12.0) + 0.3 * t.normal(12.0);
  const long before = g_allocations.load();
  double sum = 0;
  for (int i = 0; i < 1000; ++i) sum += t.project(p.x(), p.y(), 11.0 + 0.001 * i).s;
  ProjectionMemo memo;
  for (int i = 0; i < 1000; ++i) sum += t.project(p.x() + 1e-4 * i, p.y(), 11.0, memo).s;
  CHECK(g_allocations.load() == before);
  CHECK(sum > 0);
}

namespace {
bool same_bits(const TrackFrame& a, const TrackFrame& b) {
  auto eq = [](double x, double y) { return std::memcmp(&x, &y, sizeof x) == 0; };
  bool same = eq(a.s, b.s) && eq(a.e, b.e) && eq(a.w_left, b.w_left) && eq(a.w_right, b.w_right) &&
              eq(a.dwl_ds, b.dwl_ds) && eq(a.d2wl_ds2, b.d2wl_ds2) && eq(a.dwr_ds, b.dwr_ds) &&
              eq(a.d2wr_ds2, b.d2wr_ds2) && a.converged == b.converged;
  for (int i = 0; i < 2; ++i) {
    same = same && eq(a.ds_dp[i], b.ds_dp[i]) && eq(a.de_dp[i], b.de_dp[i]);
    for (int j = 0; j < 2; ++j)
      same = same && eq(a.d2s_dp2(i, j), b.d2s_dp2(i, j)) && eq(a.d2e_dp2(i, j), b.d2e_dp2(i, j));
  }
  return same;
}
}  // namespace

TEST_CASE("a projection memo changes no bit of project() and skips scans near its point") {
  // Random walks of points with a fixed hint, as the OCP's callbacks see them across trial
  // points: steps from 1e-6 m to 1 m, on and off the track, through the window's edge.
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> uni(0, 1);
  long calls = 0, reused = 0;
  for (const auto& name : builtin_track_names()) {
    CAPTURE(name);
    const Track t = builtin(name);
    for (int walk = 0; walk < 40; ++walk) {
      const double s0 = t.length() * uni(rng);
      const double hint = s0 + 2 * uni(rng) - 1;
      Vector2d p = point_near(t, s0, 2 * uni(rng) - 1);
      ProjectionMemo memo;
      for (int i = 0; i < 50; ++i) {
        const double scale = std::pow(10.0, -6.0 * uni(rng));
        const double angle = 2 * std::numbers::pi * uni(rng);
        p += scale * Vector2d(std::cos(angle), std::sin(angle));
        const ProjectionMemo before = memo;
        const TrackFrame with = t.project(p.x(), p.y(), hint, memo);
        const TrackFrame without = t.project(p.x(), p.y(), hint);
        CAPTURE(i);
        CHECK(same_bits(with, without));
        ++calls;
        // A reused scan leaves the memo as it was (a new scan moves its point).
        if (before.reach > 0 && memo.x == before.x && memo.y == before.y) ++reused;
      }
    }
  }
  MESSAGE(reused << " of " << calls << " projections reused a scan");
  CHECK(reused > calls / 4);  // the memo is exercised, not only bypassed
  // A changed hint scans again even at the same point.
  const Track t = builtin("hairpin");
  const Vector2d p = t.position(12.0) + 0.3 * t.normal(12.0);
  ProjectionMemo memo;
  t.project(p.x(), p.y(), 11.0, memo);
  REQUIRE(memo.reach > 0);
  CHECK(same_bits(t.project(p.x(), p.y(), 12.5, memo), t.project(p.x(), p.y(), 12.5)));
  CHECK(memo.s_hint == 12.5);
}

TEST_CASE("a point far from the hint's window is not reported as converged") {
  const Track t = builtin("oval");
  const Vector2d far = t.position(30.0);
  CHECK(!t.project(far.x(), far.y(), 0.0).converged);
  CHECK(!t.project(NAN, 0.0, 0.0).converged);
}

TEST_CASE("curvature check flags a too-tight corner and says where") {
  Path path(1.0);
  path.straight(5);
  path.arc(1.0, 90);  // radius 1 m < 1 m half-width + 0.15 m agent
  path.straight(5);
  TrackSpec spec;
  spec.name = "tight";
  spec.points = path.pts;
  auto t = Track::build(spec);
  REQUIRE(t.ok());
  const auto issues = t->curvature_issues(0.15);
  REQUIRE(issues.size() == 1);
  CHECK(issues[0].s > 5.0);
  CHECK(issues[0].s < 5.0 + std::numbers::pi / 2);
  CHECK(issues[0].radius < 1.15);
  CHECK(issues[0].required == doctest::Approx(1.15).epsilon(1e-3));
  CHECK(t->min_radius_of_curvature() < 1.15);
  CHECK(t->curvature(6.0) > 0);  // a left turn
}

TEST_CASE("self-overlap is rejected with its place") {
  Path path(1.0);
  path.straight(10);
  path.arc(3, 270);  // comes back across the first straight
  path.straight(8);
  TrackSpec spec;
  spec.points = path.pts;
  auto t = Track::build(spec);
  REQUIRE(!t.ok());
  CHECK(t.error().code == ErrorCode::invalid_track);
  CHECK(t.error().message.find("overlaps itself") != std::string::npos);
  CHECK(t.error().message.find("point") != std::string::npos);
}

TEST_CASE("build() validates the spec with clear messages") {
  auto expect_error = [](TrackSpec spec, const std::string& text) {
    auto t = Track::build(std::move(spec));
    REQUIRE(!t.ok());
    CHECK(t.error().code == ErrorCode::invalid_track);
    CHECK_MESSAGE(t.error().message.find(text) != std::string::npos, t.error().message);
  };
  Path path(1.0);
  path.straight(10);
  TrackSpec good;
  good.points = path.pts;
  REQUIRE(Track::build(good).ok());

  TrackSpec few = good;
  few.points.resize(3);
  expect_error(few, "at least 4 points");
  TrackSpec neg = good;
  neg.points[5].w_left = -1;
  expect_error(neg, "point 5");
  TrackSpec nan = good;
  nan.points[2].x = NAN;
  expect_error(nan, "point 2: non-finite");
  TrackSpec dup = good;
  dup.points[4] = dup.points[3];
  expect_error(dup, "points 3 and 4 coincide");
  TrackSpec order = good;
  order.start_s = 8;
  order.finish_s = 6;
  expect_error(order, "start_s < finish_s");
  TrackSpec laps = good;
  laps.laps = 0;
  expect_error(laps, "laps");
  TrackSpec closed = builtin_track_spec("oval");
  closed.points.push_back(closed.points.front());
  expect_error(closed, "repeats the first");
  TrackSpec fin = builtin_track_spec("oval");
  fin.finish_s = 10;
  expect_error(fin, "finish_s is for open tracks");
  TrackSpec st = builtin_track_spec("oval");
  st.start_s = 100;
  expect_error(st, "start_s");
}

TEST_CASE("sample and bounds") {
  const Track t = builtin("oval");
  const auto pts = t.sample(1.0);
  CHECK(pts.size() == static_cast<size_t>(std::ceil(t.length())));
  const BoundingBox b = t.bounds();
  CHECK(b.x_min == doctest::Approx(-5 - 1.25).epsilon(1e-3));
  CHECK(b.x_max == doctest::Approx(20 + 1.25).epsilon(1e-3));
  CHECK(b.y_min == doctest::Approx(-1.25).epsilon(1e-3));
  CHECK(b.y_max == doctest::Approx(11.25).epsilon(1e-3));
  const Track h = builtin("hairpin");
  const auto hp = h.sample(0.5);
  CHECK(hp.front().x == doctest::Approx(0.0));
  CHECK(Vector2d(hp.back().x, hp.back().y).isApprox(h.position(h.length()), 1e-12));
}

TEST_CASE("spline helper: interpolates and is C^4 across a periodic seam") {
  using rapid::solver::detail::Spline;
  std::vector<double> knots;
  Eigen::MatrixXd v(10, 1);
  for (int i = 0; i <= 10; ++i) knots.push_back(0.3 * i);
  for (int i = 0; i < 10; ++i) v(i, 0) = std::sin(2 * std::numbers::pi * i / 10.0);
  const Spline sp = Spline::fit(knots, v, 5, true);
  REQUIRE(sp.segments() == 10);
  double a[6], b[6];
  for (int i = 0; i < 10; ++i) {
    sp.eval(knots[i], 0, a);
    CHECK(a[0] == doctest::Approx(v(i, 0)).scale(1));
  }
  sp.eval(3.0 - 1e-12, 4, a);
  sp.eval(1e-12, 4, b);
  for (int d = 0; d <= 4; ++d) CHECK(a[d] == doctest::Approx(b[d]).epsilon(1e-6).scale(1));
  Eigen::MatrixXd w(11, 1);
  for (int i = 0; i <= 10; ++i) w(i, 0) = 2.0 + 0.5 * i;  // a line is reproduced exactly
  const Spline line = Spline::fit(knots, w, 3, false);
  line.eval(1.05, 2, a);
  CHECK(a[0] == doctest::Approx(2.0 + 0.5 * 1.05 / 0.3));
  CHECK(a[2] == doctest::Approx(0.0).scale(1));
  CHECK(Spline::fit({0.0, 1.0, 1.0}, Eigen::MatrixXd::Zero(3, 1), 3, false).segments() == 0);
}

TEST_CASE("spline helper: the banded fit on uniform knots is the general fit, C^(d-1), ends held") {
  // Uniform knots with 16 segments or more take the banded B-spline path; knots off uniform by
  // 1e-9 relative take the general sparse LU. Both solve the same conditions.
  using rapid::solver::detail::Spline;
  const int m = 40;
  for (int degree : {3, 5}) {
    for (bool periodic : {true, false}) {
      CAPTURE(degree);
      CAPTURE(periodic);
      std::vector<double> knots, bent;
      for (int i = 0; i <= m; ++i) {
        knots.push_back(0.25 * i);
        bent.push_back(0.25 * i * (1 + (i % 2 ? 3e-9 : 0.0)));
      }
      Eigen::MatrixXd v(periodic ? m : m + 1, 2);
      for (int i = 0; i < v.rows(); ++i) {
        const double t = 2 * std::numbers::pi * i / m;
        v(i, 0) = std::cos(t) + 0.3 * std::sin(3 * t);
        v(i, 1) = i % 7 == 0 ? 1.0 : 0.0;  // kinks: every continuity condition matters
      }
      const Spline a = Spline::fit(knots, v, degree, periodic);
      const Spline b = Spline::fit(bent, v, degree, periodic);
      REQUIRE(a.segments() == m);
      REQUIRE(b.segments() == m);
      double ea[12], eb[12], lo[12], hi[12];
      double worst = 0;
      for (double t = 0; t <= knots.back(); t += 0.0371) {
        a.eval(t, 0, ea);
        b.eval(t, 0, eb);
        worst = std::max({worst, std::abs(ea[0] - eb[0]), std::abs(ea[1] - eb[1])});
      }
      CHECK(worst < 1e-6);
      for (int i = 0; i < v.rows(); ++i) {
        a.eval(knots[i], 0, ea);
        CHECK(ea[0] == doctest::Approx(v(i, 0)).scale(1).epsilon(1e-12));
        CHECK(ea[1] == doctest::Approx(v(i, 1)).scale(1).epsilon(1e-12));
      }
      // Continuity of the derivatives 0..d-1 at interior knots (and the seam).
      for (int i = 1; i <= m; ++i) {
        if (i == m && !periodic) break;
        a.eval(knots[i] - 1e-9, degree - 1, lo);
        a.eval(i == m ? 1e-9 : knots[i] + 1e-9, degree - 1, hi);
        for (int d = 0; d < 2 * degree; ++d)
          CHECK(lo[d] == doctest::Approx(hi[d]).epsilon(1e-5).scale(10));
      }
      if (!periodic) {  // derivatives 2..(d+1)/2 vanish at both ends
        for (double t : {0.0, knots.back()}) {
          a.eval(t, (degree + 1) / 2, ea);
          for (int d = 2; d <= (degree + 1) / 2; ++d) {
            CHECK(std::abs(ea[2 * d]) < 1e-9);
            CHECK(std::abs(ea[2 * d + 1]) < 1e-9);
          }
        }
      }
    }
  }
}
