// Bounded load and crash-recovery run against the planning daemon (`rapid serve`) on loopback
// (docs/load.md). It starts the real daemon on a free port with a fresh state dir and drives
// two-agent races (hairpin, RAPID ego vs reactive, Dubins; each request's states are the previous
// answer's plans one step on) open loop: every race sends at --rate Hz on its own schedule,
// whether or not its last answer has come back (up to kMaxConnsPerRace requests outstanding),
// each request with an explicit deadline_ms. Phases (--phases):
//   capacity  the largest number of races the daemon sustains (definition in kSustained);
//   steady    --fraction (0.7) x capacity for --duration (60 s): errors, latency, deadline overrun;
//   overload  --overload (1.5) x capacity: every answer must be a clean 200, 429 or 503; RSS of the
//             daemon and its workers against the steady run's;
//   recovery  back at the steady level: no error after --settle seconds;
//   crash     under the steady load, kill -9 the daemon and restart it on the same state dir:
//             every race listed, every plan answered with 200 in its race's log, in order, byte
//             for byte, SQLite's integrity_check "ok".
// Prints one JSON document on stdout (and --json FILE); progress on stderr. Benchmark mode
// asserts nothing; --check exits 1 naming every correctness property that failed (never a speed).
//
// Usage: bench_load [--rapid PATH] [--workers N] [--check] [--quick] [--phases LIST]
//                   [--capacity N] [--fraction F] [--overload F] [--duration S] [--json FILE] ...
//                   (--help lists all)
#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sqlite3.h>
#include <stdlib.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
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

using Json = nlohmann::json;
using OJson = nlohmann::ordered_json;

const Clock::time_point kOrigin = Clock::now();

double seconds_of(Clock::time_point t) {
  return std::chrono::duration<double>(t - kOrigin).count();
}

// A race may have this many requests outstanding (one connection each); the daemon's per-race
// queue (8 by default) is below it, so its 429 is reachable.
constexpr int kMaxConnsPerRace = 12;
// A send more than this share of the period after its scheduled time is late.
constexpr double kLateShare = 0.1;

const char* kSustained =
    "N races are sustained when every request scheduled in the probe window (after a warm-up "
    "that is not counted) was sent and answered 200 (no 429, 503 or transport error, no send "
    "skipped for want of a free connection) and the p99 latency is under the period (1/rate). "
    "Late sends (more than 10 % of the period after schedule: the client itself short of CPU) "
    "are reported, not part of it. Capacity: the largest N found sustained (doubling from "
    "--start, then bisection to --resolution).";

// ---------------------------------------------------------------------------------------------
// Statistics.

OJson summary(const std::vector<double>& v) {
  if (v.empty()) return OJson{{"n", 0}};
  return OJson{{"p50", round3(percentile(v, 0.5))},
               {"p90", round3(percentile(v, 0.9))},
               {"p99", round3(percentile(v, 0.99))},
               {"max", round3(*std::max_element(v.begin(), v.end()))},
               {"min", round3(*std::min_element(v.begin(), v.end()))},
               {"n", v.size()}};
}

// ---------------------------------------------------------------------------------------------
// The daemon under test and its processes.

// The solver workers are the daemon's children (`rapid worker`).
std::vector<pid_t> children_of(pid_t pid) {
  std::vector<pid_t> out;
  std::error_code ec;
  for (const auto& task :
       std::filesystem::directory_iterator("/proc/" + std::to_string(pid) + "/task", ec)) {
    std::ifstream in(task.path() / "children");
    for (long c; in >> c;) out.push_back(static_cast<pid_t>(c));
  }
  return out;
}

long rss_kib(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("VmRSS:", 0) == 0) return std::atol(line.c_str() + 6);
  }
  return 0;
}

// Running (a zombie waiting for its new parent to reap it has exited).
bool process_exists(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
  std::string stat;
  if (!std::getline(in, stat)) return false;
  const auto paren = stat.rfind(')');
  return paren != std::string::npos && paren + 2 < stat.size() && stat[paren + 2] != 'Z';
}

// `rapid serve --listen 127.0.0.1:0` on a given state dir (the daemon prints the port it got).
class Daemon {
 public:
  bool start(const std::string& exe, int workers, const std::string& state_dir,
             const std::string& log_dir, Endpoint* endpoint) {
    ++runs_;
    log_read_ = 0;
    const std::string out = log_dir + "/daemon." + std::to_string(runs_) + ".out";
    log_ = log_dir + "/daemon." + std::to_string(runs_) + ".log";
    // Debug level: the daemon logs every plan's handling time with the client's X-Request-Id.
    std::vector<std::string> args = {"--state-dir", state_dir,     "--demo",
                                     "off",         "--log-level", "debug"};
    if (workers > 0) {
      args.push_back("--workers");
      args.push_back(std::to_string(workers));
    }
    pid_ = spawn_daemon("bench_load", exe, args, out, log_, endpoint);
    return pid_ > 0;
  }

  pid_t pid() const { return pid_; }

  // The handling time of every plan the daemon logged since the last call, by request id (the
  // debug line "[req ID] POST /api/v1/races/R/plan -> STATUS (MS ms)").
  std::map<std::string, double> plan_times() {
    std::ifstream in(log_);
    in.seekg(static_cast<std::streamoff>(log_read_));
    std::map<std::string, double> out;
    std::string line;
    while (std::getline(in, line)) {
      if (in.eof()) break;  // a line still being written
      log_read_ += line.size() + 1;
      const auto req = line.find("[req ");
      const auto post = line.find("/plan -> ");
      const auto open = line.rfind(" (");
      if (req == std::string::npos || post == std::string::npos || open == std::string::npos) {
        continue;
      }
      const auto close = line.find(']', req);
      out[line.substr(req + 5, close - req - 5)] = std::atof(line.c_str() + open + 2);
    }
    return out;
  }

  // kill -9 of the daemon only; its workers see their channel close and exit (they are waited
  // for, and killed by pid if they linger).
  void kill9() {
    if (pid_ <= 0) return;
    const std::vector<pid_t> workers = children_of(pid_);
    ::kill(pid_, SIGKILL);
    ::waitpid(pid_, nullptr, 0);
    pid_ = -1;
    const auto t0 = Clock::now();
    for (pid_t w : workers) {
      while (process_exists(w) && ms_since(t0) < 5000) {
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
      }
      if (process_exists(w)) ::kill(w, SIGKILL);
    }
  }

  // SIGTERM, then SIGKILL after 20 s; the exit code (-1 if killed).
  int stop() {
    if (pid_ <= 0) return 0;
    const int code = terminate_daemon("bench_load", pid_);
    pid_ = -1;
    return code;
  }
  ~Daemon() { stop(); }

 private:
  pid_t pid_ = -1;
  int runs_ = 0;
  std::string log_;
  std::size_t log_read_ = 0;
};

