// `rapid`: the command line. This file only wires the subcommands (one file each).
#include <CLI/CLI.hpp>
#include <exception>
#include <iostream>

#include "common.hpp"

int main(int argc, char** argv) {
  CLI::App app{"rapid: multi-agent racing planner (RAPID, reactive MPC, SE-IBR)", "rapid"};
  app.require_subcommand(1);
  app.fallthrough(false);
  int code = rapid::cli::kExitOk;
  rapid::cli::add_tracks_command(app, &code);
  rapid::cli::add_sim_command(app, &code);
  rapid::cli::add_bench_command(app, &code);
  rapid::cli::add_tournament_command(app, &code);
  rapid::cli::add_serve_command(app, &code);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // --help and --version are "errors" with exit code 0; every other parse error is usage.
    const int parse_code = app.exit(e);
    return parse_code == 0 ? rapid::cli::kExitOk : rapid::cli::kExitUsage;
  } catch (const std::exception& e) {
    std::cerr << "rapid: error: " << e.what() << "\n";
    return rapid::cli::kExitRuntime;
  }
  return code;
}
