#include "rapid/io/track_files.hpp"

#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "rapid/solver/builtin_tracks.hpp"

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

}  // namespace

Result<TrackSpec> parse_tum_csv(std::string_view text, const TrackFileOptions& options) {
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
  double total = 0;
  for (size_t i = 1; i < pts.size(); ++i)
    total += std::hypot(pts[i].x - pts[i - 1].x, pts[i].y - pts[i - 1].y);
  const double spacing = total / static_cast<double>(pts.size() - 1);
  const bool repeats =
      std::hypot(pts.back().x - pts.front().x, pts.back().y - pts.front().y) <= 1e-3 * spacing;
  spec.closed = options.closed.value_or(repeats);
  if (spec.closed && repeats) pts.pop_back();
  apply_options(spec, options);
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

Result<solver::Track> load_track_file(const std::string& path, const TrackFileOptions& options) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return make_error(ErrorCode::io_error, "cannot open track file '" + path + "'", "track");
  std::stringstream buf;
  buf << in.rdbuf();
  const std::string text = buf.str();
  const std::filesystem::path p(path);
  std::string ext = p.extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  Result<TrackSpec> spec = parse_error("");
  if (ext == ".csv") {
    TrackFileOptions o = options;
    if (!o.name) o.name = p.stem().string();
    spec = parse_tum_csv(text, o);
  } else if (ext == ".json") {
    spec = parse_track_json(text);
    if (spec.ok()) {
      if (spec->name.empty()) spec->name = p.stem().string();
      apply_options(*spec, options);
      if (options.closed) spec->closed = *options.closed;
    }
  } else {
    return make_error(
        ErrorCode::parse_error,
        "'" + path + "': unknown track file extension '" + ext + "' (expected .csv or .json)",
        "track");
  }
  if (!spec.ok()) {
    solver::Error e = spec.error();
    e.message = path + ": " + e.message;
    return e;
  }
  auto track = solver::Track::build(std::move(spec).value());
  if (!track.ok()) {
    solver::Error e = track.error();
    e.message = path + ": " + e.message;
    return e;
  }
  return track;
}

Result<solver::Track> resolve_track(const std::string& name_or_path,
                                    const TrackFileOptions& options) {
  TrackSpec spec = solver::builtin_track_spec(name_or_path);
  if (spec.points.empty()) {
    if (!std::filesystem::exists(name_or_path)) {
      std::string list;
      for (const auto& n : solver::builtin_track_names()) list += (list.empty() ? "" : ", ") + n;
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
