// Track geometry: a C^4 quintic centerline reparametrised by arc length, cubic widths, and the
// exact projection used by the OCP. See docs/tracks.md for the construction and its accuracy.
#include "rapid/solver/track.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "spline.hpp"

namespace rapid::solver {
namespace {

using Eigen::Matrix2d;
using Eigen::Vector2d;

// Knot spacing of the arc-length spline [m]: a tenth of the input's typical (median) point
// spacing, within [kMinKnotSpacing, kMaxKnotSpacing]. Tracks with points every 1 m or closer (the
// built-ins, the test tracks, F1TENTH's 0.4 m) get 0.1 m knots as before; TUM's full-size circuits
// (points every ~5 m, radii above 15 m) 0.5 m, which keeps their build cheap (a 7 km track: 14.5k
// segments instead of 40k; build time and memory are linear in the segments, docs/tracks.md).
constexpr double kMinKnotSpacing = 0.1;
constexpr double kMaxKnotSpacing = 0.5;
constexpr double kKnotsPerInputSpacing = 10.0;
constexpr int kMaxSegments = 40000;        // the knot spacing grows beyond this (tracks > 20 km)
constexpr int kArcLengthPasses = 2;        // reparametrisation passes, see build()
constexpr double kProjectWindow = 3.0;     // half-width of project()'s search window [m]
constexpr double kProjectScanStep = 0.25;  // distance between the window's samples [m]
constexpr int kProjectSlides = 3;          // window moves when the minimum is at its edge

// 8-point Gauss-Legendre on [-1, 1].
constexpr double kGaussX[8] = {-0.9602898564975363, -0.7966664774136267, -0.5255324099163290,
                               -0.1834346424956498, 0.1834346424956498,  0.5255324099163290,
                               0.7966664774136267,  0.9602898564975363};
constexpr double kGaussW[8] = {0.1012285362903763, 0.2223810344533745, 0.3137066458778873,
                               0.3626837833783620, 0.3626837833783620, 0.3137066458778873,
                               0.2223810344533745, 0.1012285362903763};

std::string fmt(double v) {
  std::ostringstream os;
  os.precision(6);
  os << v;
  return os.str();
}

Error track_error(std::string msg, std::string field = "track") {
  return make_error(ErrorCode::invalid_track, std::move(msg), std::move(field));
}

double cross(const Vector2d& a, const Vector2d& b) {
  return a.x() * b.y() - a.y() * b.x();
}

// Arc length of a 2-D spline between parameters a and b (b > a), Gauss-Legendre.
double arc_length(const detail::Spline& sp, double a, double b) {
  double sum = 0;
  const double half = 0.5 * (b - a), mid = 0.5 * (a + b);
  double buf[4];
  for (int i = 0; i < 8; ++i) {
    sp.eval(mid + half * kGaussX[i], 1, buf);
    sum += kGaussW[i] * std::hypot(buf[2], buf[3]);
  }
  return sum * half;
}

}  // namespace

struct Track::Impl {
  TrackSpec spec;
  bool closed = false;
  double length = 0, start = 0, finish = 0;
  int laps = 1;
  double h = 0;  // knot spacing of `center` [m]
  int n_seg = 0;
  detail::Spline center;        // quintic, 2-D, uniform knots at arc length 0, h, ..., length
  detail::Spline wl, wr;        // cubic, 1-D, same knots
  std::vector<double> input_s;  // arc length of every input point (for error messages)
  double min_radius = std::numeric_limits<double>::infinity();
  BoundingBox box;

  // c and its derivatives 0..nd (nd <= 3) at an unwrapped s. Open tracks continue as straight
  // lines beyond their ends (the spline has c'' = c''' = 0 there, so this stays C^3).
  void geo(double s, int nd, Vector2d* out) const {
    double buf[8];
    if (!closed && (s < 0 || s > length)) {
      const double se = s < 0 ? 0.0 : length;
      center.eval(se, 1, buf);
      out[0] = Vector2d(buf[0], buf[1]) + (s - se) * Vector2d(buf[2], buf[3]);
      if (nd >= 1) out[1] = Vector2d(buf[2], buf[3]);
      for (int d = 2; d <= nd; ++d) out[d].setZero();
      return;
    }
    center.eval(s, nd, buf);
    for (int d = 0; d <= nd; ++d) out[d] = Vector2d(buf[2 * d], buf[2 * d + 1]);
  }

