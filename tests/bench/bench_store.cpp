// Micro-benchmark of the store's hot path: append_log, one committed record per call, as the
// daemon does once per plan request. Prints JSON:
//   {"append_median_us":..., "append_p99_us":..., "append_max_us":..., "records":...,
//    "body_bytes":..., "dir":"..."}
// Usage: bench_store [--records N] [--body-bytes B] [--interval-us U] [--dir DIR]
//   --interval-us: pause between appends (untimed), as the daemon appends at the plan rate;
//                  0 (default): back to back, the worst case for the WAL.
//   --dir: default a fresh temp dir, removed after; a DIR given is kept (measure a deployment's
//          disk).
#include <stdlib.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include "rapid/store/store.hpp"

int main(int argc, char** argv) {
  long records = 20000;
  long body_bytes = 1500;  // about a 2-agent plan response in JSON
  long interval_us = 0;
  std::string dir;
  for (int i = 1; i + 1 < argc; i += 2) {
    if (!std::strcmp(argv[i], "--records"))
      records = std::atol(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--body-bytes"))
      body_bytes = std::atol(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--interval-us"))
      interval_us = std::atol(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--dir"))
      dir = argv[i + 1];
    else {
      std::fprintf(stderr, "unknown option %s\n", argv[i]);
      return 2;
    }
  }
  if (records < 1 || body_bytes < 2) {
    std::fprintf(stderr, "--records >= 1, --body-bytes >= 2\n");
    return 2;
  }
  const bool temporary = dir.empty();
  if (temporary) {
    std::string pattern = (std::filesystem::temp_directory_path() / "bench_store_XXXXXX").string();
    if (!mkdtemp(pattern.data())) return 1;
    dir = pattern;
  }

  std::vector<double> us;
  {
    std::string error;
    auto store = rapid::store::Store::open(dir, &error);
    if (!store ||
        !store->put_race({"bench", "{}", 0}, &error, rapid::store::OnConflict::kReplace) ||
        !store->clear_log("bench", &error)) {
      std::fprintf(stderr, "bench_store: %s\n", error.c_str());
      return 1;
    }
    std::string body =
        "{\"d\":\"" + std::string(static_cast<std::size_t>(body_bytes) - 8, 'x') + "\"}";
    us.reserve(static_cast<std::size_t>(records));
    for (long k = 0; k < records; ++k) {
      body[6 + static_cast<std::size_t>(k) % (body.size() - 8)] = static_cast<char>('a' + k % 26);
      const auto t0 = std::chrono::steady_clock::now();
      const std::int64_t seq = store->append_log("bench", "plan", body, &error);
      const auto t1 = std::chrono::steady_clock::now();
      if (seq != k + 1) {
        std::fprintf(stderr, "bench_store: %s\n", error.c_str());
        return 1;
      }
      us.push_back(std::chrono::duration<double, std::micro>(t1 - t0).count());
      if (interval_us > 0) std::this_thread::sleep_for(std::chrono::microseconds(interval_us));
    }
  }
  if (temporary) std::filesystem::remove_all(dir);

  std::vector<double> sorted = us;
  std::sort(sorted.begin(), sorted.end());
  auto quantile = [&](double q) {
    return sorted[std::min(sorted.size() - 1, static_cast<std::size_t>(q * sorted.size()))];
  };
  std::printf(
      "{\"append_median_us\":%.2f,\"append_p99_us\":%.2f,\"append_max_us\":%.1f,\"records\":%ld,"
      "\"body_bytes\":%ld,\"interval_us\":%ld,\"dir\":\"%s\"}\n",
      quantile(0.5), quantile(0.99), sorted.back(), records, body_bytes, interval_us,
      temporary ? "(temp)" : dir.c_str());
  return 0;
}
