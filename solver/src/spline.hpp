#pragma once
// Interpolating piecewise polynomial splines of odd degree (3: C^2 cubic, 5: C^4 quintic) in one
// or more dimensions, open (end derivatives 2..(d+1)/2 set to zero, so a linear extension beyond
// the ends stays C^((d+1)/2)) or periodic. Internal helper of the track; not a public header.
//
// Each segment k stores its polynomial in the local variable tau = (t - t_k) / h_k in [0, 1].
// Knots may be non-uniform (used while building); on uniform knots evaluation is O(1).
#include <Eigen/Core>
#include <vector>

namespace rapid::solver::detail {

class Spline {
 public:
  Spline() = default;

  // knots: t_0 < ... < t_M (M segments). values: one row per interpolated point, one column per
  // dimension; open: M + 1 rows; periodic: M rows (the value at t_M is the value at t_0).
  // Returns an empty spline (segments() == 0) if the input is inconsistent or singular.
  static Spline fit(const std::vector<double>& knots, const Eigen::MatrixXd& values, int degree,
                    bool periodic);

  int segments() const { return m_; }
  int dims() const { return dim_; }
  int degree() const { return deg_; }
  bool periodic() const { return periodic_; }
  double t_begin() const { return knots_.empty() ? 0.0 : knots_.front(); }
  double t_end() const { return knots_.empty() ? 0.0 : knots_.back(); }

  // Value and derivatives 0..nd (nd <= degree) at t, written to out[m * dims() + i] for
  // derivative m of component i. Periodic splines wrap t; open splines extrapolate the end
  // polynomials. Allocates nothing.
  void eval(double t, int nd, double* out) const;

 private:
  int segment_of(double& t) const;  // wraps t for periodic splines, returns the segment index

  int deg_ = 0, dim_ = 0, m_ = 0;
  bool periodic_ = false;
  bool uniform_ = false;
  double h_uniform_ = 0;
  std::vector<double> knots_;
  std::vector<double> coef_;  // [segment][dimension][power], (deg_ + 1) per polynomial
};

}  // namespace rapid::solver::detail