  // Width and its first two derivatives; open tracks hold the end widths beyond the ends.
  void width(const detail::Spline& w, double s, double* out) const {
    if (!closed && (s < 0 || s > length)) {
      w.eval(s < 0 ? 0.0 : length, 0, out);
      out[1] = out[2] = 0;
      return;
    }
    w.eval(s, 2, out);
  }

  double wrap(double s) const {
    if (!closed) return s;
    double w = s - length * std::floor(s / length);
    return w >= length ? 0.0 : w;
  }

  double dist2(const Vector2d& p, double s) const {
    Vector2d c;
    geo(s, 0, &c);
    return (c - p).squaredNorm();
  }

  // Newton on g(s) = (c(s) - p) . c'(s), safeguarded by bisection inside [lo, hi] when g changes
  // sign there. Returns false if it did not converge.
  bool refine(const Vector2d& p, double s0, double lo, double hi, double& s_out) const {
    auto g_of = [&](double s, double* gp) {
      Vector2d c[3];
      geo(s, gp ? 2 : 1, c);  // each order is evaluated on its own: c, c' the same bits
      const Vector2d r = c[0] - p;
      if (gp) *gp = c[1].squaredNorm() + r.dot(c[2]);
      return r.dot(c[1]);
    };
    const bool bracket = g_of(lo, nullptr) < 0 && g_of(hi, nullptr) > 0;
    double a = lo, b = hi, s = s0;
    for (int it = 0; it < 60; ++it) {
      double gp;
      const double g = g_of(s, &gp);
      if (g == 0) {
        s_out = s;
        return true;
      }
      if (bracket) (g < 0 ? a : b) = s;
      double next = s - g / gp;
      if (bracket) {
        if (!(gp > 0) || !(next >= a && next <= b)) next = 0.5 * (a + b);
      } else if (!(gp > 0) || !std::isfinite(next)) {
        s_out = s;
        return false;
      }
      const double tol = 1e-13 * (1.0 + std::abs(s));
      if (std::abs(next - s) <= tol) {
        s_out = next;
        return true;
      }
      s = next;
    }
    s_out = s;
    return false;
  }

  TrackFrame frame(const Vector2d& p, double s, bool converged) const {
    TrackFrame f;
    Vector2d c[4];
    geo(s, 3, c);
    const Vector2d r = p - c[0];
    const double q2 = c[1].squaredNorm(), q = std::sqrt(q2);
    const Vector2d t = c[1] / q;
    const Vector2d n(-t.y(), t.x());
    double a = q2 - r.dot(c[2]);
    if (!(a > 1e-9 * q2)) {  // at or beyond the centre of curvature: s(p) is not smooth here
      converged = false;
      a = 1e-9 * q2;
    }
    const double b = 3.0 * c[1].dot(c[2]) - r.dot(c[3]);
    f.s = s;
    f.e = r.dot(n);
    f.ds_dp = c[1] / a;
    f.d2s_dp2 = (c[2] * c[1].transpose() + c[1] * c[2].transpose()) / (a * a) -
                (b / (a * a * a)) * (c[1] * c[1].transpose());
    // r is parallel to n at the projection, so de/dp = n(s) and d2e/dp2 = n'(s) ds/dp^T with
    // n' = -kappa |c'| t; written symmetric.
    const double kappa = cross(c[1], c[2]) / (q2 * q);
    f.de_dp = n;
    f.d2e_dp2 = (-kappa * q2 / a) * (t * t.transpose());
    double w[3];
    width(wl, s, w);
    f.w_left = w[0];
    f.dwl_ds = w[1];
    f.d2wl_ds2 = w[2];
    width(wr, s, w);
    f.w_right = w[0];
    f.dwr_ds = w[1];
    f.d2wr_ds2 = w[2];
    // Three half-widths off the centerline is no longer "near the track": the local minimum found
    // may belong to another part of it, so callers should not trust this frame.
    if (std::abs(f.e) > 3.0 * (f.e > 0 ? f.w_left : f.w_right)) converged = false;
    f.converged = converged;
    return f;
  }

