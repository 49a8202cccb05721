// Micro-benchmark of our interior-point solver (solver/src/ipm) over recorded corpus problems,
// alone (no Ipopt beside it): every `--every`-th problem of each corpus file, each from its
// recorded start at its own iteration cap, `--reps` times in a row with one workspace (as a
// planner re-solves); a problem's time is its fastest solve. Prints JSON:
//   {"problems":..., "solves":..., "ms_per_solve": {"median":..., "p90":..., "mean":...},
//    "by_label": {label: {"problems":..., "median_ms":...}}, "iterations":..., "checksum":"..."}
// `checksum` hashes every solve's status, iterations and the bits of x, z_L, z_U, lambda: two
// builds with the same checksum took the same steps to the same points.
// Usage: bench_ipm [--corpus DIR] [--every K] [--reps R]
#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <map>
#include <string>
#include <vector>

#include "ipm/ipm_solver.hpp"
#include "ocp_corpus.hpp"

namespace sd = rapid::solver::detail;

namespace {

struct Hash {
  std::uint64_t h = 1469598103934665603ull;  // FNV-1a
  void add(const void* p, std::size_t n) {
    const auto* b = static_cast<const unsigned char*>(p);
    for (std::size_t i = 0; i < n; ++i) h = (h ^ b[i]) * 1099511628211ull;
  }
  void add(const std::vector<double>& v) { add(v.data(), v.size() * sizeof(double)); }
};

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(q * (v.size() - 1))];
}

}  // namespace

int main(int argc, char** argv) {
  std::string folder = RAPID_CORPUS_DIR;
  int every = 10, reps = 3;
  for (int i = 1; i + 1 < argc; i += 2) {
    if (!std::strcmp(argv[i], "--corpus"))
      folder = argv[i + 1];
    else if (!std::strcmp(argv[i], "--every"))
      every = std::atoi(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--reps"))
      reps = std::atoi(argv[i + 1]);
    else {
      std::fprintf(stderr, "unknown option %s\n", argv[i]);
      return 2;
    }
  }
  auto corpus = rapid::io::load_corpus(folder, std::max(1, every));
  if (!corpus) {
    std::fprintf(stderr, "%s\n", corpus.error().message.c_str());
    return 1;
  }
  using Clock = std::chrono::steady_clock;
  sd::IpmWorkspace ws;
  sd::IpmResult res;
  Hash hash;
  std::vector<double> all;
  std::map<std::string, std::vector<double>> by;
  long iterations = 0;
  for (const auto& e : corpus->entries) {
    const sd::IpmStart start{e.start.x,      e.start.z_l, e.start.z_u,
                             e.start.lambda, e.has_duals, e.warm};
    sd::IpmOptions opt;
    opt.max_iterations = e.max_iterations;
    double best = 1e300;
    for (int r = 0; r < reps; ++r) {
      const auto t0 = Clock::now();
      sd::ipm_solve(e.problem, start, opt, ws, res);  // into the caller's result
      best = std::min(best, std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
    }
    const int status = static_cast<int>(res.status);
    hash.add(&status, sizeof status);
    hash.add(&res.iterations, sizeof res.iterations);
    hash.add(res.point.x);
    hash.add(res.point.z_l);
    hash.add(res.point.z_u);
    hash.add(res.point.lambda);
    iterations += res.iterations;
    all.push_back(best);
    for (const auto& l : e.labels) by[l].push_back(best);
  }
  double mean = 0;
  for (double t : all) mean += t;
  mean /= std::max<std::size_t>(1, all.size());
  std::printf("{\"problems\": %zu, \"solves\": %zu, \"every\": %d, \"reps\": %d,\n", all.size(),
              all.size() * reps, every, reps);
  std::printf(" \"ms_per_solve\": {\"median\": %.4f, \"p90\": %.4f, \"mean\": %.4f},\n",
              quantile(all, 0.5), quantile(all, 0.9), mean);
  std::printf(" \"by_label\": {");
  bool first = true;
  for (const auto& [l, v] : by) {
    std::printf("%s\n  \"%s\": {\"problems\": %zu, \"median_ms\": %.4f}", first ? "" : ",",
                l.c_str(), v.size(), quantile(v, 0.5));
    first = false;
  }
  std::printf("},\n \"iterations\": %ld, \"checksum\": \"%016llx\"}\n", iterations,
              static_cast<unsigned long long>(hash.h));
  return 0;
}
