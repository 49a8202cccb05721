#pragma once
// A race track: a smooth centerline parametrised by arc length s [m] with left and right
// half-widths [m], open or closed, with a start line and a finish line given as arc lengths.
//
// Frame: world x, y in metres. e is the signed lateral offset from the centerline, positive to the
// LEFT of the direction of travel (increasing s). w_left(s) and w_right(s) are the distances from
// the centerline to the left and right edge (both positive).
//
// Progress on a closed track is "unwrapped": s may exceed length() (laps) or be negative (behind
// the seam before the first lap). project() returns the s closest to a hint, so progress along a
// horizon never jumps at the seam. lap_of(s) and wrap(s) convert back.
//
// The track is immutable after build(); every method is const and thread-safe.
#include <Eigen/Core>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "rapid/solver/error.hpp"

namespace rapid::solver {

struct TrackPoint {
  double x = 0, y = 0;  // centerline point [m]
  double w_right = 0;   // half-width to the right edge [m], > 0
  double w_left = 0;    // half-width to the left edge [m], > 0
};

struct TrackSpec {
  std::string name;
  std::vector<TrackPoint>
      points;  // in driving order; for a closed track the first point is not repeated
  bool closed = false;
  // Start line as arc length along the centerline. Default: open track: kDefaultOpenStartOffset
  // after the first point (room for a grid behind it); closed track: 0.
  std::optional<double> start_s;
  // Finish line (open tracks only). Default: the last point.
  std::optional<double> finish_s;
  int laps = 1;  // closed tracks: the finish is `laps` laps after the start line
};

// Default distance of the start line after the first point of an open track [m].
inline constexpr double kDefaultOpenStartOffset = 3.0;

// Projection of a point onto the centerline, with exact derivatives with respect to (x, y).
// What project() learnt from its window scan at a point, so that a later projection of a nearby
// point with the same hint can skip the scan (the OCP's callbacks project every agent and step at
// every trial point; the scan was most of a small solve's work). The scan keeps the sample nearest
// to the point; that sample stays the nearest while the point stays inside its Voronoi cell among
// the window's samples, which contains the disc of radius `reach` around the scanned point. Only a
// scan that did not slide its window is remembered. With or without a memo, project() returns the
// same bits. A memo belongs to one caller (one point of one problem): plain data, no sharing.
struct ProjectionMemo {
  double x = 0, y = 0, s_hint = 0;  // where the remembered scan was made, and its hint
  double best_s = 0;                // the scan's nearest sample
  double reach = -1;                // radius of the disc where best_s stays nearest; < 0: none
};

struct TrackFrame {
  double s = 0;                     // unwrapped arc length of the closest centerline point
  double e = 0;                     // signed lateral offset, + left
  double w_left = 0;                // w_left(s)
  double w_right = 0;               // w_right(s)
  Eigen::Vector2d ds_dp;            // gradient of s(x, y)
  Eigen::Matrix2d d2s_dp2;          // Hessian of s(x, y)
  Eigen::Vector2d de_dp;            // gradient of e(x, y)
  Eigen::Matrix2d d2e_dp2;          // Hessian of e(x, y)
  double dwl_ds = 0, d2wl_ds2 = 0;  // derivatives of w_left with respect to s
  double dwr_ds = 0, d2wr_ds2 = 0;  // derivatives of w_right with respect to s
  bool converged = true;  // false if the local projection failed (point far off the track)
};

// A place where the projection is not unique: the centerline's radius of curvature is below the
// half-width on the inside of the turn plus the agent radius.
struct CurvatureIssue {
  double s = 0;         // where [m]
  double radius = 0;    // radius of curvature there [m]
  double required = 0;  // inside half-width + agent radius [m]
};

struct BoundingBox {
  double x_min = 0, y_min = 0, x_max = 0, y_max = 0;
};

class Track {
 public:
  // Validates the spec (at least 4 points, finite values, positive widths, distinct consecutive
  // points, start before finish within the track, laps >= 1) and builds the spline.
  static Result<Track> build(TrackSpec spec);

  const std::string& name() const;
  const TrackSpec& spec() const;
  bool closed() const;
  double length() const;    // one lap of the centerline [m]
  double start_s() const;   // start line [m]
  double finish_s() const;  // finish line, unwrapped: closed tracks start_s + laps * length
  int laps() const;

  // Geometry at an (unwrapped) arc length.
  Eigen::Vector2d position(double s) const;
  Eigen::Vector2d tangent(double s) const;  // unit
  Eigen::Vector2d normal(double s) const;   // unit, to the left
  double heading(double s) const;           // atan2 of the tangent [rad]
  double curvature(double s) const;         // signed, + turning left [1/m]
  double width_left(double s) const;
  double width_right(double s) const;

  // Closed tracks: s mod length (in [0, length)) and the lap index floor(s / length); open tracks
  // return s unchanged and lap 0.
  double wrap(double s) const;
  int lap_of(double s) const;

  // Local projection near an unwrapped hint (a few metres around it); the result s is unwrapped
  // consistently with the hint. Cheap enough to call inside Ipopt callbacks; allocates nothing.
  TrackFrame project(double x, double y, double s_hint) const;
  // The same result, scanning only when the point left the memo's disc (or the hint changed);
  // then the memo holds the new scan.
  TrackFrame project(double x, double y, double s_hint, ProjectionMemo& memo) const;
  // Global projection over the whole centerline (closed tracks: s in [0, length)).
  TrackFrame locate(double x, double y) const;

  // Where the projection is not unique for an agent of this radius (empty if none).
  std::vector<CurvatureIssue> curvature_issues(double agent_radius) const;
  double min_radius_of_curvature() const;

  BoundingBox bounds() const;  // of the track's edges

  // Centerline sampled every `spacing` metres (for drawing and the API).
  std::vector<TrackPoint> sample(double spacing) const;

 private:
  struct Impl;
  explicit Track(std::shared_ptr<const Impl> impl);
  TrackFrame project_impl(double x, double y, double s_hint, ProjectionMemo* memo) const;
  std::shared_ptr<const Impl> impl_;  // immutable, shared between copies
};

}  // namespace rapid::solver
