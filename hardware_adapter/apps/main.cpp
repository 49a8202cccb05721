// rapid-adapter: mocap in, plans from the daemon, waypoints out (hardware_adapter/README.md).
//
//   rapid-adapter run --config adapter.json [--log-level debug] [--log-file FILE]
//   rapid-adapter check --config adapter.json       (the configuration and the daemon)
//   rapid-adapter emergency --config adapter.json   (motors off: /emergency, and SIGUSR1 to the
//                                                    running adapter)
// Signals of a running adapter: SIGINT/SIGTERM land every controlled drone (a second one while
// landing: emergency stop); SIGUSR1 is the emergency stop.
#include <signal.h>
#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <fstream>
#include <memory>

#include <spdlog/sinks/basic_file_sink.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>
#include <CLI/CLI.hpp>

#include "rapid/adapter/config.hpp"
#include "rapid/adapter/control_loop.hpp"
#include "rapid/adapter/daemon.hpp"
#include "rapid/adapter/keepalive_sink.hpp"
#include "rapid/adapter/sim.hpp"
#ifdef RAPID_ADAPTER_HAVE_ROS
#include "ros/ros_parts.hpp"
#endif

namespace ra = rapid::adapter;
namespace rc = rapid::client;

namespace {

std::atomic<int> g_stop{0};
std::atomic<bool> g_emergency{false};

void on_stop(int) {
  g_stop.fetch_add(1);
}
void on_emergency(int) {
  g_emergency.store(true);
}

void setup_logging(const std::string& level, const std::string& file) {
  std::vector<spdlog::sink_ptr> sinks{std::make_shared<spdlog::sinks::stderr_color_sink_mt>()};
  if (!file.empty()) sinks.push_back(std::make_shared<spdlog::sinks::basic_file_sink_mt>(file));
  auto logger = std::make_shared<spdlog::logger>("adapter", sinks.begin(), sinks.end());
  logger->set_level(spdlog::level::from_str(level));
  logger->set_pattern("%Y-%m-%dT%H:%M:%S.%e %l %v");
  logger->flush_on(spdlog::level::info);
  spdlog::set_default_logger(logger);
}

int run(const ra::AdapterConfig& config) {
  rc::Client client(ra::client_options(config));
  auto setup = ra::setup_race(client, config);
  if (!setup) {
    spdlog::critical("daemon {}:{}: {}", config.host, config.port, setup.error().to_string());
    return 2;
  }
  spdlog::info("race {} on {} ({})", setup->race_id, setup->track.summary.name,
               setup->created ? "created" : "attached");

  std::unique_ptr<rapid::sim::Plant> world;
  std::unique_ptr<ra::MocapSource> source;
  std::unique_ptr<ra::WaypointSink> sink, ros_sink;
  std::unique_ptr<ra::KeepaliveSink> keepalive;  // around the crazyswarm-ros sink
  if (config.source == "sim" || config.sink == "sim") {
    world = std::make_unique<rapid::sim::Plant>(config.sim);
    ra::place_sim_drones(world.get(), config, setup->track);
  }
  if (config.source == "sim") {
    source = std::make_unique<ra::SimSource>(world.get());
  } else if (config.source == "replay") {
    std::string error;
    source = ra::ReplaySource::open(config.replay_path, &error);
    if (!source) {
      spdlog::critical("{}", error);
      return 2;
    }
  } else {
#ifdef RAPID_ADAPTER_HAVE_ROS
    source = std::make_unique<ra::ros_io::RosTfSource>(config.world_frame);
#else
    spdlog::critical("source {}: this build has no ROS support", config.source);
    return 2;
#endif
  }
  if (config.sink == "sim") {
    sink = std::make_unique<ra::SimSink>(world.get());
  } else {
#ifdef RAPID_ADAPTER_HAVE_ROS
    std::vector<std::string> frames;
    for (const auto& a : config.agents)
      if (a.controlled) frames.push_back(a.mocap_frame);
    ros_sink = std::make_unique<ra::ros_io::CrazyswarmSink>(frames);
    keepalive = std::make_unique<ra::KeepaliveSink>(ros_sink.get(), config.setpoint_keepalive_s);
#else
    spdlog::critical("sink {}: this build has no ROS support", config.sink);
    return 2;
#endif
  }

  {
    std::ofstream pid(config.pid_file);
    pid << getpid() << "\n";
  }
  struct sigaction sa {};
  sa.sa_handler = on_stop;
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
  sa.sa_handler = on_emergency;
  sigaction(SIGUSR1, &sa, nullptr);

  ra::DaemonPlanner planner(&client, setup->race_id);
  ra::WaypointSink* out = keepalive ? static_cast<ra::WaypointSink*>(keepalive.get()) : sink.get();
  ra::ControlLoop loop(config, setup->track, source.get(), out, &planner);
  loop.run(g_stop, g_emergency);
  if (keepalive) {
    spdlog::info(
        "setpoint keep-alive: {} waypoints repeated; the longest gap between the "
        "control loop's setpoints was {:.0f} ms",
        keepalive->repeats(), keepalive->longest_gap_s() * 1e3);
  }
  const auto& st = loop.stats();
  spdlog::info(
      "done ({}): {} periods, {} setpoints, plans {} ok / {} failed / {} fallback ({} rejected), "
      "{} holds, {} clamped, {} step-limited",
      ra::to_string(loop.phase()), st.periods, st.setpoints, st.plans_ok, st.plans_failed,
      st.plans_fallback, st.fallback_rejected, st.holds, st.clamped, st.step_limited);
  if (world) {
    for (const auto& [f, d] : world->drones())
      spdlog::info("sim {}: x {:.2f} y {:.2f} z {:.2f}, {} setpoints", f, d.x, d.y, d.z,
                   d.setpoints);
    spdlog::info("sim: closest pair of flying drones {:.3f} m", world->min_pair_distance_flying());
  }
  if (setup->created && config.delete_race_at_exit) client.delete_race(setup->race_id);
  std::remove(config.pid_file.c_str());
  return loop.phase() == ra::Phase::emergency ? 3 : 0;
}

int emergency(const ra::AdapterConfig& config) {
  int rc_code = 0;
  std::ifstream pid_in(config.pid_file);
  long pid = 0;
  if (pid_in >> pid && pid > 0) {
    if (kill(static_cast<pid_t>(pid), SIGUSR1) == 0) {
      spdlog::critical("emergency: SIGUSR1 sent to the adapter (pid {})", pid);
    } else {
      spdlog::error("emergency: no adapter with pid {}", pid);
      rc_code = 1;
    }
  } else {
    spdlog::warn("emergency: no pid file {}", config.pid_file);
  }
  if (config.sink == "crazyswarm-ros") {
#ifdef RAPID_ADAPTER_HAVE_ROS
    if (ra::ros_io::call_emergency(1.0)) {
      spdlog::critical("emergency: /emergency called");
    } else {
      spdlog::error("emergency: /emergency did not answer");
      rc_code = 1;
    }
#else
    spdlog::critical("emergency: this build has no ROS support: call rosservice call /emergency");
    rc_code = 1;
#endif
  }
  return rc_code;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"rapid-adapter: motion capture in, plans from rapid serve, waypoints out"};
  app.require_subcommand(1);
  std::string config_path, level = "info", log_file;
  for (auto* sub : {app.add_subcommand("run", "fly the configured race"),
                    app.add_subcommand("check", "check the configuration and the daemon"),
                    app.add_subcommand("emergency", "motors off, at once")}) {
    sub->add_option("--config", config_path, "the adapter's JSON configuration")->required();
    sub->add_option("--log-level", level, "trace, debug, info, warn, error");
    sub->add_option("--log-file", log_file, "also log to this file");
  }
  CLI11_PARSE(app, argc, argv);
  setup_logging(level, log_file);
  std::string error;
  auto config = ra::load_config(config_path, &error);
  if (!config) {
    spdlog::critical("{}", error);
    return 2;
  }
  const std::string cmd = app.get_subcommands().front()->get_name();
  const bool uses_ros = config->source == "ros-tf" || config->sink == "crazyswarm-ros";
  if (uses_ros) {
#ifdef RAPID_ADAPTER_HAVE_ROS
    if (cmd == "run") {
      ra::ros_io::init(argc, argv, "rapid_adapter");
    } else {
      ra::ros_io::init(argc, argv, "rapid_adapter_" + cmd, /*anonymous=*/true);
    }
    if (!ra::ros_io::master_up()) {
      spdlog::critical("no ROS master at $ROS_MASTER_URI (roscore, crazyswarm_server)");
      return 2;
    }
#else
    spdlog::critical("this build has no ROS support (configure with RAPID_ADAPTER_ROS=ON)");
    return 2;
#endif
  }
  if (cmd == "emergency") return emergency(*config);
  if (cmd == "check") {
    rc::Client client(ra::client_options(*config));
    auto info = client.info();
    if (!info) {
      spdlog::critical("daemon {}:{}: {}", config->host, config->port, info.error().to_string());
      return 2;
    }
    spdlog::info("configuration ok; daemon {} (api {}) answers", info->version, info->api);
    return 0;
  }
  return run(*config);
}
