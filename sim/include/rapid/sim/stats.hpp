#pragma once
// Summary statistics of samples (solve times).
#include <vector>

namespace rapid::sim {

struct Summary {
  int count = 0;
  double mean = 0, std = 0, median = 0, p90 = 0, p99 = 0, max = 0, min = 0;
};

// Population std; percentiles by linear interpolation between order statistics. Empty -> zeros.
Summary summarize(std::vector<double> samples);

}  // namespace rapid::sim
