// plan_once: one plan from a running daemon, printed. Creates a two-quadrotor race on hairpin
// (RAPID against reactive MPC), asks for the RAPID drone's plan from the starting grid, prints the
// next waypoint of every planned agent, and deletes the race.
//
//   plan_once [host] [port]        (default 127.0.0.1 8080)
#include <cstdio>
#include <cstdlib>
#include <string>

#include "rapid/client/client.hpp"

namespace rc = rapid::client;

int main(int argc, char** argv) {
  rc::ClientOptions options;
  if (argc > 1) options.host = argv[1];
  if (argc > 2) options.port = static_cast<std::uint16_t>(std::atoi(argv[2]));
  rc::Client client(options);

  auto info = client.info();
  if (!info) {
    std::fprintf(stderr, "info: %s\n", info.error().to_string().c_str());
    return 1;
  }
  std::printf("daemon %s (api %s), planners:", info->version.c_str(), info->api.c_str());
  for (const auto& p : info->planners) std::printf(" %s", p.c_str());
  std::printf("\n");

  rc::RaceDefinition def;
  def.track = "hairpin";
  def.agents = {{.id = "ego", .model = "quadrotor", .planner = "rapid", .v_max = 1.5},
                {.id = "opp", .model = "quadrotor", .planner = "reactive", .v_max = 1.8}};
  auto race = client.create_race(def);
  if (!race) {
    std::fprintf(stderr, "create race: %s\n", race.error().to_string().c_str());
    return 1;
  }

  rc::PlanRequest request;
  request.stamp = 0.0;
  request.states = {{"ego", {3.5, 0.35, 1.0, 0, 0, 0}}, {"opp", {2.8, -0.35, 1.0, 0, 0, 0}}};
  request.ego = "ego";
  request.certify = true;
  auto plan = client.plan(*race, request);
  int rc_code = 0;
  if (!plan) {
    std::fprintf(stderr, "plan: %s\n", plan.error().to_string().c_str());
    rc_code = 1;
  } else {
    std::printf("race %s: %s (%s), %.2f ms, %d iterations, alpha %.2f", race->c_str(),
                plan->status.c_str(), plan->reason.c_str(), plan->solve_ms, plan->iterations,
                plan->alpha);
    if (plan->nash_gap) std::printf(", Nash gap %.2e", plan->nash_gap->max);
    std::printf("\n");
    for (const auto& [id, traj] : plan->plans) {
      const auto& next = traj.states.at(1);
      std::printf("  %s next waypoint: x %.3f  y %.3f  z %.3f\n", id.c_str(), next[0], next[1],
                  next[2]);
    }
  }
  client.delete_race(*race);
  return rc_code;
}
