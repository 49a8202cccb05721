#include "rapid/io/svg.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

namespace rapid::io {
namespace {

using Eigen::Vector2d;

constexpr double kMargin = 40;          // px around the drawing
constexpr double kTitleSpace = 40;      // px above it
constexpr double kSampleSpacing = 0.1;  // m between centerline samples

std::string escape(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

std::string f2(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.2f", v);
  return buf;
}

struct View {
  double x_min, y_max, scale;
  Vector2d px(const Vector2d& w) const {
    return {kMargin + (w.x() - x_min) * scale, kTitleSpace + kMargin + (y_max - w.y()) * scale};
  }
  std::string pt(const Vector2d& w) const {
    const Vector2d p = px(w);
    return f2(p.x()) + "," + f2(p.y());
  }
};

std::string path_data(const View& v, const std::vector<Vector2d>& pts, bool close) {
  std::string d;
  for (size_t i = 0; i < pts.size(); ++i) d += (i ? " L" : "M") + v.pt(pts[i]);
  if (close) d += " Z";
  return d;
}

// The line across the track at arc length s, from the right edge to the left edge.
std::string cross_line(const View& v, const solver::Track& t, double s, const char* cls,
                       const char* color, const char* extra) {
  const Vector2d c = t.position(s), n = t.normal(s);
  const Vector2d a = v.px(c - t.width_right(s) * n), b = v.px(c + t.width_left(s) * n);
  return "<line class=\"" + std::string(cls) + "\" x1=\"" + f2(a.x()) + "\" y1=\"" + f2(a.y()) +
         "\" x2=\"" + f2(b.x()) + "\" y2=\"" + f2(b.y()) + "\" stroke=\"" + color +
         "\" stroke-width=\"5\"" + extra + "/>\n";
}

double nice_length(double approx) {
  const double p = std::pow(10.0, std::floor(std::log10(approx)));
  for (double m : {5.0, 2.0, 1.0})
    if (m * p <= approx) return m * p;
  return p;
}

}  // namespace

std::string agent_color(int index) {
  static const char* kPalette[] = {"#2ca02c", "#1f77b4", "#ff7f0e", "#9467bd", "#17becf",
                                   "#e377c2", "#bcbd22", "#8c564b", "#7f7f7f"};
  constexpr int n = sizeof kPalette / sizeof kPalette[0];
  return kPalette[((index % n) + n) % n];
}

std::string render_svg(const SvgScene& scene) {
  if (!scene.track)
    return "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"200\" height=\"40\"><text x=\"10\" "
           "y=\"25\">no track</text></svg>\n";
  const solver::Track& t = *scene.track;
  solver::BoundingBox b = t.bounds();
  for (const auto& a : scene.agents)
    for (const Vector2d& p : a.points) {
      b.x_min = std::min(b.x_min, p.x());
      b.x_max = std::max(b.x_max, p.x());
      b.y_min = std::min(b.y_min, p.y());
      b.y_max = std::max(b.y_max, p.y());
    }
  const double span_x = std::max(b.x_max - b.x_min, 1e-3),
               span_y = std::max(b.y_max - b.y_min, 1e-3);
  const double width_px = std::max(scene.width_px, 200.0);
  const View v{b.x_min, b.y_max, (width_px - 2 * kMargin) / span_x};
  const double height_px = kTitleSpace + 2 * kMargin + span_y * v.scale + 30;  // + scale bar

  // Edges from the centerline samples.
  const auto samples = t.sample(kSampleSpacing);
  std::vector<Vector2d> left, right, center;
  const int n = static_cast<int>(samples.size());
  for (int i = 0; i < n; ++i) {
    const double s = t.closed() ? t.length() * i / n : t.length() * i / std::max(1, n - 1);
    const Vector2d c(samples[i].x, samples[i].y), nn = t.normal(s);
    center.push_back(c);
    left.push_back(c + samples[i].w_left * nn);
    right.push_back(c - samples[i].w_right * nn);
  }

  std::ostringstream os;
  os << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << f2(width_px) << "\" height=\""
     << f2(height_px) << "\" viewBox=\"0 0 " << f2(width_px) << " " << f2(height_px) << "\">\n";
  os << "<rect width=\"100%\" height=\"100%\" fill=\"#eef3e8\"/>\n";
  const std::string title = scene.title.empty() ? t.name() : scene.title;
  os << "<text class=\"title\" x=\"" << f2(kMargin) << "\" y=\"" << f2(kTitleSpace - 10)
     << "\" font-family=\"sans-serif\" font-size=\"20\">" << escape(title) << "</text>\n";

  // Asphalt: the ring between the two edges (closed) or the strip between them (open).
  std::string asphalt;
  if (t.closed()) {
    asphalt = path_data(v, left, true) + " " + path_data(v, right, true);
  } else {
    std::vector<Vector2d> ring = left;
    ring.insert(ring.end(), right.rbegin(), right.rend());
    asphalt = path_data(v, ring, true);
  }
  os << "<path class=\"asphalt\" d=\"" << asphalt
     << "\" fill=\"#9e9e9e\" fill-rule=\"evenodd\" stroke=\"none\"/>\n";
  for (const auto* edge : {&left, &right})
    os << "<path class=\"edge\" d=\"" << path_data(v, *edge, t.closed())
       << "\" fill=\"none\" stroke=\"#222\" stroke-width=\"2\"/>\n";
  os << "<path class=\"centerline\" d=\"" << path_data(v, center, t.closed())
     << "\" fill=\"none\" stroke=\"#ffffff\" stroke-width=\"1.5\" stroke-dasharray=\"8 6\"/>\n";
  os << cross_line(v, t, t.start_s(), "start-line", "#8b4513", "");
  os << cross_line(v, t, t.finish_s(), "finish-line", "#ffd700",
                   t.closed() ? " stroke-dasharray=\"6 6\"" : "");

  // Scale bar, bottom left.
  const double bar_m = nice_length(span_x / 5);
  const double bar_y = height_px - 20;
  os << "<g class=\"scale-bar\" stroke=\"#000\" stroke-width=\"2\">"
     << "<line x1=\"" << f2(kMargin) << "\" y1=\"" << f2(bar_y) << "\" x2=\""
     << f2(kMargin + bar_m * v.scale) << "\" y2=\"" << f2(bar_y) << "\"/>"
     << "<line x1=\"" << f2(kMargin) << "\" y1=\"" << f2(bar_y - 5) << "\" x2=\"" << f2(kMargin)
     << "\" y2=\"" << f2(bar_y + 5) << "\"/>"
     << "<line x1=\"" << f2(kMargin + bar_m * v.scale) << "\" y1=\"" << f2(bar_y - 5) << "\" x2=\""
     << f2(kMargin + bar_m * v.scale) << "\" y2=\"" << f2(bar_y + 5) << "\"/>"
     << "<text x=\"" << f2(kMargin + bar_m * v.scale + 8) << "\" y=\"" << f2(bar_y + 5)
     << "\" stroke=\"none\" font-family=\"sans-serif\" font-size=\"14\">" << bar_m
     << " m</text></g>\n";

  // Agents.
  for (size_t i = 0; i < scene.agents.size(); ++i) {
    const SvgAgentPath& a = scene.agents[i];
    const std::string color = agent_color(static_cast<int>(i));
    os << "<polyline class=\"agent-path\" fill=\"none\" stroke=\"" << color
       << "\" stroke-width=\"2.5\" points=\"";
    for (size_t k = 0; k < a.points.size(); ++k) os << (k ? " " : "") << v.pt(a.points[k]);
    os << "\"/>\n";
    if (a.marker_every > 0)
      for (size_t k = 0; k < a.points.size(); k += a.marker_every) {
        const Vector2d p = v.px(a.points[k]);
        os << "<circle class=\"agent-marker\" cx=\"" << f2(p.x()) << "\" cy=\"" << f2(p.y())
           << "\" r=\"3.5\" fill=\"" << color << "\" stroke=\"#000\" stroke-width=\"0.5\"/>\n";
      }
  }
  if (!scene.agents.empty()) {
    const double lx = width_px - kMargin - 160, ly = kTitleSpace + 5;
    os << "<g class=\"legend\" font-family=\"sans-serif\" font-size=\"14\">\n";
    os << "<rect x=\"" << f2(lx - 8) << "\" y=\"" << f2(ly - 4) << "\" width=\"168\" height=\""
       << f2(20.0 * scene.agents.size() + 8) << "\" fill=\"#ffffff\" fill-opacity=\"0.85\"/>\n";
    for (size_t i = 0; i < scene.agents.size(); ++i) {
      const std::string label =
          scene.agents[i].label.empty() ? "agent " + std::to_string(i) : scene.agents[i].label;
      const double y = ly + 20.0 * i + 10;
      os << "<line x1=\"" << f2(lx) << "\" y1=\"" << f2(y) << "\" x2=\"" << f2(lx + 24)
         << "\" y2=\"" << f2(y) << "\" stroke=\"" << agent_color(static_cast<int>(i))
         << "\" stroke-width=\"4\"/><text x=\"" << f2(lx + 32) << "\" y=\"" << f2(y + 5) << "\">"
         << escape(label) << "</text>\n";
    }
    os << "</g>\n";
  }
  for (const Vector2d& c : scene.collisions) {
    const Vector2d p = v.px(c);
    const double r = 7;
    os << "<g class=\"collision\" stroke=\"#d62728\" stroke-width=\"3\"><line x1=\""
       << f2(p.x() - r) << "\" y1=\"" << f2(p.y() - r) << "\" x2=\"" << f2(p.x() + r) << "\" y2=\""
       << f2(p.y() + r) << "\"/><line x1=\"" << f2(p.x() - r) << "\" y1=\"" << f2(p.y() + r)
       << "\" x2=\"" << f2(p.x() + r) << "\" y2=\"" << f2(p.y() - r) << "\"/></g>\n";
  }
  os << "</svg>\n";
  return os.str();
}

solver::Status write_text_file(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out)
    return solver::make_error(solver::ErrorCode::io_error, "cannot open '" + path + "' for writing",
                              "path");
  out << text;
  out.close();
  if (!out)
    return solver::make_error(solver::ErrorCode::io_error, "error writing '" + path + "'", "path");
  return solver::Ok{};
}

}  // namespace rapid::io
