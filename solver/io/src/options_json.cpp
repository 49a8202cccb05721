#include "rapid/io/options_json.hpp"

#include <variant>

#include "json_read.hpp"

namespace rapid::io {

namespace {

using solver::PlannerOptions;

// Every planner option once: its JSON name and its member. The writer and the reader walk this.
struct Field {
  const char* name;
  std::variant<int PlannerOptions::*, double PlannerOptions::*, bool PlannerOptions::*,
               solver::SolverKind PlannerOptions::*, solver::EquilibriumSelection PlannerOptions::*>
      member;
};

const Field kFields[] = {
    {"horizon", &PlannerOptions::horizon},
    {"dt", &PlannerOptions::dt},
    {"d_min", &PlannerOptions::d_min},
    {"safety_margin", &PlannerOptions::safety_margin},
    {"track_margin", &PlannerOptions::track_margin},
    {"alpha_active", &PlannerOptions::alpha_active},
    {"alpha_inactive", &PlannerOptions::alpha_inactive},
    {"active_threshold_m2", &PlannerOptions::active_threshold_m2},
    {"attract_inside_margin", &PlannerOptions::attract_inside_margin},
    {"deadline_ms", &PlannerOptions::deadline_ms},
    {"solver", &PlannerOptions::solver},
    {"max_iterations", &PlannerOptions::max_iterations},
    {"tolerance", &PlannerOptions::tolerance},
    {"warm_start", &PlannerOptions::warm_start},
    {"collision_prune_margin", &PlannerOptions::collision_prune_margin},
    {"seibr_max_rounds", &PlannerOptions::seibr_max_rounds},
    {"seibr_tolerance", &PlannerOptions::seibr_tolerance},
    {"seibr_alpha_s", &PlannerOptions::seibr_alpha_s},
    {"seibr_neighbourhood", &PlannerOptions::seibr_neighbourhood},
    {"equilibrium", &PlannerOptions::equilibrium},
    {"equilibrium_starts", &PlannerOptions::equilibrium_starts},
};

template <class... F>
struct Overload : F... {
  using F::operator()...;
};
template <class... F>
Overload(F...) -> Overload<F...>;

}  // namespace

nlohmann::json planner_options_json(const PlannerOptions& o) {
  nlohmann::json out = nlohmann::json::object();
  for (const Field& f : kFields) {
    std::visit(Overload{[&](solver::SolverKind PlannerOptions::*m) {
                          out[f.name] = solver::to_string(o.*m);
                        },
                        [&](solver::EquilibriumSelection PlannerOptions::*m) {
                          out[f.name] = solver::to_string(o.*m);
                        },
                        [&](auto m) { out[f.name] = o.*m; }},
               f.member);
  }
  return out;
}

solver::Error to_solver_error(const JsonError& e) {
  return solver::make_error(e.fault == JsonFault::out_of_range
                                ? solver::ErrorCode::out_of_range
                                : solver::ErrorCode::invalid_argument,
                            e.message, e.field);
}

std::optional<JsonError> read_planner_options(const nlohmann::json& object, const std::string& path,
                                              PlannerOptions* o) {
  detail::StrictObject r(object, path);
  for (const Field& f : kFields) {
    std::visit(Overload{[&](int PlannerOptions::*m) {
                          if (auto v = r.integer(f.name)) o->*m = *v;
                        },
                        [&](double PlannerOptions::*m) {
                          if (auto v = r.number(f.name)) o->*m = *v;
                        },
                        [&](bool PlannerOptions::*m) {
                          if (auto v = r.boolean(f.name)) o->*m = *v;
                        },
                        [&](solver::SolverKind PlannerOptions::*m) {
                          auto v = r.string(f.name);
                          if (v && !solver::parse_solver_kind(*v, &(o->*m))) {
                            r.fail(JsonFault::out_of_range,
                                   "unknown solver '" + *v +
                                       "' (known: " + solver::solver_kind_names() + ")",
                                   r.field(f.name));
                          }
                        },
                        [&](solver::EquilibriumSelection PlannerOptions::*m) {
                          auto v = r.string(f.name);
                          if (v && !solver::parse_equilibrium_selection(*v, &(o->*m))) {
                            r.fail(JsonFault::out_of_range,
                                   "unknown equilibrium selection '" + *v +
                                       "' (known: " + solver::equilibrium_selection_names() + ")",
                                   r.field(f.name));
                          }
                        }},
               f.member);
  }
  r.finish();
  return r.error();
}

nlohmann::json plant_options_json(const sim::PlantOptions& plant) {
  nlohmann::json out{{"kind", sim::to_string(plant.kind)}};
  for (const sim::PlantNumber& n : sim::kPlantNumbers) out[n.name] = plant.*n.member;
  return out;
}

std::optional<JsonError> read_plant_options(const nlohmann::json& object, const std::string& path,
                                            sim::PlantOptions* plant) {
  detail::StrictObject r(object, path);
  if (auto v = r.string("kind"); v && !sim::parse_plant_kind(*v, &plant->kind)) {
    r.fail(JsonFault::out_of_range, "unknown plant '" + *v + "' (known: ideal, realistic)",
           r.field("kind"));
  }
  for (const sim::PlantNumber& n : sim::kPlantNumbers) {
    if (auto v = r.number(n.name)) plant->*n.member = *v;
  }
  r.finish();
  return r.error();
}

}  // namespace rapid::io
