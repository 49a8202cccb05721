#include "rapid/sim/race_plant.hpp"

#include <cmath>
#include <cstdio>

namespace rapid::sim {

const char* to_string(PlantKind kind) {
  return kind == PlantKind::realistic ? "realistic" : "ideal";
}

bool parse_plant_kind(const std::string& text, PlantKind* out) {
  if (text == "ideal") {
    *out = PlantKind::ideal;
  } else if (text == "realistic") {
    *out = PlantKind::realistic;
  } else {
    return false;
  }
  return true;
}

std::vector<solver::Error> validate(const PlantOptions& plant, const std::string& prefix) {
  std::vector<solver::Error> errors;
  for (const PlantNumber& n : kPlantNumbers) {
    const double v = plant.*n.member;
    if (!(std::isfinite(v) && v >= n.min && v <= n.max)) {
      char range[64];
      std::snprintf(range, sizeof range, " must be in [%g, %g]", n.min, n.max);
      errors.push_back(solver::make_error(solver::ErrorCode::out_of_range, prefix + n.name + range,
                                          prefix + n.name));
    }
  }
  return errors;
}

unsigned plant_seed(std::uint64_t seed) {
  std::uint64_t x = seed + 0x9E3779B97F4A7C15ull;  // splitmix64
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  x ^= x >> 31;
  return static_cast<unsigned>(x ^ (x >> 32));
}

namespace {
PlantConfig config_of(const PlantOptions& o, unsigned seed) {
  PlantConfig c;
  c.lag_tau_s = o.lag_tau_s;
  c.noise_std_m = o.noise_std_m;
  c.dropout = o.dropout;
  c.latency_s = o.latency_s;
  c.rate_hz = 1e6;  // a pose whenever the simulator asks (once per step)
  c.seed = seed;
  return c;
}
}  // namespace

std::string RacePlant::frame(int agent) {
  char name[16];
  std::snprintf(name, sizeof name, "a%04d", agent);  // map order = agent order
  return name;
}

RacePlant::RacePlant(const PlantOptions& options, unsigned seed,
                     const std::vector<Eigen::VectorXd>& initial_states)
    : plant_(config_of(options, seed)), last_seen_(initial_states) {
  for (std::size_t i = 0; i < initial_states.size(); ++i) {
    const Eigen::VectorXd& x = initial_states[i];
    plant_.add_drone(frame(static_cast<int>(i)), x(0), x(1), x(2));
  }
  plant_.advance_to(0.0);
}

std::vector<Eigen::VectorXd> RacePlant::observe(double time,
                                                const std::vector<Eigen::VectorXd>& truth) {
  poses_.clear();
  plant_.mocap_poses(time, &poses_);
  std::vector<Eigen::VectorXd> seen = truth;
  for (std::size_t i = 0; i < seen.size(); ++i) seen[i].head<3>() = last_seen_[i].head<3>();
  for (const PlantPose& p : poses_) {
    const int i = std::stoi(p.frame.substr(1));
    seen[i](0) = p.x;
    seen[i](1) = p.y;
    seen[i](2) = p.z;
  }
  last_seen_ = seen;
  return seen;
}

void RacePlant::command(int agent, const Eigen::Vector3d& waypoint) {
  PlantDrone* d = plant_.drone(frame(agent));
  d->tx = waypoint.x();
  d->ty = waypoint.y();
  d->tz = waypoint.z();
}

void RacePlant::hold(int agent) {
  PlantDrone* d = plant_.drone(frame(agent));
  d->tx = d->x;
  d->ty = d->y;
  d->tz = d->z;
}

void RacePlant::advance(double time, std::vector<Eigen::VectorXd>* truth) {
  plant_.advance_to(time);
  for (std::size_t i = 0; i < truth->size(); ++i) {
    const PlantDrone* d = plant_.drone(frame(static_cast<int>(i)));
    (*truth)[i](0) = d->x;
    (*truth)[i](1) = d->y;
    (*truth)[i](2) = d->z;
  }
}

}  // namespace rapid::sim
