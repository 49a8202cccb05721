#include "rapid/io/options_json.hpp"

namespace rapid::io {

nlohmann::json planner_options_json(const solver::PlannerOptions& o) {
  return nlohmann::json{{"horizon", o.horizon},
                        {"dt", o.dt},
                        {"d_min", o.d_min},
                        {"safety_margin", o.safety_margin},
                        {"alpha_active", o.alpha_active},
                        {"alpha_inactive", o.alpha_inactive},
                        {"active_threshold_m2", o.active_threshold_m2},
                        {"attract_inside_margin", o.attract_inside_margin},
                        {"deadline_ms", o.deadline_ms},
                        {"solver", solver::to_string(o.solver)},
                        {"max_iterations", o.max_iterations},
                        {"tolerance", o.tolerance},
                        {"warm_start", o.warm_start},
                        {"collision_prune_margin", o.collision_prune_margin},
                        {"seibr_max_rounds", o.seibr_max_rounds},
                        {"seibr_tolerance", o.seibr_tolerance},
                        {"seibr_alpha_s", o.seibr_alpha_s},
                        {"seibr_neighbourhood", o.seibr_neighbourhood}};
}

}  // namespace rapid::io
