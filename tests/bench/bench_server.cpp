// Benchmark of the planning daemon (`rapid serve`) as a client sees it; not a test (it asserts on
// nothing). Starts the real daemon on a free loopback port with a fresh state dir (or uses --url),
// and measures, on two-agent races (hairpin, RAPID ego vs reactive, Dubins) fed back their own
// plans (each agent's next planned state is its next snapshot):
//   http: round trip of POST /api/v1/races/{id}/plan on one keep-alive connection, and the
//         overhead = round trip - the daemon's solve_ms (daemon + transport, the solve excluded);
//   ws:   the same over the WebSocket plan exchange (/api/v1/races/{id}/stream);
//   throughput: plans per second with 1, 10, 100 concurrent races, each race its own client
//         thread and keep-alive connection, closed loop (next request when the answer arrives);
//   transport_floor: what this machine charges for the round trip alone: a forked do-nothing
//         server on loopback TCP that reads a request of a plan request's size, busy-waits the
//         http part's median solve time and answers with a plan answer's size; round trip minus
//         that pause. No daemon can have less overhead than this on the same machine.
//   via (--via URL, instead of the parts above): a balancer in front of the daemon (HAProxy with
//         deploy/haproxy.cfg); one race, plans alternating between the daemon and the balancer,
//         one keep-alive connection each: what the balancer adds per plan.
// Prints one JSON document on stdout (and --json FILE); progress on stderr. docs/bench_server.md.
//
// Usage: bench_server [--rapid PATH | --url http://127.0.0.1:PORT] [--via http://HOST:PORT]
//                     [--requests N] [--warmup N] [--duration S] [--levels 1,10,100] [--workers N]
//                     [--json FILE]
#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <signal.h>
#include <spawn.h>
#include <stdlib.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <barrier>
#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#ifndef RAPID_CLI
#define RAPID_CLI "rapid"
#endif

#include "bench_common.hpp"

namespace {

using namespace rapid::bench;

namespace websocket = beast::websocket;
using Json = nlohmann::json;
using OJson = nlohmann::ordered_json;

// ---------------------------------------------------------------------------------------------
// Clients (Boost.Beast, synchronous: one connection per thread).

class WsClient {
 public:
  WsClient(const std::string& host, unsigned short port, const std::string& target) {
    tcp::resolver resolver(ioc_);
    asio::connect(ws_.next_layer(), resolver.resolve(host, std::to_string(port)));
    ws_.next_layer().set_option(tcp::no_delay(true));
    ws_.handshake(host + ":" + std::to_string(port), target);
    ws_.text(true);
  }
  ~WsClient() {
    beast::error_code ignored;
    ws_.close(websocket::close_code::normal, ignored);
  }
  std::string exchange(const std::string& message) {
    ws_.write(asio::buffer(message));
    buffer_.clear();
    ws_.read(buffer_);
    return beast::buffers_to_string(buffer_.data());
  }

 private:
  asio::io_context ioc_;
  websocket::stream<tcp::socket> ws_{ioc_};
  beast::flat_buffer buffer_;
};

// ---------------------------------------------------------------------------------------------
// The daemon under test.

// `rapid serve` on 127.0.0.1:0 (the daemon prints the port it got: no race for a free port),
// a fresh state dir, no demo race; SIGTERM at the end. Its output goes to files in the temp dir.
class Daemon {
 public:
  bool start(const std::string& exe, int workers, Endpoint* endpoint) {
    std::string pattern = (std::filesystem::temp_directory_path() / "bench_server_XXXXXX").string();
    if (!mkdtemp(pattern.data())) return false;
    dir_ = pattern;
    const std::string out = dir_ + "/daemon.out", err = dir_ + "/daemon.log";
    std::vector<std::string> args = {"--state-dir", dir_ + "/state", "--demo", "off"};
    if (workers > 0) {
      args.push_back("--workers");
      args.push_back(std::to_string(workers));
    }
    pid_ = spawn_daemon("bench_server", exe, args, out, err, endpoint);
    return pid_ > 0;
  }

