#pragma once
// What the daemon's benchmarks (bench_server.cpp, bench_load.cpp) share: a blocking Beast HTTP
// client, the daemon's address, the daemon's launch and stop, the two-agent race they drive,
// statistics and the machine's load.
#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

extern char** environ;

namespace rapid::bench {

namespace beast = boost::beast;
namespace http = beast::http;
namespace asio = boost::asio;
using tcp = asio::ip::tcp;
using Clock = std::chrono::steady_clock;

inline double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

inline double percentile(std::vector<double> v, double q) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const double pos = q * static_cast<double>(v.size() - 1);
  const auto lo = static_cast<std::size_t>(std::floor(pos));
  const auto hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (pos - static_cast<double>(lo)) * (v[hi] - v[lo]);
}

inline double round3(double x) {
  return std::round(x * 1000.0) / 1000.0;
}

inline std::vector<double> load_average() {
  std::ifstream in("/proc/loadavg");
  double a = 0, b = 0, c = 0;
  in >> a >> b >> c;
  return {a, b, c};
}

struct Endpoint {
  std::string host = "127.0.0.1";
  unsigned short port = 0;
};

inline bool parse_url(const std::string& url, Endpoint* e) {
  std::string rest = url;
  if (rest.rfind("http://", 0) == 0) rest = rest.substr(7);
  if (const auto slash = rest.find('/'); slash != std::string::npos) rest = rest.substr(0, slash);
  const auto colon = rest.rfind(':');
  if (colon == std::string::npos) return false;
  e->host = rest.substr(0, colon);
  const int port = std::atoi(rest.c_str() + colon + 1);
  if (port <= 0 || port > 65535 || e->host.empty()) return false;
  e->port = static_cast<unsigned short>(port);
  return true;
}

struct Answer {
  int status = 0;
  std::string body;
};

class HttpClient {
 public:
  explicit HttpClient(Endpoint e) : e_(std::move(e)) {}

  Answer request(http::verb method, const std::string& target, const std::string& body = {}) {
    if (!stream_.socket().is_open()) {
      tcp::resolver resolver(ioc_);
      stream_.connect(resolver.resolve(e_.host, std::to_string(e_.port)));
      stream_.socket().set_option(tcp::no_delay(true));
    }
    http::request<http::string_body> req{method, target, 11};
    req.set(http::field::host, e_.host);
    req.keep_alive(true);
    if (!body.empty() || method == http::verb::post) {
      req.set(http::field::content_type, "application/json");
      req.body() = body;
      req.prepare_payload();
    }
    stream_.expires_after(std::chrono::seconds(60));
    http::write(stream_, req);
    http::response_parser<http::string_body> parser;
    parser.body_limit(1u << 30);
    http::read(stream_, buffer_, parser);
    auto res = parser.release();
    Answer a{static_cast<int>(res.result_int()), std::move(res.body())};
    if (!res.keep_alive()) close();
    return a;
  }

  void close() {
    beast::error_code ignored;
    stream_.socket().shutdown(tcp::socket::shutdown_both, ignored);
    stream_.socket().close(ignored);
    buffer_.clear();
  }

 private:
  Endpoint e_;
  asio::io_context ioc_;
  beast::tcp_stream stream_{ioc_};
  beast::flat_buffer buffer_;
};

inline std::string race_definition() {
  return R"({"track": "hairpin",
    "agents": [{"id": "ego", "model": "dubins", "v_max": 2.4, "planner": "rapid"},
               {"id": "opp", "model": "dubins", "v_max": 2.5, "planner": "reactive"}]})";
}

// The race's track as GET /api/v1/tracks/hairpin gives it, enough to place agents on it.
struct Track {
  std::vector<double> s;
  std::vector<std::array<double, 2>> centerline;
  double start_s = 0, finish_s = 0;
  double max_half_width = 1;  // the widest side of the track [m]

