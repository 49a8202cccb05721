#pragma once
// The planning daemon's entry points, for the `rapid` command line: `rapid serve` and the hidden
// `rapid worker` that the daemon spawns for its solves.
#include <optional>
#include <string>

namespace rapid::server {

struct ServeOptions {
  std::string listen;       // "HOST:PORT"; empty: the config's (default 127.0.0.1:8080)
  std::string state_dir;    // empty: the config's, else the default (docs/api.md)
  std::string config_file;  // JSON, optional
  std::string token;        // empty: $RAPID_TOKEN
  std::optional<int> workers;
  std::string web_root;
  std::optional<bool> demo;
  bool protect_reads = false;  // or the config's protect_reads (ServerConfig)
  std::string log_level = "info";
};

// Runs until SIGINT or SIGTERM; returns the process exit code (0 after a clean shutdown).
int serve(const ServeOptions& options);

// The solver worker loop on an inherited socket (worker.hpp).
int run_worker(int fd);

}  // namespace rapid::server