  // SIGTERM, then SIGKILL after 20 s; the temp dir goes unless `keep`.
  void stop(bool keep) {
    if (pid_ > 0) {
      const int code = terminate_daemon("bench_server", pid_);
      if (code != 0) {
        std::fprintf(stderr, "bench_server: the daemon exited with %d (log kept in %s)\n", code,
                     dir_.c_str());
        keep = true;
      }
      pid_ = -1;
    }
    if (!dir_.empty() && !keep) std::filesystem::remove_all(dir_);
    dir_.clear();
  }
  ~Daemon() { stop(false); }

 private:
  pid_t pid_ = -1;
  std::string dir_;
};

// ---------------------------------------------------------------------------------------------
// The scenario: a two-agent race driven by its own plans.

const char* kAgents[2] = {"ego", "opp"};

// One race's closed loop: the snapshot to send, and the next one from the answer. Episodes of
// `episode_steps` restart from the grid (the hairpin is open: ~14 s to the finish at 2.4 m/s).
class RaceLoop {
 public:
  RaceLoop(const Track& track, std::string race_id, int episode_steps = 100)
      : track_(track), race_id_(std::move(race_id)), episode_steps_(episode_steps) {
    restart();
  }
  const std::string& race_id() const { return race_id_; }

  // The simulator's default grid: the ego 0.5 m behind the start line on the left, the opponent
  // 1.2 m behind it on the right, both at 1 m/s.
  void restart() {
    states_[0] = track_.pose(track_.start_s - 0.5, 0.35, 1.0);
    states_[1] = track_.pose(track_.start_s - 1.7, -0.35, 1.0);
    step_ = 0;
  }

  Json request() const {
    Json states = Json::object();
    for (int k = 0; k < 2; ++k) states[kAgents[k]] = states_[k];
    return Json{{"stamp", 0.1 * static_cast<double>(stamp_)},
                {"states", std::move(states)},
                {"ego", "ego"}};
  }

  // Takes the answer's plans; returns its solve_ms and status. Throws on a malformed answer.
  double advance(const Json& answer, std::string* status) {
    *status = answer.at("status").get<std::string>();
    const double solve_ms = answer.at("solve_ms").get<double>();
    const Json& plans = answer.at("plans");
    for (int k = 0; k < 2; ++k) {
      if (plans.contains(kAgents[k]) && plans[kAgents[k]].at("states").size() > 1) {
        states_[k] = plans[kAgents[k]]["states"][1].get<std::vector<double>>();
      } else {  // no plan for this agent: constant speed and heading
        auto& x = states_[k];
        x[0] += 0.1 * x[2] * std::cos(x[3]);
        x[1] += 0.1 * x[2] * std::sin(x[3]);
      }
    }
    ++stamp_;
    bool near_finish = false;
    if (answer.contains("progress")) {
      for (const auto& [id, p] : answer["progress"].items()) {
        near_finish |= p.value("s", 0.0) > track_.finish_s - 3.0;
      }
    }
    if (++step_ >= episode_steps_ || near_finish) restart();
    return solve_ms;
  }

