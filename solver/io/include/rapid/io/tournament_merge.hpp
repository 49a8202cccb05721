#pragma once
// `rapid tournament merge`: the shards of one tournament (`rapid tournament --shard K/N`, their
// JSON written by tournament_json with TournamentJsonOptions::shard) back into the whole. The
// merged totals are sim::summarize_tournament of the shards' race records (and, with a
// baseline, sim::pair_starts): the same code as the whole run's, so the merged JSON is the whole
// run's, solve times aside (wall clock) and the "machine" block (facts of the runs).
//
// Refused, with an Error naming the file and the problem: a file that is not a shard (no
// "shard" block: written without --shard), that has no per-race data (no "races", or races
// without "solve_ms_samples"), shards of different tournaments (their track, options or
// baseline differ: the first differing field is named, e.g. "options.seed"), a race outside
// the tournament's starts, in a shard it does not belong to or not drawn from the tournament's
// seed, a race or shard given twice (overlap), and races no shard holds (missing, with the
// missing shards named when every shard has the same count).
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "rapid/io/tournament_json.hpp"
#include "rapid/sim/tournament.hpp"
#include "rapid/solver/error.hpp"

namespace rapid::io {

struct TournamentShardText {
  std::string name;  // how errors name it (the file's path)
  std::string text;  // its JSON
};

struct MergedTournament {
  TournamentTrack track;
  sim::TournamentResult result;                   // every race, in race order; the totals over them
  std::optional<sim::TournamentResult> baseline;  // when the shards ran --baseline-ego
  // {"shards": [each shard's "machine" block with its "shard" index and count, in the order
  // given]}: how the parts ran, for the merged document's "machine" block.
  nlohmann::json machine;
};

// Errors: parse_error (not JSON, not a tournament, a bad block) or invalid_argument (shards that
// do not fit together), field naming the block ("shard", "races", "options.seed", ...).
solver::Result<MergedTournament> merge_tournament_shards(
    const std::vector<TournamentShardText>& shards);

}  // namespace rapid::io
