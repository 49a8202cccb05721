#pragma once
// Internal to rapid_io: the JSON shapes every file of ours shares.
#include <Eigen/Core>
#include <cmath>
#include <nlohmann/json.hpp>

#include "rapid/sim/stats.hpp"

namespace rapid::io::detail {

// JSON has no NaN or infinity: they become null.
inline nlohmann::json number_or_null(double v) {
  return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr);
}

inline nlohmann::json vector_json(const Eigen::VectorXd& v) {
  nlohmann::json out = nlohmann::json::array();
  for (Eigen::Index k = 0; k < v.size(); ++k) out.push_back(number_or_null(v(k)));
  return out;
}

inline nlohmann::json summary_json(const sim::Summary& s) {
  return nlohmann::json{{"count", s.count}, {"mean", s.mean}, {"std", s.std}, {"median", s.median},
                        {"p90", s.p90},     {"max", s.max},   {"min", s.min}};
}

}  // namespace rapid::io::detail