 private:
  const Track& track_;
  std::string race_id_;
  int episode_steps_;
  std::vector<double> states_[2];
  int step_ = 0;
  long stamp_ = 0;
};

// ---------------------------------------------------------------------------------------------
// Statistics.

OJson summary(const std::vector<double>& v) {
  if (v.empty()) return OJson{{"n", 0}};
  double sum = 0;
  for (double x : v) sum += x;
  return OJson{{"median", round3(percentile(v, 0.5))},
               {"p90", round3(percentile(v, 0.9))},
               {"p99", round3(percentile(v, 0.99))},
               {"mean", round3(sum / static_cast<double>(v.size()))},
               {"min", round3(*std::min_element(v.begin(), v.end()))},
               {"max", round3(*std::max_element(v.begin(), v.end()))},
               {"n", v.size()}};
}

// The daemon's own view, from /metrics: handling time (from the request's headers read to the
// answer ready, log append included) and solve time, summed over every planner.
struct DaemonTimes {
  double latency_s = 0, solve_s = 0;
  double count = 0;
};

DaemonTimes daemon_times(HttpClient& client) {
  DaemonTimes t;
  const Answer a = client.request(http::verb::get, "/metrics");
  std::istringstream in(a.body);
  std::string line;
  auto value = [](const std::string& l) { return std::atof(l.c_str() + l.rfind(' ') + 1); };
  while (std::getline(in, line)) {
    if (line.rfind("rapid_plan_latency_seconds_sum", 0) == 0) t.latency_s += value(line);
    if (line.rfind("rapid_plan_latency_seconds_count", 0) == 0) t.count += value(line);
    if (line.rfind("rapid_solve_seconds_sum", 0) == 0) t.solve_s += value(line);
  }
  return t;
}

OJson daemon_split(const DaemonTimes& before, const DaemonTimes& after, double client_rt_mean) {
  const double n = after.count - before.count;
  if (n <= 0) return OJson::object();
  const double handling = (after.latency_s - before.latency_s) / n * 1e3;
  const double solve = (after.solve_s - before.solve_s) / n * 1e3;
  return OJson{{"plans", n},
               {"mean_handling_ms", round3(handling)},
               {"mean_solve_ms", round3(solve)},
               {"mean_in_daemon_overhead_ms", round3(handling - solve)},
               {"mean_outside_handler_ms", round3(client_rt_mean - handling)}};
}

// ---------------------------------------------------------------------------------------------

// ---------------------------------------------------------------------------------------------
// The transport floor: a do-nothing server process on loopback TCP.

bool read_exact(int fd, char* p, std::size_t n) {
  while (n > 0) {
    const ssize_t r = ::read(fd, p, n);
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0) return false;
    p += r;
    n -= static_cast<std::size_t>(r);
  }
  return true;
}
bool write_exact(int fd, const char* p, std::size_t n) {
  while (n > 0) {
    const ssize_t r = ::write(fd, p, n);
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0) return false;
    p += r;
    n -= static_cast<std::size_t>(r);
  }
  return true;
}
// Messages: u32 length, then that many bytes.
bool send_message(int fd, const std::string& m) {
  const auto n = static_cast<std::uint32_t>(m.size());
  return write_exact(fd, reinterpret_cast<const char*>(&n), 4) && write_exact(fd, m.data(), n);
}
bool receive_message(int fd, std::string* m) {
  std::uint32_t n = 0;
  if (!read_exact(fd, reinterpret_cast<char*>(&n), 4)) return false;
  m->resize(n);
  return read_exact(fd, m->data(), n);
}