  int nearest_input(double s) const {
    auto it = std::lower_bound(input_s.begin(), input_s.end(), s);
    int i = static_cast<int>(it - input_s.begin());
    if (i >= static_cast<int>(input_s.size())) return static_cast<int>(input_s.size()) - 1;
    if (i > 0 && s - input_s[i - 1] < input_s[i] - s) --i;
    return i;
  }
};

namespace {

Status validate_spec(const TrackSpec& spec) {
  const auto& pts = spec.points;
  if (pts.size() < 4)
    return track_error("a track needs at least 4 points, got " + std::to_string(pts.size()),
                       "points");
  for (size_t i = 0; i < pts.size(); ++i) {
    const auto& p = pts[i];
    const std::string field = "points[" + std::to_string(i) + "]";
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.w_left) ||
        !std::isfinite(p.w_right))
      return track_error("point " + std::to_string(i) + ": non-finite value", field);
    if (!(p.w_left > 0) || !(p.w_right > 0))
      return track_error("point " + std::to_string(i) + ": half-widths must be > 0 (w_right " +
                             fmt(p.w_right) + ", w_left " + fmt(p.w_left) + ")",
                         field);
  }
  const size_t n = pts.size();
  const size_t pairs = spec.closed ? n : n - 1;
  for (size_t i = 0; i < pairs; ++i) {
    const size_t j = (i + 1) % n;
    const double d = std::hypot(pts[j].x - pts[i].x, pts[j].y - pts[i].y);
    if (!(d > 1e-6)) {
      if (spec.closed && j == 0)
        return track_error("closed track: the last point repeats the first; drop it",
                           "points[" + std::to_string(i) + "]");
      return track_error("points " + std::to_string(i) + " and " + std::to_string(j) +
                             " coincide (consecutive points must be distinct)",
                         "points[" + std::to_string(j) + "]");
    }
  }
  if (spec.laps < 1)
    return track_error("laps must be >= 1, got " + std::to_string(spec.laps), "laps");
  if (spec.closed && spec.finish_s)
    return track_error(
        "finish_s is for open tracks; a closed track finishes `laps` laps after "
        "start_s",
        "finish_s");
  if (spec.start_s && !std::isfinite(*spec.start_s))
    return track_error("start_s is not finite", "start_s");
  if (spec.finish_s && !std::isfinite(*spec.finish_s))
    return track_error("finish_s is not finite", "finish_s");
  return Ok{};
}

}  // namespace