  // [px, py, v, theta] at arc length `at`, `lateral` to the left of the centerline.
  std::vector<double> pose(double at, double lateral, double v) const {
    std::size_t k = static_cast<std::size_t>(std::lower_bound(s.begin(), s.end(), at) - s.begin());
    k = std::clamp<std::size_t>(k, 1, s.size() - 1);
    const auto& a = centerline[k - 1];
    const auto& b = centerline[k];
    const double th = std::atan2(b[1] - a[1], b[0] - a[0]);
    const double f = (at - s[k - 1]) / std::max(1e-9, s[k] - s[k - 1]);
    const double x = a[0] + f * (b[0] - a[0]), y = a[1] + f * (b[1] - a[1]);
    return {x - lateral * std::sin(th), y + lateral * std::cos(th), v, th};
  }
};

// Throws std::runtime_error when the daemon does not give it.
inline Track fetch_track(HttpClient& client, const std::string& name = "hairpin") {
  const Answer a = client.request(http::verb::get, "/api/v1/tracks/" + name);
  if (a.status != 200) throw std::runtime_error("GET /api/v1/tracks/" + name + ": " + a.body);
  const auto t = nlohmann::json::parse(a.body);
  Track track;
  track.s = t.at("s").get<std::vector<double>>();
  for (const auto& p : t.at("centerline")) track.centerline.push_back({p[0], p[1]});
  track.start_s = t.at("start_s").get<double>();
  track.finish_s = t.at("finish_s").get<double>();
  for (const char* side : {"w_left", "w_right"}) {
    for (const auto& w : t.at(side))
      track.max_half_width = std::max(track.max_half_width, w.get<double>());
  }
  return track;
}

inline std::string slurp(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// `exe serve --listen 127.0.0.1:0 ARGS...` (the daemon prints the port it got: no race for a free
// port), stdout to `out`, stderr to `err`; waits up to 30 s for the port. Returns the pid, or -1
// (said on stderr, prefixed by `tool`) when it could not start or exited first.
inline pid_t spawn_daemon(const char* tool, const std::string& exe,
                          const std::vector<std::string>& args, const std::string& out,
                          const std::string& err, Endpoint* endpoint) {
  std::vector<std::string> all = {exe, "serve", "--listen", "127.0.0.1:0"};
  all.insert(all.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& a : all) argv.push_back(a.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 1, out.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_addopen(&actions, 2, err.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  pid_t pid = -1;
  const int rc = posix_spawn(&pid, exe.c_str(), &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) {
    std::fprintf(stderr, "%s: cannot start %s: %s\n", tool, exe.c_str(), std::strerror(rc));
    return -1;
  }
  const auto t0 = Clock::now();
  const std::string marker = "listening on ";
  while (ms_since(t0) < 30000) {
    int status = 0;
    if (::waitpid(pid, &status, WNOHANG) == pid) {
      std::fprintf(stderr, "%s: the daemon exited at start; its log (%s):\n%s\n", tool, err.c_str(),
                   slurp(err).c_str());
      return -1;
    }
    const std::string text = slurp(out);
    if (const auto at = text.find(marker);
        at != std::string::npos && text.find('\n', at) != std::string::npos) {
      const auto from = at + marker.size();
      if (parse_url(text.substr(from, text.find('\n', at) - from), endpoint)) return pid;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  std::fprintf(stderr, "%s: the daemon printed no port in 30 s\n", tool);
  ::kill(pid, SIGKILL);
  ::waitpid(pid, nullptr, 0);
  return -1;
}

// SIGTERM, then SIGKILL after 20 s. Returns the exit code, -1 when it had to be killed.
inline int terminate_daemon(const char* tool, pid_t pid) {
  ::kill(pid, SIGTERM);
  const auto t0 = Clock::now();
  int status = 0;
  while (::waitpid(pid, &status, WNOHANG) == 0) {
    if (ms_since(t0) > 20000) {
      std::fprintf(stderr, "%s: the daemon ignored SIGTERM for 20 s: SIGKILL\n", tool);
      ::kill(pid, SIGKILL);
      ::waitpid(pid, &status, 0);
      return -1;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

inline bool wait_healthy(const Endpoint& e, double timeout_ms) {
  const auto t0 = Clock::now();
  while (ms_since(t0) < timeout_ms) {
    try {
      HttpClient c(e);
      if (c.request(http::verb::get, "/healthz").status == 200) return true;
    } catch (const std::exception&) {
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return false;
}

}  // namespace rapid::bench