// Resident memory of the daemon and its workers, sampled every 100 ms while a phase runs.
class RssSampler {
 public:
  void start(pid_t pid) {
    pid_ = pid;
    stop_ = false;
    samples_.clear();
    t0_ = Clock::now();
    thread_ = std::thread([this] {
      while (!stop_) {
        const long d = rss_kib(pid_);
        long w = 0;
        for (pid_t c : children_of(pid_)) w += rss_kib(c);
        {
          std::lock_guard lock(mutex_);
          samples_.push_back(Sample{ms_since(t0_) * 1e-3, d, w});
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
      }
    });
  }
  void stop() {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
  }
  // The samples in [from_s, to_s) since start(): maxima and one total per second.
  OJson window(double from_s, double to_s) const {
    long max_total = 0, max_daemon = 0, max_workers = 0;
    std::vector<double> each_second;
    for (const Sample& s : samples_) {
      if (s.t < from_s || s.t >= to_s) continue;
      max_daemon = std::max(max_daemon, s.daemon);
      max_workers = std::max(max_workers, s.workers);
      max_total = std::max(max_total, s.daemon + s.workers);
      if (s.t - from_s >= static_cast<double>(each_second.size())) {
        each_second.push_back(std::round((s.daemon + s.workers) / 102.4) / 10);
      }
    }
    return OJson{{"max_total_mib", round3(max_total / 1024.0)},
                 {"max_daemon_mib", round3(max_daemon / 1024.0)},
                 {"max_workers_mib", round3(max_workers / 1024.0)},
                 {"total_mib_each_second", each_second}};
  }

 private:
  struct Sample {
    double t;
    long daemon, workers;
  };
  pid_t pid_ = -1;
  Clock::time_point t0_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
  mutable std::mutex mutex_;
  std::vector<Sample> samples_;
};

// ---------------------------------------------------------------------------------------------
// A synchronous client for set-up and checks (one keep-alive connection).

// ---------------------------------------------------------------------------------------------
// The scenario (as bench_server): a two-agent race driven by its own plans.

// The race's agents (--agents N): "ego" (RAPID) and reactive MPC opponents, "opp" when there is
// one, else "opp1" .. "opp<N-1>". Set once in main before any race is made.
int g_agents = 2;
std::string agent_id(int i) {
  if (i == 0) return "ego";
  return g_agents == 2 ? "opp" : "opp" + std::to_string(i);
}

Json scenario_agents() {
  Json out = Json::array();
  for (int i = 0; i < g_agents; ++i)
    out.push_back(agent_id(i) +
                  (i == 0 ? ": dubins, rapid, v_max 2.4" : ": dubins, reactive, 2.5"));
  return out;
}

// POST /api/v1/races body: as bench_server's for 2 agents.
std::string race_body() {
  if (g_agents == 2) return race_definition();
  Json agents = Json::array();
  for (int i = 0; i < g_agents; ++i) {
    agents.push_back({{"id", agent_id(i)},
                      {"model", "dubins"},
                      {"v_max", i == 0 ? 2.4 : 2.5},
                      {"planner", i == 0 ? "rapid" : "reactive"}});
  }
  return Json{{"track", "hairpin"}, {"agents", agents}}.dump();
}

// A plan the client got a 200 for: what the crash check looks for in the race's log.
struct Served {
  long k = 0;         // the request's index in its race (stamp = k / rate)
  double send_s = 0;  // when it was written, and its answer read [s since start]
  double recv_s = 0;
  std::size_t request_hash = 0;   // of the request's JSON text as sent
  std::size_t response_hash = 0;  // of the answer's JSON, re-dumped
};

// One race across every phase: its closed-loop states, its request counter, what it was served.
struct RaceState {
  std::string id;
  std::vector<std::vector<double>> states;  // one per agent (agent_id order)
  int step = 0;
  long next_k = 0;             // the next request's index
  long applied_k = -1;         // the newest answer whose plans the states come from
  std::vector<Served> served;  // every 200, in the order received
  std::set<long> unanswered;   // requests that ended in a transport error (answer never read)

  // The grid: slot k 0.5 + 1.2 k m behind the start line, alternately 0.35 m left and right;
  // moved forward as a whole when the last slot would be less than 0.5 m into the (open) track.
  void restart(const Track& t) {
    const double last = t.start_s - 0.5 - 1.2 * (g_agents - 1);
    const double shift = std::max(0.0, 0.5 - last);
    states.resize(g_agents);
    for (int k = 0; k < g_agents; ++k)
      states[k] = t.pose(t.start_s - 0.5 - 1.2 * k + shift, k % 2 == 0 ? 0.35 : -0.35, 1.0);
    step = 0;
  }

  // The answer of request k: its plans one step on become the next snapshot (if it is the newest
  // answer; an older one that arrives late is not applied). Episodes of 100 steps, up to 3 m
  // before the finish (the hairpin is open), or with an agent 0.5 m off the track (fallback plans
  // under overload do that; states far off would be a 422) restart from the grid.
  void apply(long k, const Json& answer, const Track& t) {
    if (k <= applied_k) return;
    applied_k = k;
    const Json& plans = answer.at("plans");
    for (int a = 0; a < g_agents; ++a) {
      const std::string id = agent_id(a);
      if (plans.contains(id) && plans[id].at("states").size() > 1) {
        states[a] = plans[id]["states"][1].get<std::vector<double>>();
      } else {  // no plan for this agent: constant speed and heading
        auto& x = states[a];
        x[0] += 0.1 * x[2] * std::cos(x[3]);
        x[1] += 0.1 * x[2] * std::sin(x[3]);
      }
    }
    bool done = false;
    if (answer.contains("progress")) {
      for (const auto& [id, p] : answer["progress"].items()) {
        done |= p.value("s", 0.0) > t.finish_s - 3.0;
        done |= std::abs(p.value("e", 0.0)) > t.max_half_width + 0.5;
      }
    }
    if (++step >= 100 || done) restart(t);
  }
};

// ---------------------------------------------------------------------------------------------
// The open-loop load generator: one io_context on one thread, every race a timer and up to
// kMaxConnsPerRace keep-alive connections.

struct Outcome {
  int race = 0;
  long k = 0;
  double sched_s = 0, send_s = 0;  // since the phase's start
  double latency_ms = 0;           // request written (connect included) to answer read
  int status = 0;                  // HTTP status; 0 transport error; -1 not sent
  std::string code;                // error code, transport error kind, or "" for a plan
  std::string message;             // an error answer's message
  bool clean = true;               // an error answer: JSON {"error": {"code": ...}}
  std::string plan_status;         // 200: status of the plan
  std::string reason;
  double solve_ms = 0;
  double daemon_ms = NAN;  // the daemon's own handling time (headers read to answer ready)
};

struct PhaseSpec {
  std::string name;
  int races = 1;
  double duration_s = 10;
  double warmup_s = 0;  // answers to requests sent before this are not counted
  double rate_hz = 10;
  double deadline_ms = 100;
  double hang_ms = 5000;               // a request unanswered this long is a hang
  std::optional<double> kill_after_s;  // crash phase: kill -9 the daemon then
  std::function<void()> kill;          // ... with this
  // Overload then recovery in one run: from switch_at_s on, only the first races_after races
  // send (the others' outstanding requests still compete).
  std::optional<double> switch_at_s;
  int races_after = 0;
};

struct PhaseRun {
  std::vector<Outcome> outcomes;
  double elapsed_s = 0;
  long outstanding_at_kill = 0;
};

class LoadGenerator {
 public:
  LoadGenerator(Endpoint e, const Track& track) : e_(std::move(e)), track_(track) {}
  void set_endpoint(Endpoint e) { e_ = std::move(e); }

  PhaseRun run(const PhaseSpec& spec, std::vector<RaceState>& races) {
    asio::io_context ioc;
    tcp::resolver resolver(ioc);
    endpoints_ = resolver.resolve(e_.host, std::to_string(e_.port));
    PhaseRun out;
    stopped_ = false;
    const auto period = std::chrono::duration_cast<Clock::duration>(
        std::chrono::duration<double>(1.0 / spec.rate_hz));
    const auto t0 = Clock::now() + std::chrono::milliseconds(20);
    const auto t_end = t0 + std::chrono::duration_cast<Clock::duration>(
                                std::chrono::duration<double>(spec.duration_s));
    std::vector<std::unique_ptr<Active>> active;
    for (int r = 0; r < spec.races; ++r) {
      auto a = std::make_unique<Active>(ioc);
      a->index = r;
      a->race = &races[static_cast<std::size_t>(r)];
      a->target = "/api/v1/races/" + a->race->id + "/plan";
      // Staggered over one period, as independent clients would be.
      a->next = t0 + period * r / spec.races;
      active.push_back(std::move(a));
    }
    std::optional<Clock::time_point> t_switch;
    if (spec.switch_at_s) {
      t_switch = t0 + std::chrono::duration_cast<Clock::duration>(
                          std::chrono::duration<double>(*spec.switch_at_s));
    }
    auto since = [&](Clock::time_point t) { return std::chrono::duration<double>(t - t0).count(); };

    std::function<void(Active&)> tick = [&](Active& a) {
      a.timer.expires_at(a.next);
      a.timer.async_wait([&](beast::error_code ec) {
        if (ec || stopped_) return;
        const auto sched = a.next;
        a.next += period;
        if (sched >= t_end) return;
        if (t_switch && a.index >= spec.races_after && sched >= *t_switch) return;
        fire(a, spec, sched, since, out);
        tick(a);
      });
    };
    for (auto& a : active) tick(*a);
    asio::steady_timer end_timer(ioc), kill_timer(ioc), drain_timer(ioc);
    auto stop_all = [&] {
      stopped_ = true;
      for (auto& a : active) a->timer.cancel();
      // What is still outstanding gets until the hang limit (its stream timeout) to finish.
    };
    end_timer.expires_at(t_end);
    end_timer.async_wait([&](beast::error_code ec) {
      if (!ec) stop_all();
    });
    if (spec.kill_after_s) {
      // 2 ms after race 0's request of that tick: at least that one is in flight.
      kill_timer.expires_at(
          t0 + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(
                   std::round(*spec.kill_after_s * spec.rate_hz) / spec.rate_hz + 0.002)));
      kill_timer.async_wait([&](beast::error_code ec) {
        if (ec) return;
        for (auto& a : active) {
          for (auto& c : a->conns) out.outstanding_at_kill += c->busy;
        }
        spec.kill();
        stop_all();
        end_timer.cancel();
      });
    }
    ioc.run();
    out.elapsed_s = ms_since(t0) * 1e-3;
    // Only answers to requests sent after the warm-up count.
    out.outcomes.erase(std::remove_if(out.outcomes.begin(), out.outcomes.end(),
                                      [&](const Outcome& o) { return o.sched_s < spec.warmup_s; }),
                       out.outcomes.end());
    return out;
  }

