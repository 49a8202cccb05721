#pragma once
// The plant a simulated race runs on. `ideal`: each agent's first planned control is applied to
// its model's true dynamics and every planner sees the true states (the simulator as it always
// was). `realistic`: the paper's hardware setup (Crazyflies in a motion-capture room): each
// quadrotor is a simulated drone of rapid_sim_plant (plant.hpp) that follows a waypoint with a
// first-order lag, the waypoint being the planned next position (the hardware adapter sends the
// same, plan states[1]); the planners see the mocap's poses of the drones (Gaussian noise, latency,
// dropouts: a dropped pose repeats the last one delivered), ONE snapshot per step shared by every
// planner, the ego's included. Velocities are nobody's input: reactive MPC estimates them by finite
// differences of the positions it is given (PlannerBase::predict), as the paper's did from mocap.
//
// Seeded: the mocap's draws come from PlantConfig::seed = plant_seed(SimOptions::seed), one
// mt19937 stream drawn in agent order each step, so a race is the same on every run.
#include <Eigen/Core>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "rapid/sim/plant.hpp"
#include "rapid/solver/dynamics.hpp"
#include "rapid/solver/error.hpp"

namespace rapid::sim {

enum class PlantKind { ideal, realistic };
const char* to_string(PlantKind kind);  // "ideal", "realistic"
bool parse_plant_kind(const std::string& text, PlantKind* out);

struct PlantOptions {
  PlantKind kind = PlantKind::ideal;
  // The realistic plant's parameters (ignored by `ideal`). Defaults: a Crazyflie's position loop
  // settles on a new setpoint in about 0.3 s (three time constants); a Vicon room's pose noise is
  // about 1-2 mm and its latency, with the ROS hop, 10-30 ms. No dropouts by default (the
  // adapter's example config uses 2 %: `--plant-dropout`).
  double lag_tau_s = 0.1;      // first-order lag of a drone toward its waypoint [s], >= 0
  double noise_std_m = 0.002;  // std of each mocap coordinate [m], >= 0
  double latency_s = 0.02;     // a pose describes the drone this long ago [s], in [0, 1]
  double dropout = 0.0;        // probability that a pose is not delivered, in [0, 1)
};

// The realistic plant's numeric parameters: one table that validation, JSON (tournament options,
// race logs) and the CLI flags (`--plant-<name with dashes>`) all read.
struct PlantNumber {
  const char* name;  // JSON key
  double PlantOptions::*member;
  double min, max;   // inclusive bounds, except dropout < 1
  const char* help;  // the flag's help text
};
inline constexpr PlantNumber kPlantNumbers[] = {
    {"lag_tau_s", &PlantOptions::lag_tau_s, 0.0, 10.0,
     "realistic plant: first-order lag of a drone toward its waypoint [s]"},
    {"noise_std_m", &PlantOptions::noise_std_m, 0.0, 1.0,
     "realistic plant: std of each mocap coordinate [m]"},
    {"latency_s", &PlantOptions::latency_s, 0.0, 1.0,
     "realistic plant: age of a mocap pose when the planners see it [s]"},
    {"dropout", &PlantOptions::dropout, 0.0, 0.999,
     "realistic plant: probability that a mocap pose is not delivered"},
};

// Every bad field at once, named "plant.<name>" (prefix configurable).
std::vector<solver::Error> validate(const PlantOptions& plant,
                                    const std::string& prefix = "plant.");

// The mocap's seed for a race seeded `seed` (splitmix64, folded to the plant's 32 bits).
unsigned plant_seed(std::uint64_t seed);

// The realistic plant of one race: drones at the agents' initial positions, the mocap over them.
// Quadrotors only (a waypoint-following drone); the simulator checks that.
class RacePlant {
 public:
  RacePlant(const PlantOptions& options, unsigned seed,
            const std::vector<Eigen::VectorXd>& initial_states);

  // The snapshot the planners see at `time` [s] (every agent, racing or not): the mocap's poses
  // (latency, noise, dropouts), the states' other entries (attitude) as the true states have them.
  std::vector<Eigen::VectorXd> observe(double time, const std::vector<Eigen::VectorXd>& truth);
  // Agent i's drone follows this position [m] from now on.
  void command(int agent, const Eigen::Vector3d& waypoint);
  // Agent i's drone is held where it is (it finished: hovers, out of the race).
  void hold(int agent);
  // Advances the drones to `time` and writes their positions into the true states (entries 0-2).
  void advance(double time, std::vector<Eigen::VectorXd>* truth);

 private:
  static std::string frame(int agent);
  Plant plant_;
  std::vector<Eigen::VectorXd> last_seen_;  // the last pose delivered per agent (dropouts)
  std::vector<PlantPose> poses_;            // scratch
};

}  // namespace rapid::sim
