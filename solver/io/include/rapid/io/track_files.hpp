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
  std::optional<bool> closed;       // default (CSV): see parse_tum_csv; JSON: the file's "closed"
  std::optional<double> start_s;    // default: open kDefaultOpenStartOffset, closed 0 [m]
  std::optional<double> finish_s;   // open tracks; default the last point [m]
  std::optional<int> laps;          // closed tracks; default 1
};

// A CSV is closed without being told when its last point repeats the first (within 1e-3 of the
// typical spacing; the repeat is dropped), or, as the TUM racetrack database and the F1TENTH
// racetracks write closed tracks, when the gap from its last point back to its first is at most
// kClosingGapSpacings typical spacings (the median distance between consecutive points) and
// closing it turns by at most kClosingMaxTurnDeg at either end of the gap (a corner, not a fold
// back). Otherwise it is open.
inline constexpr double kClosingGapSpacings = 3.0;
inline constexpr double kClosingMaxTurnDeg = 60.0;

// How a reader decided whether a track is closed: what the messages of build_read_track say.
struct TrackReading {
  enum class ClosedBy {
    file,            // a JSON file's "closed" (default false)
    option,          // TrackFileOptions::closed
    repeated_point,  // CSV: the last point repeats the first
    short_gap,       // CSV: the last point is a short, smooth gap away from the first
    open_ends,       // CSV: none of these, read as open
  };
  ClosedBy closed_by = ClosedBy::file;
  // CSV: what the points' ends alone say (repeated_point, short_gap or open_ends), also when
  // closed_by is `option`.
  ClosedBy ends = ClosedBy::open_ends;
  double gap = 0;      // last point to first [m] (a repeat already dropped: 0)
  double spacing = 0;  // median distance between consecutive points [m]
};

// TUM format: `# x_m,y_m,w_tr_right_m,w_tr_left_m` header (any comment lines starting with #
// are skipped, as are blank lines), then one `x, y, w_right, w_left` per line. Closed or open as
// above unless options.closed says; `reading` (optional) receives how it was decided.
solver::Result<solver::TrackSpec> parse_tum_csv(std::string_view text,
                                                const TrackFileOptions& options = {},
                                                TrackReading* reading = nullptr);

// {"name", "closed", "laps", "start_s", "finish_s", "points": [[x, y, w_right, w_left], ...]};
// only "points" is required; unknown or ill-typed fields are an error naming the field.
solver::Result<solver::TrackSpec> parse_track_json(std::string_view text);

// The track's spec as JSON, with start_s (and finish_s for open tracks) written out: parsing and
// building it gives the same track.
std::string track_to_json(const solver::Track& track);

enum class TrackFormat { tum_csv, json };
// A track file's text in either format with `options` applied over what the file says (for JSON
// too: name, closed, start_s, finish_s, laps); `reading` receives how closed was decided.
solver::Result<solver::TrackSpec> parse_track_text(std::string_view text, TrackFormat format,
                                                   const TrackFileOptions& options = {},
                                                   TrackReading* reading = nullptr);

// Track::build(spec); if it fails, the message says how the file was read (open or closed, and
// why) and what would make it load: forcing `closed` the other way (rapid: --closed / --open;
// upload: ?closed=true / ?closed=false) when the reading was the reader's guess.
solver::Result<solver::Track> build_read_track(solver::TrackSpec spec, const TrackReading& reading);

// Reads and builds a .csv (TUM) or .json track file; errors: io_error (cannot read),
// parse_error, invalid_track.
solver::Result<solver::Track> load_track_file(const std::string& path,
                                              const TrackFileOptions& options = {});

// A built-in track name (see rapid/sim/builtin_tracks.hpp), else a path to a track file.
solver::Result<solver::Track> resolve_track(const std::string& name_or_path,
                                            const TrackFileOptions& options = {});

}  // namespace rapid::io