Result<Track> Track::build(TrackSpec spec) {
  if (auto st = validate_spec(spec); !st) return st.error();
  auto impl = std::make_shared<Impl>();
  Impl& m = *impl;
  m.closed = spec.closed;
  m.laps = spec.laps;
  const auto& pts = spec.points;
  const int n = static_cast<int>(pts.size());

  // 1. Quintic through the input points, parametrised by chord length.
  const int m1 = m.closed ? n : n - 1;
  std::vector<double> u(m1 + 1, 0.0);
  for (int k = 0; k < m1; ++k) {
    const auto& a = pts[k];
    const auto& b = pts[(k + 1) % n];
    u[k + 1] = u[k] + std::hypot(b.x - a.x, b.y - a.y);
  }
  Eigen::MatrixXd xy(n, 2), widths(n, 2);
  for (int k = 0; k < n; ++k) {
    xy(k, 0) = pts[k].x;
    xy(k, 1) = pts[k].y;
    widths(k, 0) = pts[k].w_left;
    widths(k, 1) = pts[k].w_right;
  }
  const detail::Spline c1 = detail::Spline::fit(u, xy, 5, m.closed);
  if (c1.segments() == 0) return track_error("could not fit a spline through the points");

  // 2. Reparametrise by arc length: arc length at every knot (Gauss-Legendre, 4 sub-intervals
  // per segment), points equally spaced in it (Newton on the arc-length function), refit on
  // uniform knots. The error left, max | |c'| - 1 |, comes from resolving the input curve's
  // wiggles at the knot spacing: ~2e-6 on the built-in tracks (0.25 m input spacing, 0.1 m knots);
  // a second pass changes it by < 1%, it is cheap, so we keep it.
  detail::Spline cur = c1;
  std::vector<double> cur_u = u;
  const int m_cur0 = m1;
  std::vector<double> knots;
  Eigen::MatrixXd q;
  int nseg = 0;
  for (int pass = 0; pass < kArcLengthPasses; ++pass) {
    const int mc = pass == 0 ? m_cur0 : nseg;
    std::vector<double> big_s(mc + 1, 0.0);
    for (int k = 0; k < mc; ++k) {
      double len = 0;
      for (int j = 0; j < 4; ++j) {
        const double a = cur_u[k] + (cur_u[k + 1] - cur_u[k]) * j / 4.0;
        const double b = cur_u[k] + (cur_u[k + 1] - cur_u[k]) * (j + 1) / 4.0;
        len += arc_length(cur, a, b);
      }
      big_s[k + 1] = big_s[k] + len;
    }
    if (pass == 0) {
      m.input_s.assign(big_s.begin(), big_s.begin() + n);
      m.length = big_s[mc];
      std::vector<double> chords(m1);
      for (int k = 0; k < m1; ++k) chords[k] = u[k + 1] - u[k];
      std::nth_element(chords.begin(), chords.begin() + m1 / 2, chords.end());
      const double spacing =
          std::clamp(chords[m1 / 2] / kKnotsPerInputSpacing, kMinKnotSpacing, kMaxKnotSpacing);
      nseg = std::clamp(static_cast<int>(std::ceil(m.length / spacing)), m.closed ? 8 : 4,
                        kMaxSegments);
    } else {
      // Input points keep their place along the curve; their s scales with the new length.
      for (double& s : m.input_s) s *= big_s[mc] / m.length;
      m.length = big_s[mc];
    }
    m.h = m.length / nseg;
    const int nq = m.closed ? nseg : nseg + 1;
    knots.assign(nseg + 1, 0.0);
    for (int i = 0; i <= nseg; ++i) knots[i] = m.h * i;
    knots[nseg] = m.length;
    q.resize(nq, 2);
    int seg = 0;
    for (int i = 0; i < nq; ++i) {
      const double target = knots[i];
      while (seg < mc - 1 && big_s[seg + 1] < target) ++seg;
      const double ds_seg = big_s[seg + 1] - big_s[seg];
      double uu = cur_u[seg] + (target - big_s[seg]) / ds_seg * (cur_u[seg + 1] - cur_u[seg]);
      for (int it = 0; it < 10; ++it) {
        const double sl = big_s[seg] + (uu > cur_u[seg] ? arc_length(cur, cur_u[seg], uu) : 0.0);
        double buf[4];
        cur.eval(uu, 1, buf);
        const double step = (sl - target) / std::hypot(buf[2], buf[3]);
        uu = std::clamp(uu - step, cur_u[seg], cur_u[seg + 1]);
        if (std::abs(step) < 1e-15 * (1 + std::abs(uu))) break;
      }
      double buf[2];
      cur.eval(uu, 0, buf);
      q(i, 0) = buf[0];
      q(i, 1) = buf[1];
    }
    cur = detail::Spline::fit(knots, q, 5, m.closed);
    if (cur.segments() == 0) return track_error("could not fit the arc-length spline");
    cur_u = knots;
  }
  m.center = cur;
  m.n_seg = nseg;

  // 3. Widths: a cubic through the input widths at the input points' arc lengths, resampled on
  // the uniform knots.
  std::vector<double> in_knots(m.input_s);
  if (m.closed) in_knots.push_back(m.length);
  const detail::Spline wtmp = detail::Spline::fit(in_knots, widths, 3, m.closed);
  if (wtmp.segments() == 0) return track_error("could not fit the half-widths");
  const int nq = m.closed ? nseg : nseg + 1;
  Eigen::MatrixXd wq(nq, 2);
  for (int i = 0; i < nq; ++i) {
    double w[2];
    wtmp.eval(knots[i], 0, w);
    wq(i, 0) = w[0];
    wq(i, 1) = w[1];
  }
  m.wl = detail::Spline::fit(knots, wq.col(0), 3, m.closed);
  m.wr = detail::Spline::fit(knots, wq.col(1), 3, m.closed);
  if (m.wl.segments() == 0 || m.wr.segments() == 0)
    return track_error("could not fit the half-widths");

  // 4. Start and finish.
  if (m.closed) {
    m.start = spec.start_s.value_or(0.0);
    if (m.start < 0 || m.start >= m.length)
      return track_error(
          "start_s " + fmt(m.start) + " outside [0, " + fmt(m.length) + ") (closed track length)",
          "start_s");
    m.finish = m.start + m.laps * m.length;
  } else {
    m.start = spec.start_s.value_or(kDefaultOpenStartOffset);
    m.finish = spec.finish_s.value_or(m.length);
    if (m.finish > m.length && m.finish <= m.length * (1 + 1e-9)) m.finish = m.length;
    if (m.start < 0 || m.finish > m.length || !(m.start < m.finish))
      return track_error("need 0 <= start_s < finish_s <= length: start_s " + fmt(m.start) +
                             ", finish_s " + fmt(m.finish) + ", length " + fmt(m.length),
                         spec.start_s ? "start_s" : "finish_s");
  }

  // 5. Widths stay positive; curvature and bounds on a fine grid.
  const int nfine = 4 * nseg;
  m.box = {std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(),
           -std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity()};
  for (int i = 0; i <= nfine; ++i) {
    const double s = m.length * i / nfine;
    Vector2d c[3];
    m.geo(s, 2, c);
    double wl[3], wr[3];
    m.width(m.wl, s, wl);
    m.width(m.wr, s, wr);
    if (!(wl[0] > 0) || !(wr[0] > 0)) {
      const int k = m.nearest_input(s);
      return track_error("the interpolated half-width becomes <= 0 near point " +
                             std::to_string(k) + " (s = " + fmt(s) + " m)",
                         "points[" + std::to_string(k) + "]");
    }
    const double q1 = c[1].norm();
    const double kappa = cross(c[1], c[2]) / (q1 * q1 * q1);
    if (kappa != 0) m.min_radius = std::min(m.min_radius, 1.0 / std::abs(kappa));
    const Vector2d t = c[1] / q1, nn(-t.y(), t.x());
    for (const Vector2d& e : {Vector2d(c[0] + wl[0] * nn), Vector2d(c[0] - wr[0] * nn)}) {
      m.box.x_min = std::min(m.box.x_min, e.x());
      m.box.y_min = std::min(m.box.y_min, e.y());
      m.box.x_max = std::max(m.box.x_max, e.x());
      m.box.y_max = std::max(m.box.y_max, e.y());
    }
  }

  // 6. Self-overlap: samples far apart along s whose edge strips touch. "Far" is more than twice
  // the sum of half-widths, beyond what any corner passing the curvature check can fold back.
  {
    const double step = std::max(0.25, m.length / 3000.0);
    const int ns = std::max(4, static_cast<int>(std::ceil(m.length / step)));
    struct Sample {
      double s;
      Vector2d c, n;
      double wl, wr;
    };
    std::vector<Sample> smp(m.closed ? ns : ns + 1);
    for (size_t i = 0; i < smp.size(); ++i) {
      Sample& a = smp[i];
      a.s = m.length * static_cast<double>(i) / ns;
      Vector2d c[2];
      m.geo(a.s, 1, c);
      a.c = c[0];
      const Vector2d t = c[1].normalized();
      a.n = Vector2d(-t.y(), t.x());
      double w[3];
      m.width(m.wl, a.s, w);
      a.wl = w[0];
      m.width(m.wr, a.s, w);
      a.wr = w[0];
    }
    for (size_t i = 0; i < smp.size(); ++i) {
      for (size_t j = i + 1; j < smp.size(); ++j) {
        const Sample &a = smp[i], &b = smp[j];
        double along = b.s - a.s;
        if (m.closed) along = std::min(along, m.length - along);
        const Vector2d d = b.c - a.c;
        const double wa = d.dot(a.n) >= 0 ? a.wl : a.wr;
        const double wb = -d.dot(b.n) >= 0 ? b.wl : b.wr;
        if (along <= 2.0 * (wa + wb)) continue;
        const double dist = d.norm();
        if (dist < wa + wb) {
          const int ka = m.nearest_input(a.s), kb = m.nearest_input(b.s);
          return track_error("the track overlaps itself: near point " + std::to_string(ka) +
                                 " (s = " + fmt(a.s) + " m) and point " + std::to_string(kb) +
                                 " (s = " + fmt(b.s) + " m) the centerlines are " + fmt(dist) +
                                 " m apart but the half-widths sum to " + fmt(wa + wb) + " m",
                             "points[" + std::to_string(kb) + "]");
        }
      }
    }
  }

  m.spec = std::move(spec);
  return Track(std::move(impl));
}

