#pragma once
// The judge's corpus (docs/solver_judge.md): recorded OcpProblems with the starting point the
// planner handed Ipopt, as JSON lines. Internal: OcpProblem is the solver's own type
// (solver/src), so this target is for the judge tool and the tests only.
//
// A corpus is a folder: tracks/<name>.json (io::track_to_json: parsing and building it gives the
// same track) and *.jsonl, one problem a line:
//   {"id", "labels": [..], "source": {scenario, seed, step, agent, planner, purpose, round},
//    "problem": {T, dt, soft_penalty, track, agents: [{id, model, limits, x0, w, s_hint,
//                track_constraint, soft_track}], obstacles: [{id, p: [[x, y], ..]}],
//                pair_costs: [[a, b_obstacle, b, t, weight]], collisions: [[a, b_obstacle, b, t,
//                d_min, soft]], linear_costs: [[a, t, cx, cy]], half_planes: [[a, t, other_id,
//                nx, ny, b, soft]]},
//    "start": {warm, has_duals, x, z_l, z_u, lambda (duals only when has_duals)},
//    "settings": {max_iterations, tolerance},
//    "at_start": {objective, g_l1},   // f and sum |g| at the start: the rebuild check
//    "production": {status, iterations, objective, E, active_collision_rows}}
// Numbers are written in the shortest form that reads back to the same double.
#include <map>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "kkt_error.hpp"
#include "ocp_problem.hpp"
#include "rapid/solver/error.hpp"
#include "rapid/solver/track.hpp"

namespace rapid::io {

struct CorpusSource {
  std::string scenario;  // the race's scenario name (tests/judge's registry)
  unsigned long long seed = 0;
  int step = 0;
  int agent = 0;  // race index of the agent whose planner solved it
  std::string planner;
  std::string purpose;  // solver::detail::to_string(SolvePurpose)
  int round = -1;       // SE-IBR round, -1 elsewhere
};

struct CorpusProduction {
  std::string status;  // Ipopt's
  int iterations = 0;
  double objective = 0;
  double kkt_error = 0;  // E of its final point by the judge
  int active_collision_rows = 0;
};

struct CorpusEntry {
  std::string id;
  std::vector<std::string> labels;
  CorpusSource source;
  std::string track;  // name of the corpus track
  solver::detail::OcpProblem problem;
  // Owners of problem's pointers (the reader's; the recorder's problems point elsewhere).
  std::shared_ptr<const solver::Track> track_owner;
  std::vector<std::shared_ptr<const solver::Dynamics>> model_owners;
  bool warm = false;
  bool has_duals = false;
  solver::detail::NlpPoint start;
  int max_iterations = 60;
  double tolerance = 1e-6;
  double start_objective = 0;
  double start_g_l1 = 0;
  CorpusProduction production;

  bool has(std::string_view label) const {
    for (const auto& l : labels)
      if (l == label) return true;
    return false;
  }
};

// One line, without the newline.
std::string corpus_line(const CorpusEntry& entry);

// Reads one line; problem.track points at tracks[entry.track] (an error if absent).
solver::Result<CorpusEntry> parse_corpus_line(
    std::string_view line,
    const std::map<std::string, std::shared_ptr<const solver::Track>>& tracks);

// A whole corpus folder: its tracks and every *.jsonl line, files in name order. `every` > 1
// keeps every every-th line of each file (a quick subset).
struct Corpus {
  std::map<std::string, std::shared_ptr<const solver::Track>> tracks;
  std::vector<CorpusEntry> entries;
};
solver::Result<Corpus> load_corpus(const std::string& folder, int every = 1);

}  // namespace rapid::io
