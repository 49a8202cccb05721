#include "rapid/io/track_files.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "rapid/sim/builtin_tracks.hpp"

namespace rapid::io {
namespace {

using solver::ErrorCode;
using solver::make_error;
using solver::Result;
using solver::TrackPoint;
using solver::TrackSpec;

std::string_view trim(std::string_view s) {
  const auto b = s.find_first_not_of(" \t\r\n");
  if (b == std::string_view::npos) return {};
  const auto e = s.find_last_not_of(" \t\r\n");
  return s.substr(b, e - b + 1);
}

bool parse_double(std::string_view s, double& out) {
  s = trim(s);
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  if (s.empty()) return false;
  const auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), out);
  return ec == std::errc() && ptr == s.data() + s.size();
}

void apply_options(TrackSpec& spec, const TrackFileOptions& o) {
  if (o.name) spec.name = *o.name;
  if (o.start_s) spec.start_s = o.start_s;
  if (o.finish_s) spec.finish_s = o.finish_s;
  if (o.laps) spec.laps = *o.laps;
}

solver::Error parse_error(std::string msg, std::string field = {}) {
  return make_error(ErrorCode::parse_error, std::move(msg), std::move(field));
}

std::string num(double v) {
  return nlohmann::json(v).dump();
}

std::string fmt(double v) {
  std::ostringstream os;
  os.precision(4);
  os << v;
  return os.str();
}

double turn_deg(const TrackPoint& a, const TrackPoint& b, const TrackPoint& c) {
  const double ux = b.x - a.x, uy = b.y - a.y, vx = c.x - b.x, vy = c.y - b.y;
  return std::abs(std::atan2(ux * vy - uy * vx, ux * vx + uy * vy)) * 180.0 /
         3.14159265358979323846;
}

// Whether the points close by themselves (docs/tracks.md, "TUM racetrack CSV").
TrackReading read_ends(const std::vector<TrackPoint>& pts) {
  TrackReading r;
  const std::size_t n = pts.size();
  std::vector<double> d(n - 1);
  for (std::size_t i = 1; i < n; ++i)
    d[i - 1] = std::hypot(pts[i].x - pts[i - 1].x, pts[i].y - pts[i - 1].y);
  std::nth_element(d.begin(), d.begin() + static_cast<std::ptrdiff_t>(d.size() / 2), d.end());
  r.spacing = d[d.size() / 2];
  r.gap = std::hypot(pts.back().x - pts.front().x, pts.back().y - pts.front().y);
  r.closed_by = TrackReading::ClosedBy::open_ends;
  if (!std::isfinite(r.gap) || !std::isfinite(r.spacing)) return r;
  if (r.gap <= 1e-3 * r.spacing) {
    r.closed_by = TrackReading::ClosedBy::repeated_point;
  } else if (n >= 4 && r.gap <= kClosingGapSpacings * r.spacing &&
             turn_deg(pts[n - 2], pts[n - 1], pts[0]) <= kClosingMaxTurnDeg &&
             turn_deg(pts[n - 1], pts[0], pts[1]) <= kClosingMaxTurnDeg) {
    r.closed_by = TrackReading::ClosedBy::short_gap;
  }
  return r;
}

}  // namespace

Result<TrackSpec> parse_tum_csv(std::string_view text, const TrackFileOptions& options,
                                TrackReading* reading) {
  TrackSpec spec;
  spec.name = "csv";
  int line_no = 0;
  size_t pos = 0;
  while (pos <= text.size()) {
    const size_t end = std::min(text.find('\n', pos), text.size());
    const std::string_view line = trim(text.substr(pos, end - pos));
    pos = end + 1;
    ++line_no;
    if (line.empty() || line.front() == '#') continue;
    double v[4];
    int count = 0;
    size_t fpos = 0;
    std::string bad;
    while (true) {
      const size_t comma = line.find(',', fpos);
      const std::string_view field = line.substr(
          fpos, comma == std::string_view::npos ? std::string_view::npos : comma - fpos);
      if (count < 4 && bad.empty() && !parse_double(field, v[count]))
        bad = "field " + std::to_string(count + 1) + " ('" + std::string(trim(field)) +
              "') is not a number";
      ++count;
      if (comma == std::string_view::npos) break;
      fpos = comma + 1;
    }
    const std::string where = "line " + std::to_string(line_no) + ": ";
    if (count != 4)
      return parse_error(where +
                             "expected 4 comma-separated numbers (x_m, y_m, w_tr_right_m, "
                             "w_tr_left_m), got " +
                             std::to_string(count),
                         "line " + std::to_string(line_no));
    if (!bad.empty()) return parse_error(where + bad, "line " + std::to_string(line_no));
    spec.points.push_back(TrackPoint{v[0], v[1], v[2], v[3]});
  }
  auto& pts = spec.points;
  if (pts.size() < 2)
    return parse_error("expected at least 4 points, got " + std::to_string(pts.size()));
  TrackReading how = read_ends(pts);
  const bool repeats = how.closed_by == TrackReading::ClosedBy::repeated_point;
  spec.closed = how.closed_by == TrackReading::ClosedBy::repeated_point ||
                how.closed_by == TrackReading::ClosedBy::short_gap;
  how.ends = how.closed_by;
  if (options.closed) {
    spec.closed = *options.closed;
    how.closed_by = TrackReading::ClosedBy::option;
  }
  if (spec.closed && repeats) {
    pts.pop_back();
    how.gap = std::hypot(pts.back().x - pts.front().x, pts.back().y - pts.front().y);
  }
  apply_options(spec, options);
  if (reading) *reading = how;
  return spec;
}