Track::Track(std::shared_ptr<const Impl> impl) : impl_(std::move(impl)) {}

const std::string& Track::name() const {
  return impl_->spec.name;
}
const TrackSpec& Track::spec() const {
  return impl_->spec;
}
bool Track::closed() const {
  return impl_->closed;
}
double Track::length() const {
  return impl_->length;
}
double Track::start_s() const {
  return impl_->start;
}
double Track::finish_s() const {
  return impl_->finish;
}
int Track::laps() const {
  return impl_->laps;
}

Vector2d Track::position(double s) const {
  Vector2d c;
  impl_->geo(s, 0, &c);
  return c;
}

Vector2d Track::tangent(double s) const {
  Vector2d c[2];
  impl_->geo(s, 1, c);
  return c[1].normalized();
}

Vector2d Track::normal(double s) const {
  const Vector2d t = tangent(s);
  return Vector2d(-t.y(), t.x());
}

double Track::heading(double s) const {
  const Vector2d t = tangent(s);
  return std::atan2(t.y(), t.x());
}

double Track::curvature(double s) const {
  Vector2d c[3];
  impl_->geo(s, 2, c);
  const double q = c[1].norm();
  return cross(c[1], c[2]) / (q * q * q);
}

double Track::width_left(double s) const {
  double w[3];
  impl_->width(impl_->wl, s, w);
  return w[0];
}

