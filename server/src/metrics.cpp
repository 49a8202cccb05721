#include "metrics.hpp"

#include <cstdio>

namespace rapid::server {

void Histogram::observe(double seconds) {
  std::size_t k = 0;
  while (k < kBounds.size() && seconds > kBounds[k]) ++k;
  ++buckets_[k];
  ++count_;
  sum_ns_ += static_cast<std::uint64_t>(seconds * 1e9);
}

void Histogram::render(std::string& out, const std::string& name, const std::string& labels) const {
  std::uint64_t cumulative = 0;
  char line[256];
  const std::string sep = labels.empty() ? "" : ",";
  for (std::size_t k = 0; k <= kBounds.size(); ++k) {
    cumulative += buckets_[k].load();
    if (k < kBounds.size()) {
      std::snprintf(line, sizeof line, "%s_bucket{%s%sle=\"%g\"} %llu\n", name.c_str(),
                    labels.c_str(), sep.c_str(), kBounds[k],
                    static_cast<unsigned long long>(cumulative));
    } else {
      std::snprintf(line, sizeof line, "%s_bucket{%s%sle=\"+Inf\"} %llu\n", name.c_str(),
                    labels.c_str(), sep.c_str(), static_cast<unsigned long long>(cumulative));
    }
    out += line;
  }
  const std::string braces = labels.empty() ? "" : "{" + labels + "}";
  std::snprintf(line, sizeof line, "%s_sum%s %.9f\n%s_count%s %llu\n", name.c_str(), braces.c_str(),
                sum_ns_.load() * 1e-9, name.c_str(), braces.c_str(),
                static_cast<unsigned long long>(count_.load()));
  out += line;
}

void Metrics::plan_served(const std::string& planner, double latency_s, double solve_s,
                          const std::string& status, const std::string& reason) {
  PerPlanner* p;
  {
    std::lock_guard lock(mutex_);
    auto& slot = planners_[planner];
    if (!slot) slot = std::make_unique<PerPlanner>();
    p = slot.get();
    ++status_[status];
    if (reason != "none") ++reason_[reason];
  }
  p->latency.observe(latency_s);
  p->solve.observe(solve_s);
}

void Metrics::http_request(int code) {
  std::lock_guard lock(mutex_);
  ++http_[code];
}

void Metrics::plan_error(int status, const std::string& code) {
  std::lock_guard lock(mutex_);
  ++plan_errors_[{status, code}];
}

std::string Metrics::render(int worker_restarts, std::uint64_t plans_skipped) const {
  std::string out;
  std::lock_guard lock(mutex_);
  out += "# HELP rapid_plan_latency_seconds Plan request handling time (HTTP or WebSocket).\n";
  out += "# TYPE rapid_plan_latency_seconds histogram\n";
  for (const auto& [planner, p] : planners_) {
    p->latency.render(out, "rapid_plan_latency_seconds", "planner=\"" + planner + "\"");
  }
  out += "# HELP rapid_solve_seconds The planner's own solve time per plan.\n";
  out += "# TYPE rapid_solve_seconds histogram\n";
  for (const auto& [planner, p] : planners_) {
    p->solve.render(out, "rapid_solve_seconds", "planner=\"" + planner + "\"");
  }
  out += "# HELP rapid_plan_status_total Plans served by status.\n";
  out += "# TYPE rapid_plan_status_total counter\n";
  for (const auto& [s, n] : status_) {
    out += "rapid_plan_status_total{status=\"" + s + "\"} " + std::to_string(n) + "\n";
  }
  out += "# HELP rapid_plan_fallback_total Fallback plans served by reason.\n";
  out += "# TYPE rapid_plan_fallback_total counter\n";
  for (const auto& [r, n] : reason_) {
    out += "rapid_plan_fallback_total{reason=\"" + r + "\"} " + std::to_string(n) + "\n";
  }
  out +=
      "# HELP rapid_plan_errors_total Plan requests (HTTP or WebSocket) answered with an error, "
      "by status and code (429/503: refused under load).\n";
  out += "# TYPE rapid_plan_errors_total counter\n";
  for (const auto& [key, n] : plan_errors_) {
    out += "rapid_plan_errors_total{status=\"" + std::to_string(key.first) + "\",code=\"" +
           key.second + "\"} " + std::to_string(n) + "\n";
  }
  out += "# HELP rapid_http_requests_total HTTP requests answered by status code.\n";
  out += "# TYPE rapid_http_requests_total counter\n";
  for (const auto& [c, n] : http_) {
    out +=
        "rapid_http_requests_total{code=\"" + std::to_string(c) + "\"} " + std::to_string(n) + "\n";
  }
  out += "# HELP rapid_races Races defined.\n# TYPE rapid_races gauge\nrapid_races " +
         std::to_string(races_.load()) + "\n";
  out +=
      "# HELP rapid_simulations_running Simulations running.\n"
      "# TYPE rapid_simulations_running gauge\nrapid_simulations_running " +
      std::to_string(sims_.load()) + "\n";
  out +=
      "# HELP rapid_ws_connections Open WebSocket connections.\n"
      "# TYPE rapid_ws_connections gauge\nrapid_ws_connections " +
      std::to_string(ws_.load()) + "\n";
  out +=
      "# HELP rapid_connections Open connections (HTTP and WebSocket), counted against "
      "limits.max_connections.\n"
      "# TYPE rapid_connections gauge\nrapid_connections " +
      std::to_string(connections_.load()) + "\n";
  out +=
      "# HELP rapid_worker_restarts_total Solver worker processes (Ipopt races) respawned.\n"
      "# TYPE rapid_worker_restarts_total counter\nrapid_worker_restarts_total " +
      std::to_string(worker_restarts) + "\n";
  out +=
      "# HELP rapid_worker_skipped_plans_total Plans given up on unsolved, answered 503 (not "
      "started by deadline + margin), by the daemon's solve threads or an Ipopt worker.\n"
      "# TYPE rapid_worker_skipped_plans_total counter\nrapid_worker_skipped_plans_total " +
      std::to_string(plans_skipped) + "\n";
  return out;
}

}  // namespace rapid::server
