#pragma once
// Test support: starts the real `rapid serve` on a loopback port chosen by the kernel (--listen
// 127.0.0.1:0, the port read from its "listening on" line) with a fresh state directory, and stops
// it (SIGTERM, then SIGKILL) when destroyed. The daemon dies with the test (PR_SET_PDEATHSIG).
#include <fcntl.h>
#include <signal.h>
#include <stdlib.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

namespace rapid::client::testing {

class LocalDaemon {
 public:
  explicit LocalDaemon(const std::string& binary, std::vector<std::string> extra = {}) {
    char tmpl[] = "/tmp/rapid-cpp-test-XXXXXX";
    if (mkdtemp(tmpl) == nullptr) return;
    state_dir_ = tmpl;
    int out[2];
    if (pipe(out) != 0) return;
    std::vector<std::string> args = {binary,     "serve",  "--listen", "127.0.0.1:0", "--state-dir",
                                     state_dir_, "--demo", "off",      "--workers",   "2"};
    for (auto& e : extra) args.push_back(e);
    // Everything allocated before fork(): the child of a threaded process may only exec.
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    const std::string log = state_dir_ + "/daemon.log";
    pid_ = fork();
    if (pid_ == 0) {
      prctl(PR_SET_PDEATHSIG, SIGKILL);
      dup2(out[1], 1);
      int err = open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      if (err >= 0) dup2(err, 2);
      close(out[0]);
      execv(argv[0], argv.data());
      _exit(127);
    }
    close(out[1]);
    // Read stdout until the "listening on http://127.0.0.1:PORT" line.
    FILE* f = fdopen(out[0], "r");
    char line[512];
    while (f && std::fgets(line, sizeof line, f)) {
      const char* p = std::strstr(line, "listening on http://");
      if (!p) continue;
      const char* colon = std::strrchr(p, ':');
      if (colon) port_ = static_cast<std::uint16_t>(std::atoi(colon + 1));
      break;
    }
    // Keep draining stdout so the daemon never blocks on a full pipe.
    drain_ = std::thread([f] {
      char buf[512];
      while (f && std::fgets(buf, sizeof buf, f)) {
      }
      if (f) std::fclose(f);
    });
  }

  ~LocalDaemon() {
    stop();
    if (drain_.joinable()) drain_.join();
    std::error_code ec;
    if (!state_dir_.empty() && std::getenv("RAPID_KEEP_STATE") == nullptr)
      std::filesystem::remove_all(state_dir_, ec);
  }

  LocalDaemon(const LocalDaemon&) = delete;
  LocalDaemon& operator=(const LocalDaemon&) = delete;

  bool ok() const { return pid_ > 0 && port_ != 0; }
  std::uint16_t port() const { return port_; }
  const std::string& state_dir() const { return state_dir_; }
  pid_t pid() const { return pid_; }

  // Freeze (SIGSTOP) and thaw (SIGCONT) the daemon: a daemon that is there but never answers.
  // kill() only queues the signal: pause() returns once every thread of the daemon is stopped
  // (at most 2 s), so that a request sent next is not answered in the moment before (a fast
  // plan, under 1 ms, was).
  void pause() const {
    if (pid_ <= 0) return;
    kill(pid_, SIGSTOP);
    for (int i = 0; i < 2000 && !stopped(); ++i) usleep(1000);
  }
  // Every thread of the daemon stopped (state T in /proc/PID/task/*/stat).
  bool stopped() const {
    namespace fs = std::filesystem;
    std::error_code ec;
    const fs::path tasks = "/proc/" + std::to_string(pid_) + "/task";
    bool any = false;
    for (const auto& t : fs::directory_iterator(tasks, ec)) {
      FILE* f = std::fopen((t.path() / "stat").c_str(), "r");
      if (f == nullptr) continue;
      char buf[512] = {0};
      const size_t n = std::fread(buf, 1, sizeof buf - 1, f);
      std::fclose(f);
      const char* close = std::strrchr(buf, ')');  // the name may hold spaces and parentheses
      if (n == 0 || close == nullptr || close[1] != ' ') return false;
      if (close[2] != 'T' && close[2] != 't') return false;
      any = true;
    }
    return any;
  }
  void resume() const {
    if (pid_ > 0) kill(pid_, SIGCONT);
  }

  void stop() {
    if (pid_ <= 0) return;
    kill(pid_, SIGCONT);
    kill(pid_, SIGTERM);
    for (int i = 0; i < 100; ++i) {
      if (waitpid(pid_, nullptr, WNOHANG) == pid_) {
        pid_ = -1;
        return;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    kill(pid_, SIGKILL);
    waitpid(pid_, nullptr, 0);
    pid_ = -1;
  }

 private:
  pid_t pid_ = -1;
  std::uint16_t port_ = 0;
  std::string state_dir_;
  std::thread drain_;
};

}  // namespace rapid::client::testing