double Track::width_right(double s) const {
  double w[3];
  impl_->width(impl_->wr, s, w);
  return w[0];
}

double Track::wrap(double s) const {
  return impl_->wrap(s);
}

int Track::lap_of(double s) const {
  if (!impl_->closed) return 0;
  return static_cast<int>(std::floor(s / impl_->length));
}

TrackFrame Track::project(double x, double y, double s_hint) const {
  return project_impl(x, y, s_hint, nullptr);
}

TrackFrame Track::project(double x, double y, double s_hint, ProjectionMemo& memo) const {
  return project_impl(x, y, s_hint, &memo);
}

TrackFrame Track::project_impl(double x, double y, double s_hint, ProjectionMemo* memo) const {
  const Impl& m = *impl_;
  const Vector2d p(x, y);
  if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(s_hint)) {
    TrackFrame f;
    f.s = s_hint;
    f.ds_dp.setZero();
    f.d2s_dp2.setZero();
    f.de_dp.setZero();
    f.d2e_dp2.setZero();
    f.converged = false;
    return f;
  }
  const double step = m.h * std::max(1.0, std::round(kProjectScanStep / m.h));
  const int k_half = static_cast<int>(std::ceil(kProjectWindow / step));
  if (memo != nullptr && memo->reach > 0 && memo->s_hint == s_hint &&
      std::hypot(x - memo->x, y - memo->y) < memo->reach) {
    // Inside the remembered cell: the scan would keep the same (interior) sample.
    double s = memo->best_s;
    const bool ok = m.refine(p, memo->best_s, memo->best_s - step, memo->best_s + step, s);
    return m.frame(p, s, ok);
  }
  // The first pass's sample points, for the memo's reach (windows wider than this are not
  // remembered; the built-in knot spacings give at most 31 samples).
  constexpr int kMaxMemoSamples = 64;
  Vector2d samples[kMaxMemoSamples];
  const bool keep = memo != nullptr && 2 * k_half + 1 <= kMaxMemoSamples;
  double centre = s_hint, best_s = s_hint, first_d2 = 0;
  int first_k = 0;
  bool interior = false;
  int pass = 0;
  for (; pass <= kProjectSlides && !interior; ++pass) {
    double best_d2 = std::numeric_limits<double>::infinity();
    int best_k = 0;
    for (int k = -k_half; k <= k_half; ++k) {
      Vector2d c;
      m.geo(centre + k * step, 0, &c);
      const double d2 = (c - p).squaredNorm();  // = m.dist2(p, centre + k * step)
      if (pass == 0 && keep) samples[k + k_half] = c;
      if (d2 < best_d2) {
        best_d2 = d2;
        best_k = k;
      }
    }
    if (pass == 0) {
      first_d2 = best_d2;
      first_k = best_k;
    }
    best_s = centre + best_k * step;
    interior = best_k != -k_half && best_k != k_half;
    centre = best_s;
  }
  if (keep) {
    memo->reach = -1;
    if (pass == 1 && interior) {
      // Distance from p to the bisector of the nearest sample and each other sample: the nearest
      // stays nearest within the smallest of them. Less a margin far above the rounding of the
      // squared distances the scan compares.
      const Vector2d& cb = samples[first_k + k_half];
      double reach = std::numeric_limits<double>::infinity();
      for (int k = -k_half; k <= k_half; ++k) {
        if (k == first_k) continue;
        const Vector2d& ck = samples[k + k_half];
        const double sep = (ck - cb).norm();
        if (!(sep > 0)) {
          reach = -1;
          break;
        }
        reach = std::min(reach, ((ck - p).squaredNorm() - first_d2) / (2.0 * sep));
      }
      reach -= 1e-9 * (1.0 + first_d2);
      if (reach > 0) {
        memo->x = x;
        memo->y = y;
        memo->s_hint = s_hint;
        memo->best_s = best_s;
        memo->reach = reach;
      }
    }
  }
  double s = best_s;
  const bool ok = m.refine(p, best_s, best_s - step, best_s + step, s);
  return m.frame(p, s, ok && interior);
}