Result<TrackSpec> parse_track_json(std::string_view text) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    // parse_error, and out_of_range for numbers beyond a double (1e400).
    return parse_error(std::string("invalid JSON: ") + e.what());
  }
  if (!j.is_object()) return parse_error("a track file must be a JSON object");
  TrackSpec spec;
  bool have_points = false;
  for (const auto& item : j.items()) {
    // Named references, not a structured binding: lambdas may not capture those before C++20's
    // P1091 (clang 14).
    const std::string& key = item.key();
    const nlohmann::json& val = item.value();
    const auto type_error = [&](const char* expected) {
      return parse_error("field '" + key + "' must be " + expected + ", got " + val.type_name(),
                         key);
    };
    if (key == "name") {
      if (!val.is_string()) return type_error("a string");
      spec.name = val.get<std::string>();
    } else if (key == "closed") {
      if (!val.is_boolean()) return type_error("a boolean");
      spec.closed = val.get<bool>();
    } else if (key == "laps") {
      if (!val.is_number_integer()) return type_error("an integer");
      spec.laps = val.get<int>();
    } else if (key == "start_s" || key == "finish_s") {
      if (val.is_null()) continue;
      if (!val.is_number()) return type_error("a number (metres) or null");
      (key == "start_s" ? spec.start_s : spec.finish_s) = val.get<double>();
    } else if (key == "points") {
      if (!val.is_array()) return type_error("an array of [x, y, w_right, w_left]");
      have_points = true;
      for (size_t i = 0; i < val.size(); ++i) {
        const auto& p = val[i];
        const std::string field = "points[" + std::to_string(i) + "]";
        if (!p.is_array() || p.size() != 4)
          return parse_error(field + " must be [x, y, w_right, w_left] (4 numbers)", field);
        double v[4];
        for (int k = 0; k < 4; ++k) {
          if (!p[k].is_number())
            return parse_error(
                field + "[" + std::to_string(k) + "] must be a number, got " + p[k].type_name(),
                field + "[" + std::to_string(k) + "]");
          v[k] = p[k].get<double>();
        }
        spec.points.push_back(TrackPoint{v[0], v[1], v[2], v[3]});
      }
    } else {
      return parse_error(
          "unknown field '" + key + "' (known: name, closed, laps, start_s, finish_s, points)",
          key);
    }
  }
  if (!have_points) return parse_error("missing field 'points'", "points");
  return spec;
}

std::string track_to_json(const solver::Track& track) {
  const TrackSpec& spec = track.spec();
  std::ostringstream os;
  os << "{\n  \"name\": " << nlohmann::json(spec.name).dump() << ",\n";
  os << "  \"closed\": " << (spec.closed ? "true" : "false") << ",\n";
  os << "  \"laps\": " << spec.laps << ",\n";
  os << "  \"start_s\": " << num(track.start_s()) << ",\n";
  if (!spec.closed) os << "  \"finish_s\": " << num(track.finish_s()) << ",\n";
  os << "  \"points\": [";
  for (size_t i = 0; i < spec.points.size(); ++i) {
    const TrackPoint& p = spec.points[i];
    os << (i ? ",\n    [" : "\n    [") << num(p.x) << ", " << num(p.y) << ", " << num(p.w_right)
       << ", " << num(p.w_left) << "]";
  }
  os << "\n  ]\n}\n";
  return os.str();
}

