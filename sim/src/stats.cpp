#include "rapid/sim/stats.hpp"

#include <algorithm>
#include <cmath>

namespace rapid::sim {

namespace {
// Linear interpolation between order statistics at rank q * (n - 1) (numpy's default).
double percentile(const std::vector<double>& sorted, double q) {
  const double rank = q * static_cast<double>(sorted.size() - 1);
  const auto lo = static_cast<std::size_t>(std::floor(rank));
  const std::size_t hi = std::min(lo + 1, sorted.size() - 1);
  const double frac = rank - static_cast<double>(lo);
  return sorted[lo] + frac * (sorted[hi] - sorted[lo]);
}
}  // namespace

Summary summarize(std::vector<double> samples) {
  Summary out;
  if (samples.empty()) return out;
  std::sort(samples.begin(), samples.end());
  const double n = static_cast<double>(samples.size());
  double sum = 0;
  for (double v : samples) sum += v;
  const double mean = sum / n;
  double sq = 0;
  for (double v : samples) sq += (v - mean) * (v - mean);
  out.count = static_cast<int>(samples.size());
  out.mean = mean;
  out.std = std::sqrt(sq / n);
  out.median = percentile(samples, 0.5);
  out.p90 = percentile(samples, 0.9);
  out.p99 = percentile(samples, 0.99);
  out.min = samples.front();
  out.max = samples.back();
  return out;
}

}  // namespace rapid::sim