 private:
  struct Conn {
    explicit Conn(asio::io_context& ioc) : stream(ioc) {}
    beast::tcp_stream stream;
    beast::flat_buffer buffer;
    http::request<http::string_body> req;
    http::response<http::string_body> res;
    bool busy = false;
    bool connected = false;
  };
  struct Active {
    explicit Active(asio::io_context& ioc) : ioc(ioc), timer(ioc) {}
    asio::io_context& ioc;
    asio::steady_timer timer;
    int index = 0;
    RaceState* race = nullptr;
    std::string target;
    Clock::time_point next;
    std::vector<std::unique_ptr<Conn>> conns;
  };

  template <class Since>
  void fire(Active& a, const PhaseSpec& spec, Clock::time_point sched, const Since& since,
            PhaseRun& out) {
    RaceState& race = *a.race;
    Outcome o;
    o.race = a.index;
    o.sched_s = since(sched);
    Conn* conn = nullptr;
    for (auto& c : a.conns) {
      if (!c->busy) {
        conn = c.get();
        break;
      }
    }
    if (!conn && a.conns.size() < kMaxConnsPerRace) {
      a.conns.push_back(std::make_unique<Conn>(a.ioc));
      conn = a.conns.back().get();
    }
    if (!conn) {  // kMaxConnsPerRace requests outstanding: this send is skipped
      o.status = -1;
      o.code = "not_sent";
      o.k = -1;
      o.send_s = since(Clock::now());
      out.outcomes.push_back(std::move(o));
      return;
    }
    o.k = race.next_k++;
    Json states = Json::object();
    for (int i = 0; i < g_agents; ++i) states[agent_id(i)] = race.states[i];
    const Json request = {{"stamp", static_cast<double>(o.k) / spec.rate_hz},
                          {"states", std::move(states)},
                          {"ego", "ego"},
                          {"deadline_ms", spec.deadline_ms}};
    Conn& c = *conn;
    c.busy = true;
    c.req = {http::verb::post, a.target, 11};
    c.req.set(http::field::host, e_.host);
    c.req.set(http::field::content_type, "application/json");
    c.req.keep_alive(true);
    c.req.set("X-Request-Id", race.id + "-" + std::to_string(o.k));
    c.req.body() = request.dump();
    c.req.prepare_payload();
    const std::size_t request_hash = std::hash<std::string>{}(c.req.body());
    const auto t_send = Clock::now();
    o.send_s = since(t_send);
    const auto hang = std::chrono::milliseconds(static_cast<long>(spec.hang_ms));

    auto finish = [this, &a, &c, &race, &out, t_send, request_hash](Outcome o, beast::error_code ec,
                                                                    const char* stage) {
      o.latency_ms = ms_since(t_send);
      c.busy = false;
      if (ec) {
        o.status = 0;
        o.code = ec == beast::error::timeout ? std::string("hang") : std::string(stage);
        race.unanswered.insert(o.k);
        beast::error_code ignored;
        c.stream.socket().close(ignored);
        c.connected = false;
        c.buffer.clear();
        out.outcomes.push_back(std::move(o));
        return;
      }
      o.status = static_cast<int>(c.res.result_int());
      const Json body = Json::parse(c.res.body(), nullptr, false);
      if (o.status == 200) {
        if (body.is_object() && body.contains("plans") && body.contains("status")) {
          o.plan_status = body.value("status", "");
          o.reason = body.value("reason", "");
          o.solve_ms = body.value("solve_ms", 0.0);
          race.apply(o.k, body, track_);
          race.served.push_back(Served{o.k, seconds_of(t_send), seconds_of(Clock::now()),
                                       request_hash, std::hash<std::string>{}(body.dump())});
        } else {
          o.clean = false;
          o.code = "malformed_plan";
        }
      } else {
        const bool named = body.is_object() && body.contains("error") &&
                           body["error"].is_object() && body["error"].contains("code") &&
                           body["error"]["code"].is_string();
        o.clean = named;
        o.code = named ? body["error"]["code"].get<std::string>() : std::string("unnamed");
        o.message = named ? body["error"].value("message", "") : c.res.body().substr(0, 200);
      }
      if (!c.res.keep_alive()) {
        beast::error_code ignored;
        c.stream.socket().close(ignored);
        c.connected = false;
        c.buffer.clear();
      }
      out.outcomes.push_back(std::move(o));
    };
    auto read = [&c, finish, o, hang]() mutable {
      c.res = http::response<http::string_body>{};
      c.stream.expires_after(hang);
      http::async_read(c.stream, c.buffer, c.res,
                       [finish, o](beast::error_code ec, std::size_t) mutable {
                         finish(std::move(o), ec, "read");
                       });
    };
    auto write = [&c, finish, o, read, hang]() mutable {
      c.stream.expires_after(hang);
      http::async_write(c.stream, c.req,
                        [finish, o, read](beast::error_code ec, std::size_t) mutable {
                          if (ec) return finish(std::move(o), ec, "write");
                          read();
                        });
    };
    if (c.connected) {
      write();
      return;
    }
    c.stream.expires_after(hang);
    c.stream.async_connect(
        endpoints_, [&c, finish, o, write](beast::error_code ec, const tcp::endpoint&) mutable {
          if (ec) return finish(std::move(o), ec, "connect");
          c.connected = true;
          beast::error_code ignored;
          c.stream.socket().set_option(tcp::no_delay(true), ignored);
          write();
        });
  }

  Endpoint e_;
  const Track& track_;
  tcp::resolver::results_type endpoints_;
  bool stopped_ = false;
};

// ---------------------------------------------------------------------------------------------
// A phase's figures.

struct PhaseFigures {
  long scheduled = 0, sent = 0, not_sent = 0, late = 0, ok = 0, refused = 0, transport = 0;
  long hangs = 0, unclean = 0, other_status = 0;
  double p99_ms = NAN;
  long over_margin = 0;         // 200s later than deadline + margin (at the client)
  long daemon_over_margin = 0;  // ... in the daemon (handling time, from its log)
  double max_overrun_ms = NAN;
  OJson json;
};

