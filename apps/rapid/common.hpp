#pragma once
// Helpers shared by the `rapid` subcommands: exit codes, list parsing, error reporting, tracks.
#include <CLI/CLI.hpp>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "rapid/sim/simulator.hpp"
#include "rapid/solver/error.hpp"
#include "rapid/solver/planner.hpp"
#include "rapid/solver/track.hpp"

namespace rapid::cli {

// Exit codes of every subcommand.
enum ExitCode : int {
  kExitOk = 0,
  kExitRuntime = 1,  // the command was fine but something failed while running it (a file write)
  kExitUsage = 2,    // bad flags or input: unknown planner, list length mismatch, unknown track
};

// Subcommand registration: each adds its subcommand to `app` and stores its exit code in `*code`
// when it runs.
void add_tracks_command(CLI::App& app, int* code);
void add_sim_command(CLI::App& app, int* code);
void add_bench_command(CLI::App& app, int* code);
void add_tournament_command(CLI::App& app, int* code);
void add_serve_command(CLI::App& app, int* code);

// Prints "rapid <command>: error: <message>" on stderr; returns kExitUsage.
int usage_error(const std::string& command, const std::string& message);
// Prints every field error (with the flag that sets the field, when known); returns kExitUsage.
int report_errors(const std::string& command, const std::vector<solver::Error>& errors);
// The command-line flag that sets a PlannerOptions / agent field ("d_min" -> "--d-min").
std::string flag_for_field(const std::string& field);

// "a, b,c" -> {"a", "b", "c"} (trimmed; empty items kept so that "a,,b" is an error upstream).
std::vector<std::string> split_list(const std::string& text);
// Comma-separated numbers; false (with a message) if any item is not a finite number.
bool parse_number_list(const std::string& text, std::vector<double>* out, std::string* message);
bool parse_int_list(const std::string& text, std::vector<int>* out, std::string* message);
// Comma-separated planner names (rapid, reactive, seibr).
bool parse_planner_list(const std::string& text, std::vector<solver::PlannerKind>* out,
                        std::string* message);

// A built-in track name or a track file, optionally rebuilt with `laps` laps (closed tracks);
// `closed` forces a file closed or open (--closed / --open), else the reader decides.
solver::Result<std::shared_ptr<const solver::Track>> load_track(
    const std::string& name_or_path, int laps = 1, std::optional<bool> closed = std::nullopt);

// --closed and --open (exclusive) on a command that takes a track; *closed is set when given.
void add_closed_flags(CLI::App& command, std::optional<bool>* closed);

// Writes text to a file; prints the failure on stderr and returns false if it cannot.
bool write_output(const std::string& command, const std::string& path, const std::string& text);

// The flags `sim` and `bench` share: track, model, planner options, race length, grid.
// Defaults are the solver's (PlannerOptions, SimOptions, GridOptions), shown in --help.
struct RaceFlags {
  std::string track;
  std::string model = "dubins";
  solver::PlannerOptions options;
  sim::SimOptions sim;
  int laps = 1;
  std::optional<bool> closed;  // --closed / --open
};
// `solver_flag`: also --solver (one name); `rapid bench` has its own (a comma list).
void add_race_flags(CLI::App& command, RaceFlags& flags, bool track_required,
                    bool solver_flag = true);
// The PlannerOptions flags every racing command shares (--horizon ... --max-iterations, and
// --solver when `solver_flag`), defaults shown from `o`.
void add_planner_flags(CLI::App& command, solver::PlannerOptions& o, bool solver_flag = true);

// --plant ideal|realistic and one --plant-<name> flag per field of sim::kPlantNumbers.
void add_plant_flags(CLI::App& command, sim::PlantOptions& plant);
// "--plant-lag-tau-s" for the field "lag_tau_s".
std::string plant_flag(const std::string& name);

// A race ready for Simulator::create.
struct Race {
  std::shared_ptr<const solver::Track> track;
  std::vector<sim::SimAgent> agents;
  solver::PlannerOptions options;
  sim::SimOptions sim;
};
// Builds the race from the flags, one agent per planner (ids "agent0", "agent1", ...; v_max from
// `vmax` when not empty, else the model's default). Reports every field error on stderr and returns
// kExitUsage on bad input, kExitOk otherwise.
int make_race(const std::string& command, const RaceFlags& flags,
              const std::vector<solver::PlannerKind>& planners, const std::vector<double>& vmax,
              Race* out);

// Facts about the machine and build for benchmark reports.
int hardware_threads();
double load_average();  // the 1-minute load average (/proc/loadavg); -1 when unknown
std::string compiler_description();

}  // namespace rapid::cli
