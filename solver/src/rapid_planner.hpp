#pragma once
#include <memory>
#include <vector>

#include "rapid/solver/planner.hpp"

namespace rapid::solver::detail {

std::unique_ptr<Planner> make_rapid_planner(const RaceSetup& setup, int ego);
std::unique_ptr<Planner> make_reactive_planner(const RaceSetup& setup, int ego);
std::unique_ptr<Planner> make_seibr_planner(const RaceSetup& setup, int ego);

// Algorithm 1: alpha_inactive when sum_i |p_ego - p_i|^2 > (N - 1) D, else alpha_active.
double adaptive_alpha(const PlannerOptions& options, const std::vector<Eigen::Vector2d>& positions,
                      int ego_k);

}  // namespace rapid::solver::detail
