// `rapid serve`: the planning daemon (server/, docs/api.md); `rapid worker`: its solver worker
// processes (spawned by the daemon, not for people).
#include <CLI/CLI.hpp>

#include "common.hpp"
#include "rapid/server/serve.hpp"

namespace rapid::cli {

void add_serve_command(CLI::App& app, int* code) {
  auto options = std::make_shared<server::ServeOptions>();
  auto workers = std::make_shared<int>(-1);
  auto demo = std::make_shared<std::string>();
  CLI::App* cmd = app.add_subcommand(
      "serve",
      "Run the planning daemon: HTTP/JSON and WebSocket API, dashboard at /, built-in demo race "
      "(docs/api.md)");
  cmd->add_option("--listen", options->listen, "HOST:PORT (default 127.0.0.1:8080)");
  cmd->add_option("--state-dir", options->state_dir,
                  "where races, tracks and logs are kept (default $XDG_STATE_HOME/rapid or "
                  "~/.local/state/rapid)");
  cmd->add_option("--config", options->config_file, "JSON config file (limits, listen, ...)");
  cmd->add_option("--token", options->token,
                  "bearer token required on mutating routes (default $RAPID_TOKEN); required "
                  "when listening off loopback");
  cmd->add_flag("--protect-reads", options->protect_reads,
                "reads need the token too (races, logs, tracks, metrics, the stream); /healthz, "
                "/api/v1/info and the dashboard's files stay open");
  cmd->add_option("--workers", *workers, "concurrent solves, and worker processes for Ipopt races (default: one per core)");
  cmd->add_option("--web-root", options->web_root, "the dashboard's files (default web_static/)");
  cmd->add_option("--demo", *demo, "create the demo race when the state is empty (on|off)")
      ->check(CLI::IsMember({"on", "off"}));
  cmd->add_option("--log-level", options->log_level, "trace, debug, info, warn, error")
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error"}));
  cmd->callback([=] {
    if (*workers >= 0) options->workers = *workers;
    if (!demo->empty()) options->demo = *demo == "on";
    *code = server::serve(*options);
  });

  auto fd = std::make_shared<int>(3);
  CLI::App* worker = app.add_subcommand("worker", "");  // hidden: an empty description
  worker->group("");
  worker->add_option("--fd", *fd, "the daemon's socket");
  worker->callback([=] { *code = server::run_worker(*fd); });
}

}  // namespace rapid::cli
