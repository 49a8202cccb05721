// The adapter through ROS: a real roscore started here, the rospy stand-in for crazyswarm_server
// (hardware_adapter/ros/crazyswarm_standin.py, Debian's /usr/bin/python3: /tf at 100 Hz from its
// own dynamics, /cfN/cmd_position, takeoff, land, notify_setpoints_stop, /emergency), the real
// daemon, and rapid-adapter with the ros-tf source and the crazyswarm-ros sink: a three-drone race
// end to end, then the mocap publisher stopped and the daemon stopped mid-race.
#include <doctest/doctest.h>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <set>
#include <sstream>
#include <thread>

#include <nlohmann/json.hpp>

#include "testing/local_daemon.hpp"

namespace rc = rapid::client;
using nlohmann::json;
using namespace std::chrono_literals;

namespace {

std::string g_dir;

pid_t spawn(const std::vector<std::string>& args, const std::string& log) {
  std::vector<std::string> a = args;
  std::vector<char*> argv;
  for (auto& s : a) argv.push_back(s.data());
  argv.push_back(nullptr);
  pid_t pid = fork();
  if (pid == 0) {
    setpgid(0, 0);  // its own group: roscore's children go with it
    FILE* f = std::fopen(log.c_str(), "w");
    if (f) {
      dup2(fileno(f), 1);
      dup2(fileno(f), 2);
    }
    execv(argv[0], argv.data());
    _exit(127);
  }
  return pid;
}

void stop(pid_t pid, int sig = SIGINT) {
  if (pid <= 0) return;
  kill(-pid, sig);
  for (int i = 0; i < 100; ++i) {
    if (waitpid(pid, nullptr, WNOHANG) == pid) return;
    std::this_thread::sleep_for(50ms);
  }
  kill(-pid, SIGKILL);
  waitpid(pid, nullptr, 0);
}

// Waits for a process; false (and kills it) past the timeout. *code: its exit status.
bool wait_exit(pid_t pid, std::chrono::seconds timeout, int* code) {
  const auto end = std::chrono::steady_clock::now() + timeout;
  int status = 0;
  while (std::chrono::steady_clock::now() < end) {
    if (waitpid(pid, &status, WNOHANG) == pid) {
      *code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
      return true;
    }
    std::this_thread::sleep_for(100ms);
  }
  stop(pid, SIGKILL);
  return false;
}

std::string slurp(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

struct Roscore {
  pid_t pid = -1;
  Roscore() {
    char tmpl[] = "/tmp/rapid-ros-test-XXXXXX";
    g_dir = mkdtemp(tmpl);
    const int port = 11311 + static_cast<int>(getpid() % 1000) + 7;
    const std::string uri = "http://127.0.0.1:" + std::to_string(port);
    setenv("ROS_MASTER_URI", uri.c_str(), 1);
    setenv("ROS_HOME", (g_dir + "/roshome").c_str(), 1);
    setenv("ROS_LOG_DIR", (g_dir + "/roslog").c_str(), 1);
    setenv("ROS_IP", "127.0.0.1", 1);
    pid = spawn({"/usr/bin/python3", "/usr/bin/roscore", "-p", std::to_string(port)},
                g_dir + "/roscore.log");
    // Up once rosparam can talk to it.
    for (int i = 0; i < 100; ++i) {
      if (std::system("/usr/bin/rosparam get /run_id > /dev/null 2>&1") == 0) return;
      std::this_thread::sleep_for(200ms);
    }
  }
  ~Roscore() { stop(pid); }
};

Roscore& roscore() {
  static Roscore r;
  return r;
}

rc::testing::LocalDaemon& daemon() {
  static rc::testing::LocalDaemon d(RAPID_CLI);
  return d;
}

struct Flight {
  int adapter_code = -1;
  bool adapter_exited = false;
  std::string log;
  json summary;
};

// One flight: a fresh stand-in (drones on the ground behind hairpin's start), the adapter, and
// `during` run while it flies. The adapter must end by itself (landed) within `limit`.
Flight fly(const std::string& name, const std::string& safety, const std::function<void()>& during,
           std::chrono::seconds limit) {
  Flight f;
  const std::string dir = g_dir + "/" + name;
  std::filesystem::create_directories(dir);
  const std::string control = dir + "/control", summary = dir + "/summary.json";
  pid_t standin = spawn(
      {"/usr/bin/python3", RAPID_STANDIN, "--drones", "cf1:2.7:0.35,cf2:2.1:-0.35,cf3:1.5:0.35",
       "--summary", summary, "--control", control, "--tau", "0.1"},
      dir + "/standin.log");
  for (int i = 0; i < 100; ++i) {
    if (std::system("/usr/bin/rosservice list 2>/dev/null | grep -q /emergency") == 0) break;
    std::this_thread::sleep_for(200ms);
  }
  {
    std::ofstream out(dir + "/adapter.json");
    out << R"({"daemon": {"port": )" << daemon().port()
        << R"(, "track": "hairpin", "delete_race_at_exit": true},
      "takeoff_duration_s": 1.5, "land_duration_s": 1.5, "pid_file": ")"
        << dir << R"(/adapter.pid", "safety": )" << safety << R"(,
      "agents": [{"id": "cf1", "planner": "rapid", "v_max": 1.5},
                 {"id": "cf2", "planner": "reactive", "v_max": 1.65},
                 {"id": "cf3", "planner": "reactive", "v_max": 1.8}],
      "source": "ros-tf", "sink": "crazyswarm-ros"})";
  }
  pid_t adapter = spawn({RAPID_ADAPTER, "run", "--config", dir + "/adapter.json", "--log-file",
                         dir + "/adapter.log", "--log-level", "debug"},
                        dir + "/adapter.out");
  during();
  f.adapter_exited = wait_exit(adapter, limit, &f.adapter_code);
  std::this_thread::sleep_for(1s);  // the stand-in sees the last landing
  stop(standin, SIGINT);
  f.log = slurp(dir + "/adapter.log");
  f.summary = json::parse(slurp(summary), nullptr, false);
  return f;
}

