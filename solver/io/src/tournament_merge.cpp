#include "rapid/io/tournament_merge.hpp"

#include <algorithm>
#include <cstdint>
#include <map>
#include <set>
#include <string>
#include <utility>

namespace rapid::io {

namespace {

using nlohmann::json;
using solver::ErrorCode;
using solver::make_error;

// One tournament document of a shard (the main one, or its "baseline" block).
struct Part {
  sim::Shard shard;
  sim::TournamentOptions options;  // the tournament's, as run (resolved)
  json options_json;               // as written, to compare shards
  std::vector<sim::RaceRecord> races;
};

std::string race_list(const std::vector<int>& races) {
  std::string out;
  for (std::size_t k = 0; k < races.size(); ++k) {
    if (k == 8 && races.size() > 9) {
      return out + ", ... (" + std::to_string(races.size()) + " races)";
    }
    out += (k ? ", " : "") + std::to_string(races[k]);
  }
  return out;
}

// The first place where a and b differ, as a dotted path under `path` ("" when equal).
std::string first_difference(const json& a, const json& b, const std::string& path) {
  if (a == b) return "";
  if (a.is_object() && b.is_object()) {
    std::set<std::string> keys;
    for (auto it = a.begin(); it != a.end(); ++it) keys.insert(it.key());
    for (auto it = b.begin(); it != b.end(); ++it) keys.insert(it.key());
    for (const std::string& k : keys) {
      const std::string at = path.empty() ? k : path + "." + k;
      if (!a.contains(k) || !b.contains(k)) return at;
      if (std::string d = first_difference(a[k], b[k], at); !d.empty()) return d;
    }
  }
  if (a.is_array() && b.is_array() && a.size() == b.size()) {
    for (std::size_t k = 0; k < a.size(); ++k) {
      const std::string at = path + "[" + std::to_string(k) + "]";
      if (std::string d = first_difference(a[k], b[k], at); !d.empty()) return d;
    }
  }
  return path.empty() ? "(the document)" : path;
}

// The value at a dotted path of first_difference, or null when absent ("absent" in messages).
std::string value_at(const json& j, const std::string& path) {
  const json* at = &j;
  std::size_t pos = 0;
  while (pos < path.size()) {
    std::size_t end = path.find_first_of(".[", pos);
    if (end == std::string::npos) end = path.size();
    if (path[pos] == '[') {
      const std::size_t close = path.find(']', pos);
      const std::size_t k = std::stoul(path.substr(pos + 1, close - pos - 1));
      if (!at->is_array() || k >= at->size()) return "absent";
      at = &(*at)[k];
      pos = close + 1;
    } else {
      const std::string key = path.substr(pos, end - pos);
      if (!at->is_object() || !at->contains(key)) return "absent";
      at = &(*at)[key];
      pos = end;
    }
    if (pos < path.size() && path[pos] == '.') ++pos;
  }
  return at->dump();
}

// What the totals index by agent must have one entry per agent (a hand-edited file might not).
std::optional<std::string> record_problem(const sim::RaceRecord& r, int agents) {
  const std::size_t n = static_cast<std::size_t>(agents);
  const bool sized =
      r.planners.size() == n && r.v_max.size() == n && r.initial_states.size() == n &&
      r.initial_s.size() == n && r.finish_time.size() == n && r.fallbacks.size() == n &&
      r.failed_plans.size() == n && r.offtrack_steps.size() == n &&
      r.clamped_controls.size() == n && r.solve_ms.size() == n && r.selections.size() == n &&
      r.selection_switches.size() == n && r.chosen_starts.size() == n && r.selection_ms.size() == n;
  if (!sized) return "its per-agent lists do not have one entry per agent";
  if (r.steps < 0) return "its steps are negative";
  for (const std::vector<int>* counts :
       {&r.fallbacks, &r.failed_plans, &r.offtrack_steps, &r.clamped_controls, &r.selections,
        &r.selection_switches}) {
    for (int c : *counts) {
      if (c < 0 || c > r.steps) return "its per-agent counts are not in [0, steps]";
    }
  }
  if (r.ego != sim::ego_slot(r.race, agents)) return "its ego is not in the race's slot";
  if (r.winner && (*r.winner < 0 || *r.winner >= agents)) return "its winner is no agent";
  return std::nullopt;
}

solver::Result<Part> read_part(const json& doc, const std::string& name,
                               const std::string& prefix) {
  auto fail = [&](ErrorCode code, const std::string& what, const std::string& field) {
    return make_error(code, name + ": " + what, prefix + field);
  };
  const auto schema = doc.is_object() ? doc.find("schema") : doc.end();
  if (!doc.is_object() || schema == doc.end() || !schema->is_string() ||
      *schema != kTournamentSchema) {
    return fail(
        ErrorCode::parse_error,
        std::string("not a tournament (") + prefix + "schema is not " + kTournamentSchema + ")",
        "schema");
  }
  const auto shard = doc.find("shard");
  if (shard == doc.end() || !shard->is_object()) {
    return fail(ErrorCode::invalid_argument,
                "not a shard (no '" + prefix + "shard' block: written without --shard K/N)",
                "shard");
  }
  Part part;
  if (!shard->contains("index") || !(*shard)["index"].is_number_integer() ||
      !shard->contains("count") || !(*shard)["count"].is_number_integer() ||
      !shard->contains("options")) {
    return fail(ErrorCode::parse_error,
                "'" + prefix + "shard' needs an integer index and count and the options", "shard");
  }
  // Beyond kMaxShards (or int) is out of range either way: -1 fails validate.
  auto small = [](const json& v) {
    const std::int64_t x = v.is_number_unsigned() && v.get<std::uint64_t>() > 2147483647ULL
                               ? -1
                               : v.get<std::int64_t>();
    return x >= 0 && x <= sim::kMaxShards ? static_cast<int>(x) : -1;
  };
  part.shard = sim::Shard{small((*shard)["index"]), small((*shard)["count"])};
  if (auto bad = sim::validate(part.shard)) {
    return fail(ErrorCode::parse_error, bad->message, "shard");
  }
  part.options_json = (*shard)["options"];
  auto options = parse_tournament_options(part.options_json);
  if (!options) {
    return fail(ErrorCode::parse_error, prefix + "shard.options: " + options.error().message,
                "shard.options." + options.error().field);
  }
  part.options = std::move(options).value();
  if (auto errors = sim::validate(part.options); !errors.empty()) {
    return fail(ErrorCode::parse_error, prefix + "shard.options: " + errors.front().message,
                "shard.options." + errors.front().field);
  }
  const auto races = doc.find("races");
  if (races == doc.end() || !races->is_array()) {
    return fail(ErrorCode::invalid_argument,
                "no per-race data ('" + prefix + "races' absent: written with --no-races?)",
                "races");
  }
  for (std::size_t k = 0; k < races->size(); ++k) {
    if (!(*races)[k].is_object() || !(*races)[k].contains("solve_ms_samples")) {
      return fail(ErrorCode::invalid_argument,
                  "no per-race data (" + prefix + "races[" + std::to_string(k) +
                      "] has no solve_ms_samples: not written by --shard)",
                  "races");
    }
  }
  auto records = parse_race_record_array(*races);
  if (!records) return fail(ErrorCode::parse_error, records.error().message, "races");
  part.races = std::move(records).value();
  const std::string label =
      std::to_string(part.shard.index) + "/" + std::to_string(part.shard.count);
  for (const sim::RaceRecord& r : part.races) {
    const std::string race = prefix + "race " + std::to_string(r.race);
    if (r.race < 0 || r.race >= part.options.starts) {
      return fail(
          ErrorCode::invalid_argument,
          race + " is outside the tournament's " + std::to_string(part.options.starts) + " starts",
          "races");
    }
    if (r.race % part.shard.count != part.shard.index) {
      return fail(ErrorCode::invalid_argument,
                  race + " does not belong in shard " + label + " (it holds the races k with k % " +
                      std::to_string(part.shard.count) + " == " + std::to_string(part.shard.index) +
                      ")",
                  "races");
    }
    if (auto problem = record_problem(r, part.options.agents)) {
      return fail(ErrorCode::parse_error, race + ": " + *problem, "races");
    }
    if (r.seed != sim::race_seed(part.options.seed, r.race)) {
      return fail(
          ErrorCode::invalid_argument,
          race + " was not drawn from the tournament's seed " + std::to_string(part.options.seed),
          "races");
    }
  }
  const std::vector<int> expected = sim::shard_races(part.options.starts, part.shard);
  std::vector<int> held;
  for (const sim::RaceRecord& r : part.races) held.push_back(r.race);
  std::sort(held.begin(), held.end());
  if (held != expected) {
    return fail(ErrorCode::invalid_argument,
                "shard " + label + " should hold races " + race_list(expected) + ", holds " +
                    race_list(held),
                "races");
  }
  return part;
}

solver::Result<TournamentTrack> read_track(const json& doc, const std::string& name) {
  const auto t = doc.find("track");
  try {
    if (t == doc.end() || !t->is_object()) throw std::invalid_argument("no 'track' block");
    return TournamentTrack{t->at("name").get<std::string>(), t->at("source").get<std::string>(),
                           t->at("closed").get<bool>(),      t->at("length").get<double>(),
                           t->at("start_s").get<double>(),   t->at("finish_s").get<double>()};
  } catch (const std::exception& e) {
    return make_error(ErrorCode::parse_error, name + ": track: " + e.what(), "track");
  }
}

}  // namespace

solver::Result<MergedTournament> merge_tournament_shards(
    const std::vector<TournamentShardText>& shards) {
  if (shards.empty()) {
    return make_error(ErrorCode::invalid_argument, "no shards to merge", "shards");
  }
  struct File {
    std::string name;
    json doc;
    Part main;
    std::optional<Part> baseline;
    json fingerprint;  // what must be equal in every shard of one tournament
  };
  std::vector<File> files;
  for (const TournamentShardText& s : shards) {
    File f;
    f.name = s.name;
    try {
      f.doc = json::parse(s.text);
    } catch (const std::exception& e) {
      return make_error(ErrorCode::parse_error, s.name + ": not JSON: " + e.what(), "");
    }
    auto main = read_part(f.doc, f.name, "");
    if (!main) return main.error();
    f.main = std::move(main).value();
    if (f.doc.contains("baseline")) {
      auto b = read_part(f.doc["baseline"], f.name, "baseline.");
      if (!b) return b.error();
      if (b->shard.index != f.main.shard.index || b->shard.count != f.main.shard.count) {
        return make_error(ErrorCode::invalid_argument,
                          f.name + ": its baseline is another shard than its tournament",
                          "baseline.shard");
      }
      f.baseline = std::move(b).value();
    }
    auto track = read_track(f.doc, f.name);
    if (!track) return track.error();
    f.fingerprint = {{"track", f.doc["track"]},
                     {"options", f.main.options_json},
                     {"baseline", f.baseline ? f.baseline->options_json : json(nullptr)}};
    files.push_back(std::move(f));
  }

  // One tournament: the same track, options (seed, protocol, planner, sampling) and baseline.
  const File& first = files.front();
  for (const File& f : files) {
    std::string at;
    for (const char* key : {"options", "track", "baseline"}) {  // the likelier difference first
      if (at.empty()) at = first_difference(first.fingerprint[key], f.fingerprint[key], key);
    }
    if (at.empty()) continue;
    if (at == "baseline") {
      const File& with = f.baseline ? f : first;
      const File& without = f.baseline ? first : f;
      return make_error(ErrorCode::invalid_argument,
                        with.name + " ran --baseline-ego, " + without.name +
                            " did not: shards of different tournaments",
                        "baseline");
    }
    return make_error(ErrorCode::invalid_argument,
                      f.name + " and " + first.name + " are shards of different tournaments: " +
                          at + " is " + value_at(f.fingerprint, at) + " in " + f.name + ", " +
                          value_at(first.fingerprint, at) + " in " + first.name,
                      at);
  }

  // Every race once.
  const int starts = first.main.options.starts;
  std::map<std::pair<int, int>, const File*> shard_of;  // (index, count) -> file
  std::vector<const File*> holder(static_cast<std::size_t>(starts), nullptr);
  std::set<int> counts;
  for (const File& f : files) {
    const sim::Shard s = f.main.shard;
    const std::string label = std::to_string(s.index) + "/" + std::to_string(s.count);
    counts.insert(s.count);
    if (auto [it, fresh] = shard_of.insert({{s.index, s.count}, &f}); !fresh) {
      return make_error(ErrorCode::invalid_argument,
                        "shard " + label + " is given twice: " + it->second->name + " and " +
                            f.name + " (overlapping shards)",
                        "shard");
    }
    for (const sim::RaceRecord& r : f.main.races) {
      const File*& h = holder[static_cast<std::size_t>(r.race)];
      if (h) {
        return make_error(ErrorCode::invalid_argument,
                          "race " + std::to_string(r.race) + " is in both " + h->name + " and " +
                              f.name + " (overlapping shards)",
                          "races");
      }
      h = &f;
    }
  }
  std::vector<int> missing;
  for (int k = 0; k < starts; ++k) {
    if (!holder[static_cast<std::size_t>(k)]) missing.push_back(k);
  }
  if (!missing.empty()) {
    std::string which;
    if (counts.size() == 1) {
      const int n = *counts.begin();
      std::set<int> absent;
      for (int k : missing) absent.insert(k % n);
      which = " (missing shard";
      which += absent.size() > 1 ? "s " : " ";
      bool comma = false;
      for (int index : absent) {
        which += (comma ? ", " : "") + std::to_string(index) + "/" + std::to_string(n);
        comma = true;
      }
      which += ")";
    }
    return make_error(ErrorCode::invalid_argument,
                      "races " + race_list(missing) + " of the tournament's " +
                          std::to_string(starts) + " starts are in no shard given" + which,
                      "races");
  }

  // Each per-agent count is at most the race's steps: with the steps of all races within int,
  // no total overflows.
  for (bool baseline : {false, true}) {
    long long steps = 0;
    for (const File& f : files) {
      if (baseline && !f.baseline) continue;
      for (const sim::RaceRecord& r : (baseline ? *f.baseline : f.main).races) {
        steps += static_cast<long long>(r.steps) * static_cast<long long>(r.planners.size());
      }
    }
    if (steps > 2147483647LL) {
      return make_error(ErrorCode::invalid_argument,
                        "the races' steps add up beyond what the totals can count", "races");
    }
  }

  // The totals: the whole run's own code over the races in race order.
  auto merged_races = [&](bool baseline) {
    std::vector<sim::RaceRecord> all;
    for (File& f : files) {
      Part& p = baseline ? *f.baseline : f.main;
      for (sim::RaceRecord& r : p.races) all.push_back(std::move(r));
    }
    std::sort(all.begin(), all.end(), [](const auto& a, const auto& b) { return a.race < b.race; });
    return all;
  };
  MergedTournament out;
  out.track = *read_track(first.doc, first.name);
  const sim::TournamentOptions options = first.main.options;
  const std::optional<sim::TournamentOptions> baseline_options =
      first.baseline ? std::optional(first.baseline->options) : std::nullopt;
  json machines = json::array();
  for (const File& f : files) {
    json m = f.doc.value("machine", json::object());
    m["shard"] = {{"index", f.main.shard.index}, {"count", f.main.shard.count}};
    machines.push_back(std::move(m));
  }
  out.machine = {{"shards", std::move(machines)}};
  out.result = sim::summarize_tournament(options, merged_races(false));
  if (baseline_options)
    out.baseline = sim::summarize_tournament(*baseline_options, merged_races(true));
  return out;
}

}  // namespace rapid::io