PhaseFigures figures(const PhaseSpec& spec, const PhaseRun& run, double margin_ms,
                     double daemon_margin_ms) {
  PhaseFigures f;
  std::vector<double> latency, overrun, error_latency, solve, daemon_ms, daemon_overrun;
  std::map<std::string, long> by_code, plan_status, reasons, transport_kinds;
  std::map<std::string, long> messages;  // error answers by message, digits left out
  const double period_ms = 1000.0 / spec.rate_hz;
  std::vector<long> errors_per_second(static_cast<std::size_t>(std::ceil(spec.duration_s)) + 1, 0);
  for (const Outcome& o : run.outcomes) {
    ++f.scheduled;
    const auto second =
        std::min(errors_per_second.size() - 1, static_cast<std::size_t>(std::max(0.0, o.sched_s)));
    if (o.status == -1) {
      ++f.not_sent;
      ++errors_per_second[second];
      continue;
    }
    ++f.sent;
    if (o.send_s - o.sched_s > kLateShare * period_ms * 1e-3) ++f.late;
    if (o.status == 0) {
      ++f.transport;
      f.hangs += o.code == "hang";
      ++transport_kinds[o.code];
      ++errors_per_second[second];
      continue;
    }
    if (o.status == 200 && o.clean) {
      ++f.ok;
      latency.push_back(o.latency_ms);
      overrun.push_back(o.latency_ms - spec.deadline_ms);
      solve.push_back(o.solve_ms);
      if (!std::isnan(o.daemon_ms)) {
        daemon_ms.push_back(o.daemon_ms);
        daemon_overrun.push_back(o.daemon_ms - spec.deadline_ms);
        if (o.daemon_ms > spec.deadline_ms + daemon_margin_ms) ++f.daemon_over_margin;
      }
      ++plan_status[o.plan_status];
      if (o.reason != "none") ++reasons[o.reason];
      if (o.latency_ms > spec.deadline_ms + margin_ms) ++f.over_margin;
      continue;
    }
    ++errors_per_second[second];
    error_latency.push_back(o.latency_ms);
    ++by_code[std::to_string(o.status) + " " + o.code];
    std::string shape = o.message;
    shape.erase(std::remove_if(shape.begin(), shape.end(),
                               [](unsigned char ch) { return std::isdigit(ch); }),
                shape.end());
    ++messages[std::to_string(o.status) + " " + shape];
    const bool refusal = (o.status == 429 && o.code == "too_many_requests") ||
                         (o.status == 503 && o.code == "overloaded");
    if (!o.clean) ++f.unclean;
    if (refusal && o.clean) {
      ++f.refused;
    } else {
      ++f.other_status;
    }
  }
  // The five latest plans, to see where their time went.
  std::vector<const Outcome*> ok200;
  for (const Outcome& o : run.outcomes) {
    if (o.status == 200 && o.clean) ok200.push_back(&o);
  }
  std::sort(ok200.begin(), ok200.end(),
            [](const Outcome* a, const Outcome* b) { return a->latency_ms > b->latency_ms; });
  OJson slowest = OJson::array();
  for (std::size_t i = 0; i < std::min<std::size_t>(5, ok200.size()); ++i) {
    const Outcome& o = *ok200[i];
    slowest.push_back(
        OJson{{"latency_ms", round3(o.latency_ms)},
              {"daemon_ms", std::isnan(o.daemon_ms) ? OJson() : OJson(round3(o.daemon_ms))},
              {"solve_ms", round3(o.solve_ms)},
              {"status", o.plan_status},
              {"reason", o.reason},
              {"sent_at_s", round3(o.send_s)}});
  }
  f.p99_ms = percentile(latency, 0.99);
  f.max_overrun_ms = overrun.empty() ? NAN : *std::max_element(overrun.begin(), overrun.end());
  const double counted_s = spec.duration_s - spec.warmup_s;
  f.json = OJson{{"races", spec.races},
                 {"offered_plans_per_s", round3(spec.races * spec.rate_hz)},
                 {"duration_s", round3(counted_s)},
                 {"warmup_s", spec.warmup_s},
                 {"deadline_ms", spec.deadline_ms},
                 {"scheduled", f.scheduled},
                 {"sent", f.sent},
                 {"late_sends", f.late},
                 {"not_sent", f.not_sent},
                 {"answered_200", f.ok},
                 {"plans_per_s", round3(static_cast<double>(f.ok) / counted_s)},
                 {"errors_by_status_code", by_code},
                 {"errors_by_message", messages},
                 {"transport_errors", transport_kinds},
                 {"unclean_answers", f.unclean},
                 {"latency_ms", summary(latency)},
                 {"deadline_overrun_ms", summary(overrun)},
                 {"over_deadline",
                  std::count_if(overrun.begin(), overrun.end(), [](double x) { return x > 0; })},
                 {"over_deadline_plus_margin", f.over_margin},
                 {"daemon_handling_ms", summary(daemon_ms)},
                 {"daemon_deadline_overrun_ms", summary(daemon_overrun)},
                 {"daemon_over_deadline_plus_margin", f.daemon_over_margin},
                 {"error_latency_ms", summary(error_latency)},
                 {"solve_ms", summary(solve)},
                 {"slowest_plans", slowest},
                 {"plan_status", plan_status},
                 {"fallback_reasons", reasons},
                 {"errors_each_second", errors_per_second}};
  return f;
}

// ---------------------------------------------------------------------------------------------
// The crash check: the races, their logs against what the clients were served, SQLite.