// Services called on a drone, in order.
std::vector<std::string> events(const json& drone) {
  std::vector<std::string> out;
  for (const auto& e : drone["events"]) out.push_back(e[0].get<std::string>());
  return out;
}

void check_landed_cleanly(const Flight& f) {
  REQUIRE(f.summary.is_object());
  CHECK_FALSE(f.summary["emergency"].get<bool>());
  for (const char* id : {"cf1", "cf2", "cf3"}) {
    const json& d = f.summary["drones"][id];
    const auto ev = events(d);
    // notify_setpoints_stop before the high-level land, every drone down at the end.
    const std::vector<std::string> expected = {"takeoff", "notify_setpoints_stop", "land"};
    CHECK_MESSAGE(ev == expected, id);
    CHECK_MESSAGE(d["final"][2].get<double>() < 0.05, id);
    CHECK_FALSE(d["streaming"].get<bool>());
  }
}

}  // namespace

TEST_CASE("ROS: the three-drone race end to end") {
  REQUIRE(daemon().ok());
  REQUIRE(roscore().pid > 0);
  Flight f = fly(
      "race", "{}", [] {}, 150s);
  REQUIRE_MESSAGE(f.adapter_exited, f.log.substr(f.log.size() > 3000 ? f.log.size() - 3000 : 0));
  CHECK(f.adapter_code == 0);
  check_landed_cleanly(f);
  CHECK(f.log.find("cf1 land: finished the race") != std::string::npos);
  CHECK(f.log.find("cf2 land: finished the race") != std::string::npos);
  CHECK(f.log.find("cf3 land: finished the race") != std::string::npos);
  // Setpoints at the configured rate (10 Hz): the median interval while racing, and never a gap
  // near the firmware's 500 ms leveling threshold.
  for (const char* id : {"cf1", "cf2", "cf3"}) {
    std::vector<double> t = f.summary["drones"][id]["setpoint_times"].get<std::vector<double>>();
    REQUIRE(t.size() > 100);
    std::vector<double> gaps;
    for (std::size_t i = 1; i < t.size(); ++i) gaps.push_back(t[i] - t[i - 1]);
    std::sort(gaps.begin(), gaps.end());
    CHECK_MESSAGE(gaps[gaps.size() / 2] == doctest::Approx(0.1).epsilon(0.15), id);
    CHECK_MESSAGE(gaps.back() < 0.4, id);
  }
  // Landed on separate slots of the finish line, without contact. The slots (0.5 m apart here)
  // are the ones the log names ("to its landing slot (x, y)"; an exchange swaps two of them). A
  // drone lands once within a few centimetres of its slot, but two neighbours that finished
  // side by side came down 0.39 m apart (each ~0.05 m off towards the other): so the check is
  // "nearest to a slot of its own, within 0.15 m of it, more than 0.3 m (two radii) apart".
  const json& dr = f.summary["drones"];
  std::vector<std::array<double, 2>> slots;
  const std::string tag = "to its landing slot (";
  for (std::size_t at = f.log.find(tag); at != std::string::npos; at = f.log.find(tag, at + 1)) {
    double x = 0, y = 0;
    if (std::sscanf(f.log.c_str() + at + tag.size(), "%lf, %lf)", &x, &y) == 2) {
      if (std::none_of(slots.begin(), slots.end(),
                       [&](const auto& s) { return std::hypot(s[0] - x, s[1] - y) < 1e-6; }))
        slots.push_back({x, y});
    }
  }
  REQUIRE(slots.size() == 3);
  std::set<std::size_t> taken;
  for (const char* id : {"cf1", "cf2", "cf3"}) {
    const double x = dr[id]["final"][0].get<double>(), y = dr[id]["final"][1].get<double>();
    std::size_t best = 0;
    for (std::size_t k = 1; k < slots.size(); ++k) {
      if (std::hypot(slots[k][0] - x, slots[k][1] - y) <
          std::hypot(slots[best][0] - x, slots[best][1] - y))
        best = k;
    }
    CHECK_MESSAGE(std::hypot(slots[best][0] - x, slots[best][1] - y) < 0.15, id);
    CHECK_MESSAGE(taken.insert(best).second, id << " landed on another drone's slot");
  }
  for (const char* a : {"cf1", "cf2"})
    for (const char* b : {"cf2", "cf3"})
      if (std::string(a) < b)
        CHECK(std::hypot(dr[a]["final"][0].get<double>() - dr[b]["final"][0].get<double>(),
                         dr[a]["final"][1].get<double>() - dr[b]["final"][1].get<double>()) > 0.3);
  const double closest = f.summary["min_pair_flying"].get<double>();
  MESSAGE("closest pair of flying drones " << closest << " m: " << f.summary["min_pair_at"].dump());
  CHECK(closest > 0.3);  // radius 0.15 m each: no contact
}

