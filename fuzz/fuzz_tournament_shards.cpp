// libFuzzer target: `rapid tournament merge` on shard files (io::merge_tournament_shards). The
// input is split at lines "---" into files, so that a seed of two real shards (corpus) mutates
// into shards that do not fit together; a merge that succeeds is written as the whole run's
// document, which must parse.
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "rapid/io/tournament_json.hpp"
#include "rapid/io/tournament_merge.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  std::vector<rapid::io::TournamentShardText> files;
  std::size_t start = 0;
  while (files.size() < 8) {
    const std::size_t cut = text.find("\n---\n", start);
    files.push_back(
        {"shard" + std::to_string(files.size()),
         text.substr(start, cut == std::string::npos ? std::string::npos : cut - start)});
    if (cut == std::string::npos) break;
    start = cut + 5;
  }
  auto merged = rapid::io::merge_tournament_shards(files);
  if (!merged) return 0;
  // The totals are the harness's; a merged tournament of absurd size is not worth writing.
  if (merged->result.races.size() > 64) return 0;
  const std::string out = rapid::io::tournament_report_json(
      merged->track, merged->result, merged->baseline ? &*merged->baseline : nullptr);
  if (nlohmann::json::parse(out, nullptr, false).is_discarded()) __builtin_trap();
  return 0;
}