std::string integrity_check(const std::string& db_path) {
  sqlite3* db = nullptr;
  std::string result;
  if (sqlite3_open_v2(db_path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK) {
    result = std::string("cannot open: ") + (db ? sqlite3_errmsg(db) : "out of memory");
  } else {
    sqlite3_busy_timeout(db, 10000);
    sqlite3_stmt* s = nullptr;
    if (sqlite3_prepare_v2(db, "PRAGMA integrity_check", -1, &s, nullptr) != SQLITE_OK) {
      result = std::string("cannot prepare: ") + sqlite3_errmsg(db);
    } else {
      while (sqlite3_step(s) == SQLITE_ROW) {
        if (!result.empty()) result += "; ";
        result += reinterpret_cast<const char*>(sqlite3_column_text(s, 0));
      }
      if (result.empty()) result = std::string("no answer: ") + sqlite3_errmsg(db);
    }
    sqlite3_finalize(s);
  }
  sqlite3_close(db);
  return result;
}

// The database as the kill left it, checked on a copy (opening the original would let SQLite
// recover its WAL before the daemon does).
std::string integrity_check_copy(const std::string& state_dir, const std::string& scratch) {
  std::error_code ec;
  std::filesystem::remove_all(scratch, ec);
  std::filesystem::create_directories(scratch, ec);
  for (const char* suffix : {"", "-wal", "-shm"}) {
    const std::string from = state_dir + "/rapid.db" + suffix;
    if (std::filesystem::exists(from)) {
      std::filesystem::copy_file(from, scratch + "/rapid.db" + suffix,
                                 std::filesystem::copy_options::overwrite_existing, ec);
    }
  }
  std::string out = integrity_check(scratch + "/rapid.db");
  std::filesystem::remove_all(scratch, ec);
  return out;
}

struct LogCheck {
  long records = 0, plans = 0, served = 0, found = 0, lost = 0, corrupted = 0, misordered = 0;
  long gaps = 0, logged_not_received = 0, phantom = 0;
  std::vector<std::string> problems;  // the first few, for the message
};

// Every plan of `race` answered with 200 must be in its log (request and answer as sent, byte
// for byte up to re-dumping), once, in answer order for requests that did not overlap; the log's
// seqs run 1, 2, ...; a logged plan the client never read must be one whose answer was lost (a
// transport error: in flight at the kill).
void check_log(HttpClient& admin, const RaceState& race, double rate_hz, LogCheck* c) {
  struct Logged {
    std::int64_t seq;
    std::size_t request_hash, response_hash;
    bool matched = false;
  };
  std::map<long, Logged> by_k;
  std::int64_t expect_seq = 1;
  auto problem = [&](const std::string& text) {
    if (c->problems.size() < 8) c->problems.push_back(race.id + ": " + text);
  };
  for (std::int64_t from = 1;;) {
    const Answer a = admin.request(http::verb::get, "/api/v1/races/" + race.id + "/log?from=" +
                                                        std::to_string(from) + "&limit=2000");
    if (a.status != 200) {
      problem("GET log: " + std::to_string(a.status) + " " + a.body.substr(0, 200));
      ++c->lost;
      return;
    }
    long lines = 0;
    std::istringstream in(a.body);
    for (std::string line; std::getline(in, line);) {
      if (line.empty()) continue;
      ++lines;
      ++c->records;
      const Json rec = Json::parse(line, nullptr, false);
      if (!rec.is_object() || !rec.contains("seq")) {
        ++c->corrupted;
        problem("a log line is not a record: " + line.substr(0, 120));
        continue;
      }
      const std::int64_t seq = rec["seq"].get<std::int64_t>();
      if (seq != expect_seq) {
        ++c->gaps;
        problem("seq " + std::to_string(seq) + " where " + std::to_string(expect_seq) +
                " was expected");
      }
      expect_seq = seq + 1;
      from = seq + 1;
      if (rec.value("kind", "") != "plan") continue;
      ++c->plans;
      const double stamp = rec.at("request").value("stamp", -1.0);
      const long k = std::lround(stamp * rate_hz);
      if (by_k.count(k) != 0) {
        ++c->corrupted;
        problem("stamp " + std::to_string(stamp) + " logged twice");
      }
      by_k[k] = Logged{seq, std::hash<std::string>{}(rec["request"].dump()),
                       std::hash<std::string>{}(rec["response"].dump())};
    }
    if (lines < 2000) break;
  }
  std::vector<std::pair<const Served*, std::int64_t>> matched;
  for (const Served& s : race.served) {
    ++c->served;
    const auto it = by_k.find(s.k);
    if (it == by_k.end()) {
      ++c->lost;
      problem("the 200 answer to request " + std::to_string(s.k) + " is not in the log");
      continue;
    }
    it->second.matched = true;
    if (it->second.request_hash != s.request_hash || it->second.response_hash != s.response_hash) {
      ++c->corrupted;
      problem("request " + std::to_string(s.k) + " (seq " + std::to_string(it->second.seq) +
              ") differs from what was sent or answered");
      continue;
    }
    ++c->found;
    matched.emplace_back(&s, it->second.seq);
  }
  // Order: a plan whose answer was read before another was sent has the smaller seq.
  std::vector<std::pair<double, std::int64_t>> by_recv;
  for (const auto& [s, seq] : matched) by_recv.emplace_back(s->recv_s, seq);
  std::sort(by_recv.begin(), by_recv.end());
  std::sort(matched.begin(), matched.end(),
            [](const auto& a, const auto& b) { return a.first->send_s < b.first->send_s; });
  std::size_t i = 0;
  std::int64_t max_seq_before = 0;
  for (const auto& [s, seq] : matched) {
    while (i < by_recv.size() && by_recv[i].first < s->send_s) {
      max_seq_before = std::max(max_seq_before, by_recv[i].second);
      ++i;
    }
    if (max_seq_before >= seq) {
      ++c->misordered;
      problem("request " + std::to_string(s->k) + " (seq " + std::to_string(seq) +
              ") is logged before a plan answered earlier (seq " + std::to_string(max_seq_before) +
              ")");
    }
  }
  for (const auto& [k, l] : by_k) {
    if (l.matched) continue;
    ++c->logged_not_received;
    if (k >= race.next_k || race.unanswered.count(k) == 0) {
      ++c->phantom;
      problem("seq " + std::to_string(l.seq) + " (request " + std::to_string(k) +
              ") is logged but was never answered to a client that read its answers");
    }
  }
}

// ---------------------------------------------------------------------------------------------

struct Options {
  std::string rapid = RAPID_CLI;
  int workers = 0;
  std::string json_file;
  bool check = false;
  bool quick = false;
  bool keep = false;
  std::set<std::string> phases = {"capacity", "steady", "overload", "recovery", "crash"};
  int capacity = 0;  // given: no search
  int start = 4;
  int max_races = 300;
  double resolution = 0.1;
  double probe_s = 8, probe_warmup_s = 2;
  double fraction = 0.7, overload = 1.5;
  double duration_s = 60, overload_s = 30, recovery_s = 20, settle_s = 3, crash_after_s = 10;
  double rate_hz = 10;
  double deadline_ms = 100;
  double margin_ms = 50;
  double daemon_margin_ms = 25;
  // The share of plans that may miss deadline + margin, and of requests at 0.7x (and after the
  // recovery's settling) that may be clean 503 deadline refusals: 0, except --quick's 1 %.
  double tolerance = 0;
  double hang_ms = 5000;
};

void apply_quick(Options* o) {
  o->tolerance = 0.01;
  // Headroom: a quiet minute can measure 32 races, and 0.7x of that (all of both cores) then
  // meets the neighbours' next build. The 10-second version checks properties, not capacity.
  o->max_races = 16;
  o->probe_s = 2.5;
  o->probe_warmup_s = 0.5;
  o->resolution = 0.25;
  o->duration_s = 10;
  o->overload_s = 5;
  o->recovery_s = 6;
  o->settle_s = 2;
  o->crash_after_s = 4;
}

int usage(const char* message) {
  std::fprintf(
      stderr,
      "bench_load: %s\n"
      "usage: bench_load [--rapid PATH] [--workers N] [--json FILE] [--check] [--quick] [--keep]\n"
      "  [--agents N (2; in [2, 10]: the ego (RAPID) and N - 1 reactive MPC opponents a race)]\n"
      "  [--phases capacity,steady,overload,recovery,crash] [--capacity N (no search)]\n"
      "  [--start N (4)] [--max-races N (300)] [--resolution F (0.1)] [--probe S (8)]\n"
      "  [--probe-warmup S (2)] [--fraction F (0.7)] [--overload F (1.5)] [--duration S (60)]\n"
      "  [--overload-duration S (30)] [--recovery-duration S (20)] [--settle S (3)]\n"
      "  [--crash-after S (10)] [--rate HZ (10)] [--deadline-ms MS (100)] [--margin-ms MS (50)]\n"
      "  [--daemon-margin-ms MS (25)] [--hang-ms MS (5000)] [--tolerance SHARE (0; 0.01 quick)]\n"
      "--quick: probes of 0.5 + 2.5 s up to 16 races, 10 s steady, 5 s overload, 6 s recovery,\n"
      "crash after 4 s, --tolerance 0.01.\n",
      message);
  return 2;
}

class Run {
 public:
  explicit Run(Options o) : o_(std::move(o)) {}

  int main() {
    std::string pattern = (std::filesystem::temp_directory_path() / "bench_load_XXXXXX").string();
    if (!mkdtemp(pattern.data())) return 1;
    dir_ = pattern;
    state_dir_ = dir_ + "/state";
    out_["machine"] = {{"cores", std::thread::hardware_concurrency()},
                       {"load_average_start", load_average()}};
    std::fprintf(stderr, "bench_load: starting %s serve (state in %s)\n", o_.rapid.c_str(),
                 state_dir_.c_str());
    int code = 0;
    if (!daemon_.start(o_.rapid, o_.workers, state_dir_, dir_, &endpoint_) ||
        !wait_healthy(endpoint_, 30000)) {
      fail("start", "the daemon did not start (see its log above)");
      code = 1;
    } else {
      try {
        code = phases();
      } catch (const std::exception& e) {
        fail("bench", std::string("aborted: ") + e.what());
        code = 1;
      }
    }
    out_["machine"]["load_average_end"] = load_average();
    const int exit_code = daemon_.stop();
    if (exit_code != 0) fail("shutdown", "the daemon exited with " + std::to_string(exit_code));
    out_["checks"] = checks_;
    bool all_ok = true;
    for (const auto& c : checks_) all_ok = all_ok && c.value("ok", false);
    out_["all_checks_ok"] = all_ok;
    const std::string text = out_.dump(2);
    std::printf("%s\n", text.c_str());
    if (!o_.json_file.empty()) {
      std::ofstream f(o_.json_file);
      f << text << "\n";
      if (!f) {
        std::fprintf(stderr, "bench_load: cannot write %s\n", o_.json_file.c_str());
        code = 1;
      }
    }
    for (const auto& c : checks_) {
      if (!c.value("ok", false)) {
        std::fprintf(stderr, "bench_load: CHECK FAILED: %s: %s\n", c.value("name", "").c_str(),
                     c.value("message", "").c_str());
      }
    }
    const bool keep = o_.keep || (o_.check && !all_ok);
    if (keep) {
      std::fprintf(stderr, "bench_load: state and daemon logs kept in %s\n", dir_.c_str());
    } else {
      std::error_code ec;
      std::filesystem::remove_all(dir_, ec);
    }
    if (code != 0) return code;
    return o_.check && !all_ok ? 1 : 0;
  }

 private:
  void check(const std::string& name, bool ok, const std::string& message) {
    checks_.push_back(OJson{{"name", name}, {"ok", ok}, {"message", message}});
    std::fprintf(stderr, "bench_load: check %s: %s (%s)\n", name.c_str(), ok ? "ok" : "FAILED",
                 message.c_str());
  }
  void fail(const std::string& name, const std::string& message) { check(name, false, message); }

  void load_track() {
    HttpClient admin(endpoint_);
    track_ = fetch_track(admin);
  }

  void ensure_races(std::size_t n) {
    if (races_.size() >= n) return;
    HttpClient admin(endpoint_);
    while (races_.size() < n) {
      const Answer a = admin.request(http::verb::post, "/api/v1/races", race_body());
      if (a.status != 201) throw std::runtime_error("POST /api/v1/races: " + a.body);
      RaceState r;
      r.id = Json::parse(a.body).at("race_id").get<std::string>();
      r.restart(track_);
      races_.push_back(std::move(r));
    }
  }

  PhaseSpec spec(const std::string& name, int races, double duration_s, double warmup_s = 0) {
    PhaseSpec s;
    s.name = name;
    s.races = races;
    s.duration_s = duration_s;
    s.warmup_s = warmup_s;
    s.rate_hz = o_.rate_hz;
    s.deadline_ms = o_.deadline_ms;
    s.hang_ms = o_.hang_ms;
    return s;
  }

  // Runs a phase with the RSS sampler on: the run and the memory samples.
  PhaseRun run_sampled(LoadGenerator& gen, const PhaseSpec& s, RssSampler* rss) {
    ensure_races(static_cast<std::size_t>(s.races));
    std::fprintf(stderr, "bench_load: %s: %d races at %.0f Hz for %.1f s\n", s.name.c_str(),
                 s.races, s.rate_hz, s.duration_s);
    rss->start(daemon_.pid());
    PhaseRun run = gen.run(s, races_);
    rss->stop();
    std::this_thread::sleep_for(std::chrono::milliseconds(200));  // the daemon's log flushed
    const auto times = daemon_.plan_times();
    for (Outcome& o : run.outcomes) {
      if (o.k < 0) continue;
      const auto it =
          times.find(races_[static_cast<std::size_t>(o.race)].id + "-" + std::to_string(o.k));
      if (it != times.end()) o.daemon_ms = it->second;
    }
    return run;
  }

  PhaseFigures describe(const PhaseSpec& s, const PhaseRun& run, OJson memory,
                        const std::vector<double>& load_before) {
    PhaseFigures f = figures(s, run, o_.margin_ms, o_.daemon_margin_ms);
    f.json["rss"] = std::move(memory);
    f.json["load_average_before"] = load_before;
    f.json["load_average_after"] = load_average();
    std::fprintf(stderr,
                 "bench_load: %s: %ld/%ld answered 200, %ld refused, %ld transport, p50 %.1f "
                 "p99 %.1f max %.1f ms, %ld over deadline+margin, rss max %.1f MiB\n",
                 s.name.c_str(), f.ok, f.scheduled, f.refused, f.transport,
                 f.json["latency_ms"].value("p50", NAN), f.p99_ms,
                 f.json["latency_ms"].value("max", NAN), f.over_margin,
                 f.json["rss"].value("max_total_mib", 0.0));
    return f;
  }

  PhaseFigures run_phase(LoadGenerator& gen, const PhaseSpec& s) {
    const auto load_before = load_average();
    RssSampler rss;
    const PhaseRun run = run_sampled(gen, s, &rss);
    return describe(s, run, rss.window(0, 1e9), load_before);
  }

  // One plan of `race` on `admin`'s connection (no deadline: nothing refuses it), its 200
  // recorded like the load's (the crash check looks for it in the log).
  Answer plan_once(HttpClient& admin, RaceState& race) {
    Json states = Json::object();
    for (int i = 0; i < g_agents; ++i) states[agent_id(i)] = race.states[i];
    const long k = race.next_k++;
    const std::string body = Json{
        {"stamp", static_cast<double>(k) / o_.rate_hz},
        {"states", std::move(states)},
        {"ego", "ego"}}.dump();
    const double sent = seconds_of(Clock::now());
    Answer a;
    try {
      a = admin.request(http::verb::post, "/api/v1/races/" + race.id + "/plan", body);
    } catch (const std::exception& e) {
      race.unanswered.insert(k);
      admin.close();
      return Answer{0, e.what()};
    }
    if (a.status == 200) {
      const Json answer = Json::parse(a.body, nullptr, false);
      if (answer.is_object() && answer.contains("plans")) {
        race.apply(k, answer, track_);
        race.served.push_back(Served{k, sent, seconds_of(Clock::now()),
                                     std::hash<std::string>{}(body),
                                     std::hash<std::string>{}(answer.dump())});
      }
    }
    return a;
  }

  // The first plan of a race builds its planner (outside any deadline): done once for every
  // race before the measured phases, as any client's first request would.
  void warm_races(std::size_t n) {
    ensure_races(n);
    HttpClient admin(endpoint_);
    for (auto& r : races_) {
      if (r.next_k == 0) plan_once(admin, r);
    }
  }

  bool sustained(const PhaseFigures& f) {
    return f.ok == f.scheduled && f.p99_ms < 1000.0 / o_.rate_hz;
  }

  int capacity_search(LoadGenerator& gen) {
    OJson probes = OJson::array();
    auto probe = [&](int n, double window_s) {
      PhaseFigures f =
          run_phase(gen, spec("probe", n, o_.probe_warmup_s + window_s, o_.probe_warmup_s));
      const bool ok = sustained(f);
      probes.push_back(OJson{{"races", n},
                             {"window_s", window_s},
                             {"sustained", ok},
                             {"answered_200", f.ok},
                             {"scheduled", f.scheduled},
                             {"late_sends", f.late},
                             {"errors_by_status_code", f.json["errors_by_status_code"]},
                             {"transport_errors", f.json["transport_errors"]},
                             {"latency_ms", f.json["latency_ms"]},
                             {"plan_status", f.json["plan_status"]},
                             {"load_average_after", f.json["load_average_after"]}});
      std::fprintf(stderr, "bench_load: probe %d races: %s\n", n,
                   ok ? "sustained" : "not sustained");
      return ok;
    };
    int lo = 0, hi = 0;
    for (int n = std::max(1, o_.start);; n *= 2) {
      if (n >= o_.max_races) n = o_.max_races;
      if (!probe(n, o_.probe_s)) {
        hi = n;
        break;
      }
      lo = n;
      if (n == o_.max_races) break;
    }
    if (lo == 0 && hi > 1) {  // not even the start: search below it
      for (int n = hi / 2; n >= 1; n /= 2) {
        if (probe(n, o_.probe_s)) {
          lo = n;
          break;
        }
        hi = n;
      }
    }
    while (hi > 0 && lo > 0 && hi - lo > std::max(1.0, o_.resolution * lo)) {
      const int mid = (lo + hi) / 2;
      (probe(mid, o_.probe_s) ? lo : hi) = mid;
    }
    // A short probe can land in a quiet moment of a shared machine: the result is probed again
    // for twice as long, stepping down until it holds (at most three times).
    for (int again = 0; again < 3 && lo > 1 && !probe(lo, 2 * o_.probe_s); ++again) {
      hi = lo;
      lo = std::max(1, std::min(lo - 1, static_cast<int>(std::floor(lo * (1 - o_.resolution)))));
    }
    out_["capacity"] = OJson{{"definition", kSustained},
                             {"probe_s", o_.probe_s},
                             {"probe_warmup_s", o_.probe_warmup_s},
                             {"resolution", o_.resolution},
                             {"probes", probes},
                             {"capacity_races", lo},
                             {"capacity_plans_per_s", round3(lo * o_.rate_hz)},
                             {"first_not_sustained", hi}};
    std::fprintf(stderr, "bench_load: capacity %d races (%d not sustained)\n", lo, hi);
    return lo;
  }

  int phases() {
    load_track();
    // The daemon and its workers before any race exists: what "memory per race" is counted from.
    idle_rss_kib_ = rss_kib(daemon_.pid());
    for (pid_t c : children_of(daemon_.pid())) idle_rss_kib_ += rss_kib(c);
    HttpClient admin(endpoint_);
    const Json health = Json::parse(admin.request(http::verb::get, "/healthz").body);
    const Json info = Json::parse(admin.request(http::verb::get, "/api/v1/info").body);
    out_["daemon"] = {{"workers", health.value("workers", 0)},
                      {"limits", info.value("limits", Json::object())}};
    out_["scenario"] = {
        {"track", "hairpin"},
        {"agents", scenario_agents()},
        {"feedback", "each agent's next planned state from the newest answer; 100-step episodes"},
        {"rate_hz", o_.rate_hz},
        {"deadline_ms", o_.deadline_ms},
        {"margin_ms", o_.margin_ms},
        {"open_loop", "every race sends on its own schedule, up to " +
                          std::to_string(kMaxConnsPerRace) +
                          " requests outstanding (one connection each); a send is late when "
                          "more than 10 % of the period after its schedule"},
        {"hang_ms", o_.hang_ms}};
    out_["mode"] = {{"check", o_.check}, {"quick", o_.quick}, {"tolerance", o_.tolerance}};
    LoadGenerator gen(endpoint_, track_);

    int capacity = o_.capacity;
    if (capacity <= 0) {
      if (o_.phases.count("capacity") == 0) throw std::runtime_error("no --capacity, no search");
      capacity = capacity_search(gen);
    } else {
      out_["capacity"] = OJson{{"capacity_races", capacity}, {"given", true}};
    }
    if (capacity <= 0) {
      fail("capacity", "not even one race is sustained: no load phase can run");
      return 0;
    }
    const int steady_n = std::max(1, static_cast<int>(std::lround(o_.fraction * capacity)));
    const int overload_n =
        std::max(steady_n + 1, static_cast<int>(std::ceil(o_.overload * capacity)));
    warm_races(static_cast<std::size_t>(overload_n));
    std::optional<PhaseFigures> steady;
    if (o_.phases.count("steady")) {
      steady = run_phase(gen, spec("steady", steady_n, o_.duration_s));
      out_["steady"] = steady->json;
      out_["steady"]["fraction_of_capacity"] = o_.fraction;
      // (max RSS of the daemon and its workers in the steady run - before any race) / races.
      out_["steady"]["idle_rss_mib"] = round3(idle_rss_kib_ / 1024.0);
      out_["steady"]["memory_per_race_kib"] = round3(
          (steady->json["rss"].value("max_total_mib", 0.0) * 1024.0 - idle_rss_kib_) / steady_n);
      // Only the daemon's clean deadline refusals may be tolerated (--tolerance), never
      // anything else.
      const long strict =
          steady->transport + steady->unclean + steady->other_status + steady->not_sent;
      check("steady_no_errors", strict == 0 && steady->refused <= allowed(steady->scheduled),
            std::to_string(steady->scheduled - steady->ok) + " of " +
                std::to_string(steady->scheduled) + " requests not answered 200 at " +
                std::to_string(steady_n) +
                " races: " + steady->json["errors_by_status_code"].dump() + " " +
                steady->json["transport_errors"].dump() +
                " not sent: " + std::to_string(steady->not_sent) + "; clean 503 refusals " +
                std::to_string(steady->refused) +
                " (tolerated: " + std::to_string(allowed(steady->scheduled)) + ")");
      deadline_check("steady", *steady);
    }
    // Overload and recovery are one run: at the switch the extra races stop sending, and what
    // they left queued in the daemon competes with the recovery's requests.
    const bool over = o_.phases.count("overload") != 0, rec = o_.phases.count("recovery") != 0;
    if (over || rec) {
      const double over_s = over ? o_.overload_s : 0;
      PhaseSpec both = spec(over ? "overload" : "recovery", over ? overload_n : steady_n,
                            over_s + (rec ? o_.recovery_s : 0));
      if (over && rec) {
        both.switch_at_s = over_s;
        both.races_after = steady_n;
        both.name = "overload+recovery";
      }
      const auto load_before = load_average();
      RssSampler rss;
      const PhaseRun run = run_sampled(gen, both, &rss);
      PhaseRun first, second;
      for (const Outcome& o : run.outcomes) {
        if (o.sched_s < over_s) {
          first.outcomes.push_back(o);
        } else {
          second.outcomes.push_back(o);
          second.outcomes.back().sched_s -= over_s;
          second.outcomes.back().send_s -= over_s;
        }
      }
      if (over)
        overload(spec("overload", overload_n, over_s), first, rss.window(0, over_s), load_before,
                 steady);
      if (rec)
        recovery(spec("recovery", steady_n, o_.recovery_s), second, rss.window(over_s, 1e9),
                 load_before);
    }
    if (o_.phases.count("crash")) crash(gen, steady_n);
    return 0;
  }

  // --tolerance's share of n (rounded down): what a shared machine's stalls may cost.
  long allowed(long n) const {
    return static_cast<long>(std::floor(o_.tolerance * static_cast<double>(n)));
  }

  void deadline_check(const std::string& phase, const PhaseFigures& f) {
    check(phase + "_deadline", f.over_margin <= allowed(f.ok),
          std::to_string(f.over_margin) + " of " + std::to_string(f.ok) +
              " plans later than deadline + " + std::to_string(o_.margin_ms) +
              " ms (tolerated: " + std::to_string(allowed(f.ok)) + "); max overrun " +
              std::to_string(f.max_overrun_ms) + " ms at the client, " +
              std::to_string(f.json["daemon_deadline_overrun_ms"].value("max", NAN)) +
              " ms in the daemon");
  }

  void overload(const PhaseSpec& s, const PhaseRun& run, OJson memory,
                const std::vector<double>& load_before, const std::optional<PhaseFigures>& steady) {
    const PhaseFigures f = describe(s, run, std::move(memory), load_before);
    out_["overload"] = f.json;
    out_["overload"]["fraction_of_capacity"] = o_.overload;
    check("overload_clean", f.unclean == 0 && f.other_status == 0 && f.transport == 0,
          std::to_string(f.refused) + " clean 429/503, " + std::to_string(f.unclean) +
              " unclean, " + std::to_string(f.other_status) + " other statuses, " +
              std::to_string(f.transport) + " transport errors (" + std::to_string(f.hangs) +
              " hangs): " + f.json["errors_by_status_code"].dump());
    deadline_check("overload", f);
    if (!steady) return;
    const double base = steady->json["rss"].value("max_total_mib", 0.0);
    const double peak = f.json["rss"].value("max_total_mib", 0.0);
    const double bound = std::max(1.5 * base, base + 64.0);
    out_["overload"]["rss_bound_mib"] = round3(bound);
    check("overload_memory_bounded", peak <= bound,
          "max RSS (daemon + workers) " + std::to_string(peak) + " MiB at " +
              std::to_string(o_.overload) + "x vs " + std::to_string(base) +
              " MiB in the steady run; bound max(1.5x, +64 MiB) = " + std::to_string(bound));
  }

  void recovery(const PhaseSpec& s, const PhaseRun& run, OJson memory,
                const std::vector<double>& load_before) {
    const PhaseFigures f = describe(s, run, std::move(memory), load_before);
    long after_settle = 0;
    const auto& each = f.json["errors_each_second"];
    for (std::size_t sec = static_cast<std::size_t>(std::ceil(o_.settle_s)); sec < each.size();
         ++sec) {
      after_settle += each[sec].get<long>();
    }
    long clean_from = -1;  // the first second from which on there was no error
    for (std::size_t sec = each.size(); sec-- > 0;) {
      if (each[sec].get<long>() != 0) break;
      clean_from = static_cast<long>(sec);
    }
    out_["recovery"] = f.json;
    out_["recovery"]["settle_s"] = o_.settle_s;
    out_["recovery"]["errors_after_settle"] = after_settle;
    out_["recovery"]["clean_from_second"] = clean_from;
    long scheduled_after = 0;
    for (const Outcome& o : run.outcomes) scheduled_after += o.sched_s >= o_.settle_s;
    check("recovery",
          f.transport + f.unclean + f.other_status == 0 && after_settle <= allowed(scheduled_after),
          std::to_string(after_settle) + " errors after the first " + std::to_string(o_.settle_s) +
              " s back at " + std::to_string(s.races) +
              " races (tolerated: " + std::to_string(allowed(scheduled_after)) +
              "; errors each second: " + each.dump() + "; transport, unclean or other: " +
              std::to_string(f.transport + f.unclean + f.other_status) + ")");
    deadline_check("recovery", f);
  }

  void crash(LoadGenerator& gen, int races) {
    PhaseSpec s = spec("crash", races, o_.crash_after_s + 5);
    s.kill_after_s = o_.crash_after_s;
    s.kill = [&] {
      std::fprintf(stderr, "bench_load: crash: kill -9 %d\n", static_cast<int>(daemon_.pid()));
      daemon_.kill9();
    };
    ensure_races(static_cast<std::size_t>(races));
    std::fprintf(stderr, "bench_load: crash: %d races, kill -9 after %.1f s\n", races,
                 o_.crash_after_s);
    const PhaseRun run = gen.run(s, races_);
    long ok = 0, refused = 0, transport = 0, other = 0;
    for (const Outcome& o : run.outcomes) {
      if (o.status == 200) {
        ++ok;
      } else if (o.status == 0) {
        ++transport;
      } else if (o.status == 429 || o.status == 503) {
        ++refused;
      } else {
        ++other;
      }
    }
    OJson out = {{"races_loaded", races},
                 {"killed_after_s", o_.crash_after_s},
                 {"answered_200_before_kill", ok},
                 {"refused_before_kill", refused},
                 {"other_status_before_kill", other},
                 {"transport_errors_at_kill", transport},
                 {"requests_outstanding_at_kill", run.outstanding_at_kill},
                 {"races_created", races_.size()}};
    out["integrity_check_as_killed"] = integrity_check_copy(state_dir_, dir_ + "/db-copy");
    const auto t_restart = Clock::now();
    Endpoint e;
    bool up = daemon_.start(o_.rapid, o_.workers, state_dir_, dir_, &e) && wait_healthy(e, 30000);
    out["restart_s"] = round3(ms_since(t_restart) * 1e-3);
    if (!up) {
      fail("crash_restart", "the daemon did not come back on the same state dir");
      out_["crash"] = out;
      return;
    }
    endpoint_ = e;
    gen.set_endpoint(e);
    HttpClient admin(endpoint_);
    const Json listed = Json::parse(admin.request(http::verb::get, "/api/v1/races").body);
    std::set<std::string> present;
    for (const auto& r : listed.at("races")) present.insert(r.at("race_id").get<std::string>());
    long missing = 0;
    std::string missing_ids;
    for (const auto& r : races_) {
      if (present.count(r.id) == 0) {
        ++missing;
        if (missing_ids.size() < 200) missing_ids += r.id + " ";
      }
    }
    check("crash_races_listed", missing == 0,
          std::to_string(races_.size() - missing) + " of " + std::to_string(races_.size()) +
              " races listed after the restart" + (missing ? "; missing: " + missing_ids : ""));
    LogCheck c;
    for (const auto& r : races_) {
      if (present.count(r.id)) check_log(admin, r, o_.rate_hz, &c);
    }
    out["log"] = OJson{{"records", c.records},
                       {"plan_records", c.plans},
                       {"answered_200_all_phases", c.served},
                       {"found_intact", c.found},
                       {"lost", c.lost},
                       {"corrupted", c.corrupted},
                       {"misordered", c.misordered},
                       {"seq_gaps", c.gaps},
                       {"logged_answer_not_read", c.logged_not_received},
                       {"logged_never_sent_or_answered", c.phantom},
                       {"problems", c.problems}};
    std::string problems;
    for (const auto& p : c.problems) problems += "; " + p;
    check("crash_logs_intact",
          c.lost == 0 && c.corrupted == 0 && c.misordered == 0 && c.gaps == 0 && c.phantom == 0,
          std::to_string(c.found) + " of " + std::to_string(c.served) +
              " plans answered 200 (every phase) found intact in " + std::to_string(c.records) +
              " log records; lost " + std::to_string(c.lost) + ", corrupted " +
              std::to_string(c.corrupted) + ", misordered " + std::to_string(c.misordered) +
              ", seq gaps " + std::to_string(c.gaps) + ", logged but never answered " +
              std::to_string(c.phantom) + problems);
    const std::string integrity = integrity_check(state_dir_ + "/rapid.db");
    out["integrity_check_after_restart"] = integrity;
    check("crash_integrity",
          integrity == "ok" && out["integrity_check_as_killed"].get<std::string>() == "ok",
          "PRAGMA integrity_check: as killed '" +
              out["integrity_check_as_killed"].get<std::string>() + "', after the restart '" +
              integrity + "'");
    // Every race plans again after the restart (planners cold).
    long replanned = 0;
    std::string first_error;
    for (auto& r : races_) {
      const Answer a = plan_once(admin, r);
      if (a.status == 200) {
        ++replanned;
      } else if (first_error.empty()) {
        first_error = r.id + ": " + std::to_string(a.status) + " " + a.body.substr(0, 200);
      }
    }
    out["plans_after_restart"] = replanned;
    check("crash_races_plan_again", replanned == static_cast<long>(races_.size()),
          std::to_string(replanned) + " of " + std::to_string(races_.size()) +
              " races answered a plan after the restart" +
              (first_error.empty() ? "" : "; first failure: " + first_error));
    out_["crash"] = out;
  }

  Options o_;
  std::string dir_, state_dir_;
  Daemon daemon_;
  Endpoint endpoint_;
  Track track_;
  std::vector<RaceState> races_;
  long idle_rss_kib_ = 0;
  OJson out_;
  OJson checks_ = OJson::array();
};

std::set<std::string> split_set(const std::string& v) {
  std::set<std::string> out;
  std::stringstream s(v);
  for (std::string item; std::getline(s, item, ',');) out.insert(item);
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  // --quick first, so that explicit durations override it wherever they are.
  for (int i = 1; i < argc; ++i) {
    if (std::string(argv[i]) == "--quick") {
      o.quick = true;
      apply_quick(&o);
    }
  }
  const std::set<std::string> known_phases = {"capacity", "steady", "overload", "recovery",
                                              "crash"};
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") return usage("load and crash-recovery run of rapid serve");
    if (a == "--quick") continue;
    if (a == "--check") {
      o.check = true;
      continue;
    }
    if (a == "--keep") {
      o.keep = true;
      continue;
    }
    if (i + 1 >= argc) return usage(("no value for " + a).c_str());
    const std::string v = argv[++i];
    const double x = std::atof(v.c_str());
    if (a == "--rapid") {
      o.rapid = v;
    } else if (a == "--agents") {
      g_agents = static_cast<int>(x);
      if (g_agents != x || g_agents < 2 || g_agents > 10)
        return usage("--agents must be an integer in [2, 10]");
    } else if (a == "--workers") {
      o.workers = std::atoi(v.c_str());
    } else if (a == "--json") {
      o.json_file = v;
    } else if (a == "--phases") {
      o.phases = split_set(v);
      for (const auto& p : o.phases) {
        if (known_phases.count(p) == 0) return usage(("unknown phase " + p).c_str());
      }
    } else if (a == "--capacity") {
      o.capacity = std::atoi(v.c_str());
    } else if (a == "--start") {
      o.start = std::atoi(v.c_str());
    } else if (a == "--max-races") {
      o.max_races = std::atoi(v.c_str());
    } else if (a == "--resolution") {
      o.resolution = x;
    } else if (a == "--probe") {
      o.probe_s = x;
    } else if (a == "--probe-warmup") {
      o.probe_warmup_s = x;
    } else if (a == "--fraction") {
      o.fraction = x;
    } else if (a == "--overload") {
      o.overload = x;
    } else if (a == "--duration") {
      o.duration_s = x;
    } else if (a == "--overload-duration") {
      o.overload_s = x;
    } else if (a == "--recovery-duration") {
      o.recovery_s = x;
    } else if (a == "--settle") {
      o.settle_s = x;
    } else if (a == "--crash-after") {
      o.crash_after_s = x;
    } else if (a == "--rate") {
      o.rate_hz = x;
    } else if (a == "--deadline-ms") {
      o.deadline_ms = x;
    } else if (a == "--margin-ms") {
      o.margin_ms = x;
    } else if (a == "--tolerance") {
      o.tolerance = x;
    } else if (a == "--daemon-margin-ms") {
      o.daemon_margin_ms = x;
    } else if (a == "--hang-ms") {
      o.hang_ms = x;
    } else {
      return usage(("unknown option " + a).c_str());
    }
  }
  if (!(o.rate_hz > 0 && o.rate_hz <= 1000) || !(o.probe_s > 0) || o.probe_warmup_s < 0 ||
      !(o.duration_s > 0) || !(o.overload_s > 0) || !(o.recovery_s > o.settle_s) ||
      o.settle_s < 0 || !(o.crash_after_s > 0) || !(o.fraction > 0) || !(o.overload > 0) ||
      o.deadline_ms < 0 || o.deadline_ms > 60000 || o.margin_ms < 0 || !(o.hang_ms > 0) ||
      o.tolerance < 0 || o.tolerance > 1 || o.start < 1 || o.max_races < 1 || o.max_races > 1000 ||
      !(o.resolution > 0)) {
    return usage("values out of range");
  }
  // Up to kMaxConnsPerRace connections per race: the daemon's max_connections (512) bounds
  // races x outstanding requests; the file descriptor limit bounds ours.
  signal(SIGPIPE, SIG_IGN);
  Run run(o);
  return run.main();
}
