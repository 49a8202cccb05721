// libFuzzer target: track uploads (TUM racetrack CSV and our track JSON) through the parsers and,
// when they parse, Track::build (spline, projection, overlap checks) and our JSON writer.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "rapid/io/track_files.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size > 1 << 16) return 0;  // the daemon's track point limit bounds real uploads too
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  for (int format = 0; format < 2; ++format) {
    auto spec = format == 0 ? rapid::io::parse_tum_csv(text) : rapid::io::parse_track_json(text);
    if (!spec || spec->points.size() > 2000) continue;
    // The daemon refuses centerlines over limits.max_track_length_m (build time grows with it);
    // fuzz well inside that.
    double length = 0;
    for (std::size_t k = 1; k < spec->points.size(); ++k) {
      length += std::hypot(spec->points[k].x - spec->points[k - 1].x,
                           spec->points[k].y - spec->points[k - 1].y);
    }
    if (!(length <= 200.0)) continue;
    auto track = rapid::solver::Track::build(std::move(*spec));
    if (!track) continue;
    const std::string json = rapid::io::track_to_json(*track);
    if (!rapid::io::parse_track_json(json)) __builtin_trap();  // our own output must parse
    (void)track->project(0.0, 0.0, 0.0);
  }
  return 0;
}
