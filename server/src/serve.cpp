#include <signal.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <thread>

#include "config.hpp"
#include "http_server.hpp"
#include "log_context.hpp"
#include "metrics.hpp"
#include "rapid/server/serve.hpp"
#include "registry.hpp"
#include "routes.hpp"
#include "worker.hpp"
#include "worker_pool.hpp"

#ifndef RAPID_WEB_ROOT
#define RAPID_WEB_ROOT ""
#endif

namespace rapid::server {

namespace {

bool split_listen(const std::string& listen, std::string* host, unsigned short* port) {
  const auto colon = listen.rfind(':');
  if (colon == std::string::npos) return false;
  *host = listen.substr(0, colon);
  if (host->size() > 2 && host->front() == '[' && host->back() == ']') {
    *host = host->substr(1, host->size() - 2);
  }
  const std::string p = listen.substr(colon + 1);
  if (p.empty() || p.size() > 5 || p.find_first_not_of("0123456789") != std::string::npos) {
    return false;
  }
  const int value = std::stoi(p);
  if (value > 65535) return false;
  *port = static_cast<unsigned short>(value);
  return !host->empty();
}

bool is_loopback(const std::string& host) {
  return host == "localhost" || host.rfind("127.", 0) == 0 || host == "::1";
}

// The built-in demo: RAPID against reactive MPC on the hairpin, the paper's speeds.
Json demo_race() {
  return Json::parse(R"({"track": "hairpin",
    "agents": [{"id": "rapid", "model": "dubins", "v_max": 2.4, "planner": "rapid"},
               {"id": "reactive", "model": "dubins", "v_max": 2.5, "planner": "reactive"}]})");
}

// A connection holds about four descriptors (its socket and its io_context's epoll, eventfd and
// timerfd): raise the soft RLIMIT_NOFILE towards what max_connections needs (at most the hard
// limit), and say so when even that is short (connections beyond it are refused 503).
void ensure_descriptors(int max_connections) {
  rlimit limit{};
  if (getrlimit(RLIMIT_NOFILE, &limit) != 0) return;
  const rlim_t needed = static_cast<rlim_t>(4) * static_cast<rlim_t>(max_connections) + 64;
  if (limit.rlim_cur >= needed) return;
  rlimit raised = limit;
  raised.rlim_cur = limit.rlim_max == RLIM_INFINITY ? needed : std::min(needed, limit.rlim_max);
  if (raised.rlim_cur > limit.rlim_cur && setrlimit(RLIMIT_NOFILE, &raised) == 0) limit = raised;
  if (limit.rlim_cur < needed) {
    spdlog::warn(
        "open files limited to {} (RLIMIT_NOFILE): about {} connections, not max_connections {}; "
        "the rest are refused 503 (raise the limit: ulimit -n, LimitNOFILE=)",
        static_cast<unsigned long long>(limit.rlim_cur),
        static_cast<unsigned long long>((limit.rlim_cur - 64) / 4), max_connections);
  }
}

}  // namespace

int serve(const ServeOptions& options) {
  auto logger = spdlog::stderr_color_mt("rapid");
  spdlog::set_default_logger(logger);
  install_log_pattern();
  spdlog::set_level(spdlog::level::from_str(options.log_level));

  ServerConfig config;
  if (!options.config_file.empty()) {
    std::ifstream in(options.config_file);
    if (!in) {
      spdlog::critical("cannot read the config file {}", options.config_file);
      return 2;
    }
    std::stringstream text;
    text << in.rdbuf();
    auto ok = read_config_json(text.str(), &config);
    if (!ok) {
      spdlog::critical("config file {}: {} ({})", options.config_file, ok.error().message,
                       ok.error().field);
      return 2;
    }
  }
  if (!options.listen.empty()) config.listen = options.listen;
  if (!options.state_dir.empty()) config.state_dir = options.state_dir;
  if (config.state_dir.empty()) config.state_dir = default_state_dir();
  if (!options.web_root.empty()) config.web_root = options.web_root;
  if (config.web_root.empty()) config.web_root = RAPID_WEB_ROOT;
  if (options.workers) config.workers = *options.workers;
  if (options.demo) config.demo = *options.demo;
  config.token = options.token;
  if (config.token.empty()) {
    if (const char* t = std::getenv("RAPID_TOKEN"); t) config.token = t;
  }
  std::string host;
  unsigned short port = 0;
  if (!split_listen(config.listen, &host, &port)) {
    spdlog::critical("--listen wants HOST:PORT, got '{}'", config.listen);
    return 2;
  }
  if (options.protect_reads) config.protect_reads = true;
  if (config.protect_reads && config.token.empty()) {
    spdlog::critical("protect_reads needs a bearer token: --token or RAPID_TOKEN");
    return 2;
  }
  if (!is_loopback(host) && config.token.empty()) {
    spdlog::critical("listening on {} (not loopback) needs a bearer token: --token or RAPID_TOKEN",
                     host);
    return 2;
  }
  if (host == "localhost") host = "127.0.0.1";

  // Signals go to one thread only (sigwait below); every thread started from here inherits the
  // mask.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  signal(SIGPIPE, SIG_IGN);

  ensure_descriptors(config.limits.max_connections);
  Metrics metrics;
  auto registry = Registry::open(config, self_exe(), &metrics);
  if (!registry) {
    spdlog::critical("{}", registry.error().message);
    return 1;
  }
  Registry& reg = **registry;
  if (config.demo && reg.race_count() == 0) {
    auto demo = reg.create_race(demo_race(), std::string("demo"));
    if (!demo) spdlog::error("the demo race could not be created: {}", demo.error().message);
  }
  Router router(&reg, &metrics, config.web_root, config.token, config.protect_reads);
  HttpServer server(config, &router, &reg, &metrics);
  if (auto ok = server.listen(host, port); !ok) {
    spdlog::critical("{}", ok.error().message);
    return 1;
  }
  spdlog::info("state in {}; {} solver workers; dashboard from {}", config.state_dir, reg.workers(),
               config.web_root.empty() ? "(none)" : config.web_root);
  std::printf("rapid serve: listening on http://%s:%u\n", host.c_str(), server.port());
  std::fflush(stdout);

  std::thread waiter([&] {
    int sig = 0;
    sigwait(&signals, &sig);
    spdlog::info("signal {}: finishing in-flight requests, then stopping", sig);
    server.stop();
  });
  server.run();
  // run() returns when a signal stopped it; the waiter has its signal.
  waiter.join();
  reg.shutdown();
  spdlog::info("stopped cleanly");
  spdlog::shutdown();
  return 0;
}

}  // namespace rapid::server
