#pragma once
// Track files: the TUM racetrack CSV format and our JSON format (both described in
// docs/tracks.md). Parse errors have code parse_error and name the line; validation of the
// geometry itself is Track::build()'s (code invalid_track).
#include <optional>
#include <string>
#include <string_view>

#include "rapid/solver/error.hpp"
#include "rapid/solver/track.hpp"

namespace rapid::io {

// Overrides for what a CSV cannot say. Unset fields keep the file's (or the track's) defaults.
struct TrackFileOptions {
  std::optional<std::string> name;  // default: "csv" (load_track_file: the file's stem)
  std::optional<bool> closed;       // default: closed iff the last point repeats the first
  std::optional<double> start_s;    // default: open kDefaultOpenStartOffset, closed 0 [m]
  std::optional<double> finish_s;   // open tracks; default the last point [m]
  std::optional<int> laps;          // closed tracks; default 1
};

// TUM format: `# x_m,y_m,w_tr_right_m,w_tr_left_m` header (any comment lines starting with #
// are skipped, as are blank lines), then one `x, y, w_right, w_left` per line. If the last point
// lies within 1e-3 of the mean point spacing of the first, the track is closed and the repeat is
// dropped.
solver::Result<solver::TrackSpec> parse_tum_csv(std::string_view text,
                                                const TrackFileOptions& options = {});

// {"name", "closed", "laps", "start_s", "finish_s", "points": [[x, y, w_right, w_left], ...]};
// only "points" is required; unknown or ill-typed fields are an error naming the field.
solver::Result<solver::TrackSpec> parse_track_json(std::string_view text);

// The track's spec as JSON, with start_s (and finish_s for open tracks) written out: parsing and
// building it gives the same track.
std::string track_to_json(const solver::Track& track);

// Reads and builds a .csv (TUM) or .json track file; errors: io_error (cannot read),
// parse_error, invalid_track.
solver::Result<solver::Track> load_track_file(const std::string& path,
                                              const TrackFileOptions& options = {});

// A built-in track name (see builtin_tracks.hpp), else a path to a track file.
solver::Result<solver::Track> resolve_track(const std::string& name_or_path,
                                            const TrackFileOptions& options = {});

}  // namespace rapid::io