TEST_CASE("ROS: the mocap stops publishing: hold, then land") {
  REQUIRE(daemon().ok());
  REQUIRE(roscore().pid > 0);
  Flight f = fly(
      "mocap", "{}",
      [] {
        std::this_thread::sleep_for(6s);  // takeoff and a few seconds of racing
        std::ofstream(g_dir + "/mocap/control") << "freeze\n";
      },
      60s);
  REQUIRE(f.adapter_exited);
  CHECK(f.adapter_code == 0);
  CHECK(f.log.find("hold: mocap stale") != std::string::npos);
  CHECK(f.log.find("land: mocap stale beyond mocap_land_s") != std::string::npos);
  check_landed_cleanly(f);
}

TEST_CASE("ROS: the daemon stops answering: hold (no stale plan), then land") {
  REQUIRE(daemon().ok());
  REQUIRE(roscore().pid > 0);
  Flight f = fly(
      "daemon", R"({"daemon_land_s": 1.5})",
      [] {
        std::this_thread::sleep_for(6s);
        daemon().pause();  // SIGSTOP: connections open, no answers
      },
      60s);
  daemon().resume();
  REQUIRE(f.adapter_exited);
  CHECK(f.adapter_code == 0);
  CHECK(f.log.find("hold: daemon unreachable or too slow") != std::string::npos);
  CHECK(f.log.find("land: no usable plan for") != std::string::npos);
  check_landed_cleanly(f);
}

TEST_CASE("ROS: rapid-adapter emergency calls /emergency at once and stops the adapter") {
  REQUIRE(daemon().ok());
  REQUIRE(roscore().pid > 0);
  int emergency_code = -1;
  Flight f = fly(
      "emergency", "{}",
      [&] {
        std::this_thread::sleep_for(6s);
        pid_t p = spawn({RAPID_ADAPTER, "emergency", "--config", g_dir + "/emergency/adapter.json"},
                        g_dir + "/emergency/emergency.out");
        wait_exit(p, 20s, &emergency_code);
      },
      30s);
  CHECK(emergency_code == 0);
  // The one-shot command's ROS node has a name of its own: ROS shuts down the older node of a
  // name, and `emergency` registered as "rapid_adapter" kicked the flying adapter off the master
  // in every run (or, by the order of registration, was kicked itself before /emergency went out).
  for (const char* out : {"/emergency/adapter.out", "/emergency/emergency.out"})
    CHECK_MESSAGE(
        slurp(g_dir + out).find("new node registered with same name") == std::string::npos, out);
  REQUIRE(f.adapter_exited);
  CHECK(f.adapter_code == 3);  // the adapter's exit status after an emergency stop
  CHECK(f.log.find("EMERGENCY STOP") != std::string::npos);
  REQUIRE(f.summary.is_object());
  CHECK(f.summary["emergency"].get<bool>());
  for (const char* id : {"cf1", "cf2", "cf3"}) {
    const auto ev = events(f.summary["drones"][id]);
    CHECK(std::find(ev.begin(), ev.end(), "emergency") != ev.end());
    CHECK(std::find(ev.begin(), ev.end(), "land") == ev.end());  // motors off, no landing
  }
}