TrackFrame Track::locate(double x, double y) const {
  const Impl& m = *impl_;
  const Vector2d p(x, y);
  const int last = m.closed ? m.n_seg - 1 : m.n_seg;
  double best_d2 = std::numeric_limits<double>::infinity(), best_s = 0;
  for (int k = 0; k <= last; ++k) {
    const double s = k * m.h;
    const double d2 = m.dist2(p, s);
    if (d2 < best_d2) {
      best_d2 = d2;
      best_s = s;
    }
  }
  double s = best_s;
  const bool ok = m.refine(p, best_s, best_s - m.h, best_s + m.h, s);
  if (m.closed) s = m.wrap(s);
  return m.frame(p, s, ok);
}

std::vector<CurvatureIssue> Track::curvature_issues(double agent_radius) const {
  const Impl& m = *impl_;
  std::vector<CurvatureIssue> out;
  const int nfine = 4 * m.n_seg;
  bool in_run = false;
  double worst = 0;
  for (int i = 0; i <= nfine; ++i) {
    const double s = m.length * i / nfine;
    const double k = curvature(s);
    const double radius = k == 0 ? std::numeric_limits<double>::infinity() : 1.0 / std::abs(k);
    const double required = (k > 0 ? width_left(s) : width_right(s)) + agent_radius;
    const bool bad = radius < required;
    if (bad) {
      const double margin = radius - required;
      if (!in_run || margin < worst) {
        if (!in_run) out.push_back({});
        out.back() = CurvatureIssue{s, radius, required};
        worst = margin;
      }
    }
    in_run = bad;
  }
  // On a closed track a run through the seam is one place, reported at its worst point.
  if (m.closed && out.size() >= 2 && curvature(0) != 0) {
    const double k0 = curvature(0);
    const double r0 = 1.0 / std::abs(k0);
    const double req0 = (k0 > 0 ? width_left(0) : width_right(0)) + agent_radius;
    if (r0 < req0 && in_run) {
      const CurvatureIssue& a = out.front();
      const CurvatureIssue& b = out.back();
      if (b.radius - b.required < a.radius - a.required) out.front() = b;
      out.pop_back();
    }
  }
  return out;
}

double Track::min_radius_of_curvature() const {
  return impl_->min_radius;
}

BoundingBox Track::bounds() const {
  return impl_->box;
}

std::vector<TrackPoint> Track::sample(double spacing) const {
  const Impl& m = *impl_;
  std::vector<TrackPoint> out;
  if (!(spacing > 0)) return out;
  const int n = std::max(1, static_cast<int>(std::ceil(m.length / spacing - 1e-9)));
  const int count = m.closed ? n : n + 1;
  out.reserve(count);
  for (int i = 0; i < count; ++i) {
    const double s = m.length * i / n;
    const Vector2d c = position(s);
    out.push_back(TrackPoint{c.x(), c.y(), width_right(s), width_left(s)});
  }
  return out;
}

}  // namespace rapid::solver