// `n` round trips (after `warmup`) of a request of `request_bytes` to a forked server that
// busy-waits `pause_ms` and answers `answer_bytes`; round trip minus the pause it measured.
OJson transport_floor(int n, int warmup, double pause_ms, std::size_t request_bytes,
                      std::size_t answer_bytes) {
  const int listener = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof addr;
  if (listener < 0 || ::bind(listener, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0 ||
      ::listen(listener, 1) != 0 ||
      ::getsockname(listener, reinterpret_cast<sockaddr*>(&addr), &len) != 0) {
    throw std::runtime_error("transport floor: cannot listen on loopback");
  }
  const pid_t child = ::fork();
  if (child < 0) throw std::runtime_error("transport floor: fork failed");
  const int one = 1;
  if (child == 0) {
    const int c = ::accept(listener, nullptr, nullptr);
    ::setsockopt(c, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    std::string request, answer(answer_bytes, 'x');
    while (receive_message(c, &request)) {
      const auto t0 = Clock::now();
      while (ms_since(t0) < pause_ms) {
      }
      const double paused = ms_since(t0);
      std::memcpy(answer.data(), &paused, sizeof paused);
      if (!send_message(c, answer)) break;
    }
    ::_exit(0);
  }
  ::close(listener);
  const int s = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (s < 0 || ::connect(s, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
    ::kill(child, SIGKILL);
    ::waitpid(child, nullptr, 0);
    throw std::runtime_error("transport floor: cannot connect");
  }
  ::setsockopt(s, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
  const std::string request(request_bytes, 'r');
  std::string answer;
  std::vector<double> floor;
  for (int k = 0; k < warmup + n; ++k) {
    const auto t0 = Clock::now();
    if (!send_message(s, request) || !receive_message(s, &answer) ||
        answer.size() < sizeof(double)) {
      break;
    }
    const double ms = ms_since(t0);
    double paused = 0;
    std::memcpy(&paused, answer.data(), sizeof paused);
    if (k >= warmup) floor.push_back(ms - paused);
    // The client's own gap between requests, as a closed loop has (parse, next state).
    const auto t1 = Clock::now();
    while (ms_since(t1) < 0.1) {
    }
  }
  ::close(s);
  ::waitpid(child, nullptr, 0);
  std::fprintf(stderr, "transport floor: round trip minus pause median %.3f ms\n",
               summary(floor).value("median", 0.0));
  return OJson{{"round_trip_minus_pause_ms", summary(floor)},
               {"pause_ms", round3(pause_ms)},
               {"request_bytes", request_bytes},
               {"answer_bytes", answer_bytes},
               {"what", "forked do-nothing TCP server on loopback, busy-waiting the pause"}};
}

struct Options {
  std::string rapid = RAPID_CLI;
  std::string url;
  std::string via;  // a balancer in front of the daemon: the `via` part only
  int requests = 500;
  int warmup = 50;
  double duration_s = 10;
  std::vector<int> levels = {1, 10, 100};
  int workers = 0;
  std::string json_file;
};

class Bench {
 public:
  Bench(const Options& o, Endpoint e) : o_(o), e_(std::move(e)), admin_(e_) {}

  void load_track() { track_ = fetch_track(admin_); }

  std::string create_race() {
    const Answer a = admin_.request(http::verb::post, "/api/v1/races", race_definition());
    if (a.status != 201) throw std::runtime_error("POST /api/v1/races: " + a.body);
    return Json::parse(a.body).at("race_id").get<std::string>();
  }
  void delete_race(const std::string& id) {
    admin_.request(http::verb::delete_, "/api/v1/races/" + id);
  }

  int workers() {
    const Answer a = admin_.request(http::verb::get, "/healthz");
    return a.status == 200 ? Json::parse(a.body).value("workers", 0) : 0;
  }

  // One connection, one race, N timed plans after the warm-up; `ws` for the WebSocket exchange.
  OJson latency(bool ws) {
    const char* name = ws ? "ws" : "http";
    RaceLoop loop(track_, create_race());
    HttpClient http_client(e_);
    std::optional<WsClient> ws_client;
    if (ws) ws_client.emplace(e_.host, e_.port, "/api/v1/races/" + loop.race_id() + "/stream");
    const std::string target = "/api/v1/races/" + loop.race_id() + "/plan";
    std::vector<double> rt, overhead, solve;
    std::map<std::string, int> statuses, errors;
    std::size_t request_bytes = 0, answer_bytes = 0;
    DaemonTimes before;
    for (int k = 0; k < o_.warmup + o_.requests; ++k) {
      if (k == o_.warmup) before = daemon_times(admin_);
      Json req = loop.request();
      if (ws) {
        req["type"] = "plan";
        req["id"] = k;
      }
      const std::string body = req.dump();
      const auto t0 = Clock::now();
      std::string text;
      int status = 200;
      if (ws) {
        text = ws_client->exchange(body);
      } else {
        Answer a = http_client.request(http::verb::post, target, body);
        status = a.status;
        text = std::move(a.body);
      }
      const double ms = ms_since(t0);
      request_bytes = body.size();
      answer_bytes = text.size();
      const Json answer = Json::parse(text);
      if (ws && answer.value("type", "") != "plan") {
        status = 0;
        ++errors[answer.contains("error") ? answer["error"].value("code", "?") : "?"];
        continue;
      }
      if (status != 200) {
        ++errors[std::to_string(status)];
        continue;
      }
      std::string plan_status;
      const double solve_ms = loop.advance(answer, &plan_status);
      if (k < o_.warmup) continue;
      ++statuses[plan_status];
      rt.push_back(ms);
      solve.push_back(solve_ms);
      overhead.push_back(ms - solve_ms);
    }
    const DaemonTimes after = daemon_times(admin_);
    delete_race(loop.race_id());
    OJson out = {{"requests", o_.requests},
                 {"warmup", o_.warmup},
                 {"overhead_ms", summary(overhead)},
                 {"round_trip_ms", summary(rt)},
                 {"solve_ms", summary(solve)},
                 {"plan_status", statuses},
                 {"errors", errors},
                 {"daemon_metrics", daemon_split(before, after, summary(rt).value("mean", 0.0))},
                 {"request_bytes", request_bytes},
                 {"answer_bytes", answer_bytes},
                 {"target_overhead_median_ms", 0.2}};
    std::fprintf(stderr,
                 "%s: overhead median %.3f ms p90 %.3f p99 %.3f; round trip median %.3f ms\n", name,
                 out["overhead_ms"].value("median", 0.0), out["overhead_ms"].value("p90", 0.0),
                 out["overhead_ms"].value("p99", 0.0), out["round_trip_ms"].value("median", 0.0));
    return out;
  }

  // One race, its plans alternating between the daemon and `via` (a balancer in front of it),
  // one keep-alive connection each, so both see the same load and the same warm start.
  OJson via_balancer(const Endpoint& via) {
    HttpClient via_admin(via);
    // An id the balancer sends to this daemon: made here, then looked up through the balancer
    // (the bench knows nothing of the balancer's hash).
    std::string id;
    for (int k = 0; k < 64 && id.empty(); ++k) {
      const std::string candidate = "bench-via-" + std::to_string(k);
      const Answer made =
          admin_.request(http::verb::put, "/api/v1/races/" + candidate, race_definition());
      if (made.status != 201 && made.status != 200) {
        throw std::runtime_error("PUT /api/v1/races/" + candidate + ": " + made.body);
      }
      if (via_admin.request(http::verb::get, "/api/v1/races/" + candidate).status == 200) {
        id = candidate;
      } else {
        delete_race(candidate);
      }
    }
    if (id.empty()) throw std::runtime_error("the balancer sends none of 64 ids to this daemon");
    RaceLoop loop(track_, id);
    HttpClient direct(e_), balanced(via);
    const std::string target = "/api/v1/races/" + id + "/plan";
    std::vector<double> rt[2], overhead[2], solve[2];
    std::map<std::string, int> errors;
    for (int k = 0; k < 2 * (o_.warmup + o_.requests); ++k) {
      const int path = k % 2;  // 0: the daemon, 1: the balancer
      const std::string body = loop.request().dump();
      const auto t0 = Clock::now();
      const Answer a = (path == 0 ? direct : balanced).request(http::verb::post, target, body);
      const double ms = ms_since(t0);
      if (a.status != 200) {
        ++errors[(path == 0 ? "direct " : "via ") + std::to_string(a.status)];
        continue;
      }
      std::string plan_status;
      const double solve_ms = loop.advance(Json::parse(a.body), &plan_status);
      if (k < 2 * o_.warmup) continue;
      rt[path].push_back(ms);
      solve[path].push_back(solve_ms);
      overhead[path].push_back(ms - solve_ms);
    }
    delete_race(id);
    auto part = [&](int p) {
      return OJson{{"round_trip_ms", summary(rt[p])},
                   {"overhead_ms", summary(overhead[p])},
                   {"solve_ms", summary(solve[p])}};
    };
    OJson out = {{"race_id", id},
                 {"requests_each", o_.requests},
                 {"warmup_each", o_.warmup},
                 {"direct", part(0)},
                 {"via", part(1)},
                 {"errors", errors}};
    const auto median = [](const OJson& j) { return j.value("median", 0.0); };
    out["added_ms"] = {
        {"round_trip_median",
         round3(median(out["via"]["round_trip_ms"]) - median(out["direct"]["round_trip_ms"]))},
        {"overhead_median",
         round3(median(out["via"]["overhead_ms"]) - median(out["direct"]["overhead_ms"]))},
        {"overhead_p90", round3(out["via"]["overhead_ms"].value("p90", 0.0) -
                                out["direct"]["overhead_ms"].value("p90", 0.0))},
        // The least of each: the cost without scheduling delays, steadier on a loaded machine.
        {"overhead_min", round3(out["via"]["overhead_ms"].value("min", 0.0) -
                                out["direct"]["overhead_ms"].value("min", 0.0))}};
    std::fprintf(stderr,
                 "via: overhead median %.3f ms direct, %.3f ms through the balancer (+%.3f)\n",
                 median(out["direct"]["overhead_ms"]), median(out["via"]["overhead_ms"]),
                 out["added_ms"].value("overhead_median", 0.0));
    return out;
  }

  // `races` concurrent closed loops for the duration.
  OJson throughput(int races) {
    std::vector<std::string> ids;
    for (int k = 0; k < races; ++k) ids.push_back(create_race());
    struct PerThread {
      std::vector<double> rt, overhead;
      std::map<std::string, long> errors;
      long ok = 0;
    };
    std::vector<PerThread> results(static_cast<std::size_t>(races));
    std::barrier start(races + 1);
    std::atomic<bool> stop{false};
    Clock::time_point t_start;
    std::vector<std::thread> threads;
    for (int k = 0; k < races; ++k) {
      threads.emplace_back([&, k] {
        PerThread& r = results[static_cast<std::size_t>(k)];
        RaceLoop loop(track_, ids[static_cast<std::size_t>(k)]);
        HttpClient client(e_);
        const std::string target = "/api/v1/races/" + loop.race_id() + "/plan";
        // Cold solves and connection set-up stay out of the window.
        auto one = [&](bool timed) {
          const std::string body = loop.request().dump();
          const auto t0 = Clock::now();
          Answer a;
          try {
            a = client.request(http::verb::post, target, body);
          } catch (const std::exception&) {
            client.close();
            if (timed) ++r.errors["transport"];
            std::this_thread::sleep_for(std::chrono::milliseconds(10));
            return;
          }
          const double ms = ms_since(t0);
          if (a.status != 200) {
            if (timed) ++r.errors[std::to_string(a.status)];
            return;
          }
          std::string status;
          const double solve_ms = loop.advance(Json::parse(a.body), &status);
          if (!timed) return;
          ++r.ok;
          r.rt.push_back(ms);
          r.overhead.push_back(ms - solve_ms);
        };
        for (int w = 0; w < 5; ++w) one(false);
        start.arrive_and_wait();
        while (!stop.load(std::memory_order_relaxed)) one(true);
      });
    }
    start.arrive_and_wait();
    t_start = Clock::now();
    const auto load_before = load_average();
    std::this_thread::sleep_for(std::chrono::duration<double>(o_.duration_s));
    stop = true;
    for (auto& t : threads) t.join();
    // The last answers arrived after the window: count the window to the last join.
    const double elapsed_s = ms_since(t_start) * 1e-3;
    for (const auto& id : ids) delete_race(id);
    std::vector<double> rt, overhead;
    std::map<std::string, long> errors;
    long ok = 0;
    for (auto& r : results) {
      ok += r.ok;
      rt.insert(rt.end(), r.rt.begin(), r.rt.end());
      overhead.insert(overhead.end(), r.overhead.begin(), r.overhead.end());
      for (const auto& [k, n] : r.errors) errors[k] += n;
    }
    const double rate = static_cast<double>(ok) / elapsed_s;
    std::fprintf(stderr, "throughput, %d races: %.1f plans/s, latency median %.2f ms p99 %.2f ms\n",
                 races, rate, percentile(rt, 0.5), percentile(rt, 0.99));
    return OJson{{"races", races},
                 {"duration_s", round3(elapsed_s)},
                 {"plans", ok},
                 {"plans_per_s", round3(rate)},
                 {"errors", errors},
                 {"latency_ms", summary(rt)},
                 {"overhead_ms", summary(overhead)},
                 {"load_average_during", load_average()},
                 {"load_average_before", load_before}};
  }

 private:
  Options o_;
  Endpoint e_;
  HttpClient admin_;
  Track track_;
};

int usage(const char* message) {
  std::fprintf(stderr,
               "bench_server: %s\nusage: bench_server [--rapid PATH | --url http://HOST:PORT] "
               "[--via http://HOST:PORT] [--requests N] [--warmup N] [--duration S] "
               "[--levels 1,10,100] [--workers N] [--json FILE]\n",
               message);
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") return usage("benchmark of rapid serve");
    if (i + 1 >= argc) return usage(("no value for " + a).c_str());
    const std::string v = argv[++i];
    if (a == "--rapid") {
      o.rapid = v;
    } else if (a == "--url") {
      o.url = v;
    } else if (a == "--via") {
      o.via = v;
    } else if (a == "--requests") {
      o.requests = std::atoi(v.c_str());
    } else if (a == "--warmup") {
      o.warmup = std::atoi(v.c_str());
    } else if (a == "--duration") {
      o.duration_s = std::atof(v.c_str());
    } else if (a == "--workers") {
      o.workers = std::atoi(v.c_str());
    } else if (a == "--json") {
      o.json_file = v;
    } else if (a == "--levels") {
      o.levels.clear();
      std::stringstream s(v);
      for (std::string item; std::getline(s, item, ',');)
        o.levels.push_back(std::atoi(item.c_str()));
    } else {
      return usage(("unknown option " + a).c_str());
    }
  }
  if (o.requests < 1 || o.warmup < 0 || !(o.duration_s > 0) ||
      std::any_of(o.levels.begin(), o.levels.end(), [](int n) { return n < 1 || n > 500; })) {
    return usage("--requests >= 1, --warmup >= 0, --duration > 0, levels in [1, 500]");
  }
  // Concurrency beyond ~1000 races/threads also needs max_races / max_connections raised.

  signal(SIGPIPE, SIG_IGN);
  OJson out;
  out["machine"] = {{"cores", std::thread::hardware_concurrency()},
                    {"load_average_start", load_average()}};
  Daemon daemon;
  Endpoint endpoint;
  if (!o.url.empty()) {
    if (!parse_url(o.url, &endpoint)) return usage("--url wants http://HOST:PORT");
  } else {
    std::fprintf(stderr, "starting %s serve\n", o.rapid.c_str());
    if (!daemon.start(o.rapid, o.workers, &endpoint)) return 1;
  }
  if (!wait_healthy(endpoint, 30000)) {
    std::fprintf(stderr, "bench_server: no /healthz from %s:%u\n", endpoint.host.c_str(),
                 endpoint.port);
    daemon.stop(true);
    return 1;
  }
  int code = 0;
  try {
    Bench bench(o, endpoint);
    bench.load_track();
    out["daemon"] = {{"url", "http://" + endpoint.host + ":" + std::to_string(endpoint.port)},
                     {"started_by_bench", o.url.empty()},
                     {"workers", bench.workers()}};
    out["scenario"] = {{"track", "hairpin"},
                       {"agents", {"ego: dubins, rapid, v_max 2.4", "opp: dubins, reactive, 2.5"}},
                       {"feedback", "each agent's next planned state; episodes of 100 steps"}};
    if (!o.via.empty()) {
      Endpoint via;
      if (!parse_url(o.via, &via)) throw std::runtime_error("--via wants http://HOST:PORT");
      std::fprintf(stderr, "via: %d plans each way after %d warm-up, alternating\n", o.requests,
                   o.warmup);
      out["via_balancer"] = bench.via_balancer(via);
      out["via_balancer"]["url"] = o.via;
    } else {
      std::fprintf(stderr, "http: %d plans after %d warm-up\n", o.requests, o.warmup);
      out["http"] = bench.latency(false);
      std::fprintf(stderr, "ws: %d plans after %d warm-up\n", o.requests, o.warmup);
      out["ws"] = bench.latency(true);
      out["transport_floor"] =
          transport_floor(o.requests, o.warmup, out["http"]["solve_ms"].value("median", 3.0),
                          out["http"].value("request_bytes", std::size_t{300}),
                          out["http"].value("answer_bytes", std::size_t{1600}));
      const double floor_ms =
          out["transport_floor"]["round_trip_minus_pause_ms"].value("median", 0.0);
      if (floor_ms > 0) {
        out["overhead_over_floor"] = {
            {"http", round3(out["http"]["overhead_ms"].value("median", 0.0) / floor_ms)},
            {"ws", round3(out["ws"]["overhead_ms"].value("median", 0.0) / floor_ms)}};
      }
      out["throughput"] = OJson::array();
      for (int races : o.levels) {
        std::fprintf(stderr, "throughput: %d races for %.0f s\n", races, o.duration_s);
        out["throughput"].push_back(bench.throughput(races));
      }
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_server: %s\n", e.what());
    code = 1;
  }
  out["machine"]["load_average_end"] = load_average();
  daemon.stop(code != 0);
  const std::string text = out.dump(2);
  std::printf("%s\n", text.c_str());
  if (!o.json_file.empty()) {
    std::ofstream f(o.json_file);
    f << text << "\n";
    if (!f) {
      std::fprintf(stderr, "bench_server: cannot write %s\n", o.json_file.c_str());
      code = 1;
    }
  }
  return code;
}
