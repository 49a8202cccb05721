#pragma once
// Prometheus metrics of the daemon (text exposition format 0.0.4). Counters and histograms are
// lock-free on the hot path; render() reads them without stopping anyone.
#include <array>
#include <atomic>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <utility>

namespace rapid::server {

class Histogram {
 public:
  static constexpr std::array<double, 14> kBounds = {0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05,
                                                     0.1,    0.2,   0.5,   1.0,   2.0,  5.0,  10.0};
  void observe(double seconds);
  void render(std::string& out, const std::string& name, const std::string& labels) const;

 private:
  std::array<std::atomic<std::uint64_t>, kBounds.size() + 1> buckets_{};
  std::atomic<std::uint64_t> count_{0};
  std::atomic<std::uint64_t> sum_ns_{0};
};

class Metrics {
 public:
  void plan_served(const std::string& planner, double latency_s, double solve_s,
                   const std::string& status, const std::string& reason);
  void http_request(int code);
  // A plan request (HTTP or WebSocket) answered with an error: its status and code.
  void plan_error(int status, const std::string& code);
  void set_races(int n) { races_ = n; }
  void set_simulations_running(int n) { sims_ = n; }
  void ws_opened() { ++ws_; }
  void ws_closed() { --ws_; }
  // Open connections (HTTP and WebSocket: those counted against limits.max_connections).
  void connection_opened() { ++connections_; }
  void connection_closed() { --connections_; }
  std::string render(int worker_restarts, std::uint64_t plans_skipped) const;

 private:
  struct PerPlanner {
    Histogram latency, solve;
  };
  mutable std::mutex mutex_;  // guards the maps' shape only (entries are created once)
  std::map<std::string, std::unique_ptr<PerPlanner>> planners_;
  std::map<std::string, std::uint64_t> status_, reason_;
  std::map<int, std::uint64_t> http_;
  std::map<std::pair<int, std::string>, std::uint64_t> plan_errors_;
  std::atomic<int> races_{0}, sims_{0}, ws_{0}, connections_{0};
};

}  // namespace rapid::server