Result<TrackSpec> parse_track_text(std::string_view text, TrackFormat format,
                                   const TrackFileOptions& options, TrackReading* reading) {
  if (format == TrackFormat::tum_csv) return parse_tum_csv(text, options, reading);
  auto spec = parse_track_json(text);
  if (!spec) return spec;
  apply_options(*spec, options);
  TrackReading how;
  how.closed_by = TrackReading::ClosedBy::file;
  if (options.closed) {
    spec->closed = *options.closed;
    how.closed_by = TrackReading::ClosedBy::option;
  }
  if (reading) *reading = how;
  return spec;
}

Result<solver::Track> build_read_track(TrackSpec spec, const TrackReading& reading) {
  const bool closed = spec.closed;
  auto track = solver::Track::build(std::move(spec));
  if (track) return track;
  using By = TrackReading::ClosedBy;
  const std::string gap = "its last point is " + fmt(reading.gap) + " m from its first (" +
                          fmt(reading.gap / reading.spacing) + " times the typical spacing of " +
                          fmt(reading.spacing) + " m)";
  const std::string force_closed = "force it closed (rapid: --closed; upload: ?closed=true)";
  const std::string force_open = "force it open (rapid: --open; upload: ?closed=false)";
  std::string hint;
  switch (reading.closed_by) {
    case By::file:
      hint = closed ? "read as a closed track (\"closed\": true in the file); if it is open, set "
                      "\"closed\": false or " +
                          force_open
                    : "read as an open track (\"closed\" false or absent in the file); if it is "
                      "closed, set \"closed\": true or " +
                          force_closed;
      break;
    case By::option:
      hint = std::string("forced ") + (closed ? "closed" : "open") + " by the closed option";
      if (reading.ends == By::short_gap && !closed) {
        hint += "; without it the file reads as closed: " + gap;
      } else if (reading.ends == By::repeated_point && !closed) {
        hint += "; without it the file reads as closed (its last point repeats the first)";
      } else if (reading.ends == By::open_ends && closed && reading.spacing > 0) {
        hint += "; without it the file reads as open: " + gap;
      }
      break;
    case By::repeated_point:
      hint =
          "read as a closed track (its last point repeats the first); if it is open, " + force_open;
      break;
    case By::short_gap:
      hint = "read as a closed track: " + gap + "; if it is open, " + force_open;
      break;
    case By::open_ends:
      hint = "read as an open track: " + gap +
             ", too far or too sharp a turn to close by itself; if it is closed, " + force_closed;
      break;
  }
  solver::Error e = track.error();
  e.message += " (" + hint + ")";
  return e;
}

Result<solver::Track> load_track_file(const std::string& path, const TrackFileOptions& options) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return make_error(ErrorCode::io_error, "cannot open track file '" + path + "'", "track");
  std::stringstream buf;
  buf << in.rdbuf();
  const std::string text = buf.str();
  const std::filesystem::path p(path);
  std::string ext = p.extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  TrackFileOptions o = options;
  TrackFormat format = TrackFormat::tum_csv;
  if (ext == ".csv") {
    if (!o.name) o.name = p.stem().string();
  } else if (ext == ".json") {
    format = TrackFormat::json;
  } else {
    return make_error(
        ErrorCode::parse_error,
        "'" + path + "': unknown track file extension '" + ext + "' (expected .csv or .json)",
        "track");
  }
  TrackReading reading;
  auto spec = parse_track_text(text, format, o, &reading);
  if (!spec.ok()) {
    solver::Error e = spec.error();
    e.message = path + ": " + e.message;
    return e;
  }
  if (spec->name.empty()) spec->name = p.stem().string();
  auto track = build_read_track(std::move(spec).value(), reading);
  if (!track.ok()) {
    solver::Error e = track.error();
    e.message = path + ": " + e.message;
    return e;
  }
  return track;
}

Result<solver::Track> resolve_track(const std::string& name_or_path,
                                    const TrackFileOptions& options) {
  TrackSpec spec = sim::builtin_track_spec(name_or_path);
  if (spec.points.empty()) {
    if (!std::filesystem::exists(name_or_path)) {
      std::string list;
      for (const auto& n : sim::builtin_track_names()) list += (list.empty() ? "" : ", ") + n;
      return make_error(
          ErrorCode::invalid_argument,
          "'" + name_or_path + "' is neither a built-in track (" + list + ") nor an existing file",
          "track");
    }
    return load_track_file(name_or_path, options);
  }
  apply_options(spec, options);
  if (options.closed && *options.closed != spec.closed)
    return make_error(ErrorCode::invalid_argument,
                      "cannot change whether built-in track '" + name_or_path + "' is closed",
                      "closed");
  return solver::Track::build(std::move(spec));
}

}  // namespace rapid::io
