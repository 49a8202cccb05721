#include "common.hpp"

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <map>
#include <thread>

#include "rapid/io/track_files.hpp"

namespace rapid::cli {

int usage_error(const std::string& command, const std::string& message) {
  std::cerr << "rapid " << command << ": error: " << message << "\n";
  return kExitUsage;
}

std::string plant_flag(const std::string& name) {
  std::string flag = "--plant-" + name;
  for (char& c : flag)
    if (c == '_') c = '-';
  return flag;
}

std::string flag_for_field(const std::string& field) {
  static const std::map<std::string, std::string> flags = {
      {"horizon", "--horizon"},
      {"dt", "--dt"},
      {"d_min", "--d-min"},
      {"safety_margin", "--safety-margin"},
      {"track_margin", "--track-margin"},
      {"alpha_active", "--alpha-active"},
      {"alpha_inactive", "--alpha-inactive"},
      {"active_threshold_m2", "--active-threshold-m2"},
      {"max_iterations", "--max-iterations"},
      {"solver", "--solver"},
      {"equilibrium", "--equilibrium"},
      {"equilibrium_starts", "--equilibrium-starts"},
      {"v_max", "--vmax"},
      {"max_steps", "--max-steps"},
      {"grid", "--grid-gap/--grid-lateral/--grid-speed/--jitter"},
      {"track", "--track"},
  };
  if (field == "plant") return "--plant";
  if (field.rfind("plant.", 0) == 0) return plant_flag(field.substr(6));
  // Agent fields come as "agents[i].v_max".
  const auto dot = field.rfind('.');
  const std::string leaf = dot == std::string::npos ? field : field.substr(dot + 1);
  const auto it = flags.find(leaf);
  return it == flags.end() ? std::string{} : it->second;
}

int report_errors(const std::string& command, const std::vector<solver::Error>& errors) {
  for (const solver::Error& e : errors) {
    std::string message = e.message;
    const std::string flag = flag_for_field(e.field);
    if (!flag.empty()) message += " (" + flag + ")";
    usage_error(command, message);
  }
  return kExitUsage;
}

std::vector<std::string> split_list(const std::string& text) {
  std::vector<std::string> out;
  std::string item;
  auto flush = [&] {
    const auto b = item.find_first_not_of(" \t");
    const auto e = item.find_last_not_of(" \t");
    out.push_back(b == std::string::npos ? std::string{} : item.substr(b, e - b + 1));
    item.clear();
  };
  for (char c : text) {
    if (c == ',') {
      flush();
    } else {
      item += c;
    }
  }
  flush();
  return out;
}

bool parse_number_list(const std::string& text, std::vector<double>* out, std::string* message) {
  out->clear();
  for (const std::string& item : split_list(text)) {
    char* end = nullptr;
    const double v = std::strtod(item.c_str(), &end);
    if (item.empty() || *end != '\0' || !std::isfinite(v)) {
      *message = "'" + item + "' is not a number";
      return false;
    }
    out->push_back(v);
  }
  return true;
}

bool parse_int_list(const std::string& text, std::vector<int>* out, std::string* message) {
  out->clear();
  for (const std::string& item : split_list(text)) {
    char* end = nullptr;
    const long v = std::strtol(item.c_str(), &end, 10);
    if (item.empty() || *end != '\0' || v < -1000000 || v > 1000000) {
      *message = "'" + item + "' is not an integer";
      return false;
    }
    out->push_back(static_cast<int>(v));
  }
  return true;
}

bool parse_planner_list(const std::string& text, std::vector<solver::PlannerKind>* out,
                        std::string* message) {
  out->clear();
  for (const std::string& item : split_list(text)) {
    solver::PlannerKind kind;
    if (!solver::parse_planner_kind(item, &kind)) {
      *message = "unknown planner '" + item + "' (known: rapid, reactive, seibr)";
      return false;
    }
    out->push_back(kind);
  }
  return true;
}

solver::Result<std::shared_ptr<const solver::Track>> load_track(const std::string& name_or_path,
                                                                int laps,
                                                                std::optional<bool> closed) {
  io::TrackFileOptions options;
  options.closed = closed;
  auto track = io::resolve_track(name_or_path, options);
  if (!track) return track.error();
  if (laps == track->laps()) return std::make_shared<const solver::Track>(std::move(track).value());
  if (!track->closed()) {
    return solver::make_error(
        solver::ErrorCode::invalid_argument,
        "--laps applies to closed tracks only; '" + name_or_path + "' is open", "laps");
  }
  solver::TrackSpec spec = track->spec();
  spec.laps = laps;
  auto rebuilt = solver::Track::build(std::move(spec));
  if (!rebuilt) return rebuilt.error();
  return std::make_shared<const solver::Track>(std::move(rebuilt).value());
}

void add_closed_flags(CLI::App& command, std::optional<bool>* closed) {
  auto* on = command.add_flag_callback(
      "--closed", [closed] { *closed = true; },
      "The track file is a closed track (default: the reader decides from its ends, "
      "docs/tracks.md)");
  auto* off = command.add_flag_callback(
      "--open", [closed] { *closed = false; }, "The track file is an open track");
  on->excludes(off);
}

bool write_output(const std::string& command, const std::string& path, const std::string& text) {
  std::ofstream file(path, std::ios::binary);
  if (file) file << text;
  if (!file) {
    std::cerr << "rapid " << command << ": error: cannot write '" << path << "'\n";
    return false;
  }
  return true;
}

void add_planner_flags(CLI::App& command, solver::PlannerOptions& o, bool solver_flag) {
  if (solver_flag) {
    command.add_option_function<std::string>(
        "--solver",
        [&o](const std::string& text) {
          if (!solver::parse_solver_kind(text, &o.solver)) {
            throw CLI::ValidationError("--solver", "unknown solver '" + text + "' (known: " +
                                                       solver::solver_kind_names() + ")");
          }
        },
        "NLP solver of every solve: " + solver::solver_kind_names() + " (default " +
            solver::to_string(o.solver) + ")");
  }
  command.add_option("--horizon", o.horizon, "Planning horizon T [steps]")->capture_default_str();
  command.add_option("--dt", o.dt, "Step length [s]")->capture_default_str();
  command.add_option("--d-min", o.d_min, "Collision distance between agents' centres [m]")
      ->capture_default_str();
  command
      .add_option("--safety-margin", o.safety_margin,
                  "Planners keep d_min plus this margin between centres in their plans [m]")
      ->capture_default_str();
  command
      .add_option("--track-margin", o.track_margin,
                  "Planners keep this margin inside the track edges beyond the agent radius [m]")
      ->capture_default_str();
  command
      .add_option("--alpha-active", o.alpha_active,
                  "Algorithm 1: attraction weight when opponents are near [1/m]")
      ->capture_default_str();
  command
      .add_option("--alpha-inactive", o.alpha_inactive,
                  "Algorithm 1: attraction weight when opponents are far [1/m]")
      ->capture_default_str();
  command
      .add_option("--active-threshold-m2", o.active_threshold_m2,
                  "Algorithm 1: threshold D on the mean squared distance [m^2]")
      ->capture_default_str();
  command.add_option("--max-iterations", o.max_iterations, "Iteration cap per solve")
      ->capture_default_str();
  command.add_option_function<std::string>(
      "--equilibrium",
      [&o](const std::string& text) {
        if (!solver::parse_equilibrium_selection(text, &o.equilibrium)) {
          throw CLI::ValidationError(
              "--equilibrium", "unknown equilibrium selection '" + text +
                                   "' (known: " + solver::equilibrium_selection_names() + ")");
        }
      },
      "RAPID's equilibrium selection: " + solver::equilibrium_selection_names() + " (default " +
          solver::to_string(o.equilibrium) + "; docs/equilibrium.md)");
  command
      .add_option("--equilibrium-starts", o.equilibrium_starts,
                  "ego_best: starts of the hard potential problem (1-3: warm, hold_line, cold)")
      ->capture_default_str();
}

void add_plant_flags(CLI::App& command, sim::PlantOptions& plant) {
  command.add_option_function<std::string>(
      "--plant",
      [&plant](const std::string& text) {
        if (!sim::parse_plant_kind(text, &plant.kind)) {
          throw CLI::ValidationError("--plant",
                                     "unknown plant '" + text + "' (known: ideal, realistic)");
        }
      },
      "What the planners see and their controls drive: ideal (true states, true dynamics) or "
      "realistic (quadrotors: seeded noisy, late mocap shared by all; waypoints tracked with a "
      "lag; default ideal)");
  for (const sim::PlantNumber& n : sim::kPlantNumbers) {
    command.add_option(plant_flag(n.name), plant.*n.member, n.help)->capture_default_str();
  }
}

void add_race_flags(CLI::App& command, RaceFlags& flags, bool track_required, bool solver_flag) {
  auto* track = command.add_option("--track", flags.track,
                                   "Built-in track name (rapid tracks list) or track file (TUM "
                                   "CSV or JSON)");
  if (track_required) {
    track->required();
  } else {
    track->capture_default_str();
  }
  add_closed_flags(command, &flags.closed);
  command.add_option("--model", flags.model, "Agent model: dubins or quadrotor")
      ->capture_default_str();
  command.add_option("--seed", flags.sim.seed, "Seed of the grid jitter")->capture_default_str();
  add_planner_flags(command, flags.options, /*solver_flag=*/solver_flag);
  add_plant_flags(command, flags.sim.plant);
  sim::GridOptions& g = flags.sim.grid;
  command.add_option("--grid-gap", g.gap, "Arc length between grid slots [m]")
      ->capture_default_str();
  command
      .add_option("--grid-lateral", g.lateral,
                  "Alternating lateral offset of the slots, agent 0 to the left [m]")
      ->capture_default_str();
  command.add_option("--grid-speed", g.speed, "Initial speed on the grid (Dubins) [m/s]")
      ->capture_default_str();
  command
      .add_option("--jitter", g.jitter,
                  "Uniform perturbation of each slot's s and e, drawn from --seed [m]")
      ->capture_default_str();
}

int make_race(const std::string& command, const RaceFlags& flags,
              const std::vector<solver::PlannerKind>& planners, const std::vector<double>& vmax,
              Race* out) {
  solver::ModelKind model;
  if (!solver::parse_model_kind(flags.model, &model)) {
    return usage_error(command,
                       "--model: unknown model '" + flags.model + "' (known: dubins, quadrotor)");
  }
  if (planners.empty()) return usage_error(command, "at least one agent is needed");
  if (flags.laps < 1) return usage_error(command, "--laps must be >= 1");
  auto track = load_track(flags.track, flags.laps, flags.closed);
  if (!track) return usage_error(command, "--track: " + track.error().message);

  std::vector<solver::Error> errors = flags.options.validate();
  for (solver::Error& e : sim::validate(flags.sim.plant)) errors.push_back(std::move(e));
  Race race;
  race.track = std::move(track).value();
  race.options = flags.options;
  race.sim = flags.sim;
  for (std::size_t i = 0; i < planners.size(); ++i) {
    sim::SimAgent agent;
    agent.spec.id = "agent" + std::to_string(i);
    agent.spec.model = model;
    agent.spec.limits = solver::default_limits(model);
    if (!vmax.empty()) agent.spec.limits.v_max = vmax[i];
    agent.planner = planners[i];
    for (auto& e : solver::validate(agent.spec, "agents[" + std::to_string(i) + "].")) {
      errors.push_back(std::move(e));
    }
    race.agents.push_back(std::move(agent));
  }
  if (race.sim.max_steps && *race.sim.max_steps < 1) {
    errors.push_back(
        solver::make_error(solver::ErrorCode::out_of_range, "max_steps must be >= 1", "max_steps"));
  }
  const sim::GridOptions& g = race.sim.grid;
  if (!(g.gap >= 0) || !(g.jitter >= 0) || !std::isfinite(g.gap) || !std::isfinite(g.jitter) ||
      !std::isfinite(g.lateral) || !std::isfinite(g.speed)) {
    errors.push_back(solver::make_error(solver::ErrorCode::out_of_range,
                                        "grid gap and jitter must be finite and >= 0", "grid"));
  }
  if (errors.empty()) {
    // What the planners check of the whole race (beyond each field on its own).
    std::vector<solver::AgentSpec> specs;
    for (const auto& a : race.agents) specs.push_back(a.spec);
    errors = solver::RaceSetup{race.track, specs, race.options, nullptr}.validate();
  }
  if (!errors.empty()) return report_errors(command, errors);
  *out = std::move(race);
  return kExitOk;
}

int hardware_threads() {
  return static_cast<int>(std::thread::hardware_concurrency());
}

double load_average() {
  std::ifstream f("/proc/loadavg");
  double load = -1;
  if (!(f >> load)) return -1;
  return load;
}

std::string compiler_description() {
#if defined(__clang__)
  return std::string("clang ") + __clang_version__;
#elif defined(__GNUC__)
  return std::string("gcc ") + __VERSION__;
#else
  return "unknown";
#endif
}

}  // namespace rapid::cli
