#pragma once
// A tournament (solver/tournament.hpp) as JSON text, schema "rapid.tournament/1" (documented in
// docs/tournament.md): the totals, solve-time summaries of the ego and the opponents, and one
// record per race with its initial states, so any race can be re-run on its own.
#include <string>

#include "rapid/solver/tournament.hpp"

namespace rapid::io {

inline constexpr const char* kTournamentSchema = "rapid.tournament/1";

struct TournamentJsonOptions {
  std::string track_label;      // how the user named the track (built-in name or file path)
  bool include_races = true;    // the per-race "races" array
  bool include_machine = true;  // nproc / compiler / build (facts of this run, not of the result)
  int indent = 2;               // -1: one line
};

std::string tournament_json(const solver::Track& track, const solver::TournamentResult& result,
                            const TournamentJsonOptions& options = {});

}  // namespace rapid::io
