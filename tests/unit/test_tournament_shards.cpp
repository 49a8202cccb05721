// Sharded tournaments: `rapid tournament --shard K/N` and `rapid tournament merge` (sim::Shard,
// rapid/io/tournament_merge.hpp). A tournament run whole and the same one run as 2 or 3 shards
// and merged are the same JSON, wall-clock solve times and the "machine" block aside; shards
// that do not fit together are refused with an error naming the problem. Short races (few
// starts, --max-steps) keep the file fast.
#include <doctest/doctest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "rapid/sim/tournament.hpp"
#include "support/run_cli.hpp"

namespace fs = std::filesystem;
using nlohmann::json;
using rapid::test::run_cli;
using rapid::test::slurp;

namespace {

// What may differ between a whole run and a merge of its shards: solve times (wall clock) and
// how the races ran ("machine").
json without_wall_clock(json d) {
  d.erase("solve_ms");
  d.erase("machine");
  if (d.contains("races")) {
    for (json& r : d["races"]) r.erase("solve_ms");
  }
  if (d.contains("baseline")) d["baseline"] = without_wall_clock(d["baseline"]);
  return d;
}

struct TempDir {
  fs::path path;
  TempDir() {
    path = fs::temp_directory_path() / ("rapid_shards_" + std::to_string(::getpid()));
    fs::create_directories(path);
  }
  ~TempDir() { fs::remove_all(path); }
  std::string file(const std::string& name) const { return (path / name).string(); }
};

// hairpin, RAPID (and the reactive baseline ego) against reactive MPC: 7 starts, short races.
std::string tournament(const std::string& opponent = "reactive", int starts = 7) {
  return "tournament --track hairpin --ego rapid --baseline-ego reactive --opponent " + opponent +
         " --starts " + std::to_string(starts) + " --max-steps 40 ";
}
const std::string kTournament = tournament();

}  // namespace

TEST_CASE("shards: race k is in shard k % N, each race in exactly one shard, whatever N") {
  using rapid::sim::Shard;
  using rapid::sim::shard_races;
  CHECK(shard_races(7, Shard{0, 1}) == std::vector<int>{0, 1, 2, 3, 4, 5, 6});
  CHECK(shard_races(7, Shard{1, 3}) == std::vector<int>{1, 4});
  CHECK(shard_races(2, Shard{4, 5}).empty());  // more shards than starts: some are empty
  for (int n = 1; n <= 9; ++n) {
    std::vector<int> seen(7, 0);
    for (int k = 0; k < n; ++k) {
      for (int race : shard_races(7, Shard{k, n})) ++seen[race];
    }
    CAPTURE(n);
    CHECK(seen == std::vector<int>(7, 1));
  }
  CHECK(rapid::sim::validate(Shard{0, 1}) == std::nullopt);
  CHECK(rapid::sim::validate(Shard{2, 2}).has_value());
  CHECK(rapid::sim::validate(Shard{-1, 2}).has_value());
  CHECK(rapid::sim::validate(Shard{0, 0}).has_value());
  CHECK(rapid::sim::validate(Shard{0, rapid::sim::kMaxShards + 1}).has_value());
}

TEST_CASE("rapid tournament --shard K/N, merge: the whole run's JSON from 2 or 3 shards") {
  TempDir dir;
  std::string out, err;
  const std::string seed = "--seed 11 ";
  REQUIRE(run_cli(kTournament + seed + "--json " + dir.file("whole.json"), &out, &err) == 0);
  const std::string whole_table = out;
  const json whole = json::parse(slurp(dir.file("whole.json")));
  REQUIRE(whole["races"].size() == 7);

  for (int n : {2, 3}) {
    CAPTURE(n);
    std::string files;
    for (int k = 0; k < n; ++k) {
      const std::string shard = dir.file("s" + std::to_string(k) + "of" + std::to_string(n));
      // One shard on two threads: how a shard runs its races does not matter either.
      const std::string jobs = k == 0 ? "--jobs 2 " : "";
      REQUIRE(run_cli(kTournament + seed + jobs + "--shard " + std::to_string(k) + "/" +
                          std::to_string(n) + " --json " + shard,
                      &out, &err) == 0);
      const json d = json::parse(slurp(shard));
      CHECK(d["shard"]["index"] == k);
      CHECK(d["shard"]["count"] == n);
      CHECK(d["starts"] == static_cast<int>(rapid::sim::shard_races(7, {k, n}).size()));
      for (const json& r : d["races"]) {
        CHECK(r["race"].get<int>() % n == k);
        // The same start as in the whole run: a start's identity does not depend on N.
        CHECK(r["initial_states"] == whole["races"][r["race"].get<int>()]["initial_states"]);
        CHECK(r.contains("solve_ms_samples"));
      }
      files += shard + " ";
    }
    // Given in any order.
    if (n == 3) files = dir.file("s2of3") + " " + dir.file("s0of3") + " " + dir.file("s1of3");
    const std::string merged = dir.file("merged" + std::to_string(n) + ".json");
    REQUIRE(run_cli("tournament merge " + files + " --json " + merged, &out, &err) == 0);
    const json m = json::parse(slurp(merged));
    CHECK(without_wall_clock(m) == without_wall_clock(whole));
    // Every plan's solve time is in the merged totals: the same number of samples.
    CHECK(m["solve_ms"]["ego"]["count"] == whole["solve_ms"]["ego"]["count"]);
    CHECK(m["baseline"]["solve_ms"]["opponent"]["count"] ==
          whole["baseline"]["solve_ms"]["opponent"]["count"]);
    CHECK(m["machine"]["shards"].size() == static_cast<std::size_t>(n));
    CHECK(!m.contains("shard"));
    // The printed tables too, their solve-time rows aside.
    auto rows = [](const std::string& table) {
      std::string kept, line;
      std::istringstream in(table);
      while (std::getline(in, line)) {
        if (line.find("(rapid)") == std::string::npos &&
            line.find("(reactive)") == std::string::npos)
          kept += line + "\n";
      }
      return kept;
    };
    CHECK(rows(out) == rows(whole_table));
  }

  // --no-races on the merge: the whole run's --no-races document.
  REQUIRE(run_cli(kTournament + seed + "--no-races --json " + dir.file("whole_nr.json"), &out,
                  &err) == 0);
  REQUIRE(run_cli("tournament merge " + dir.file("s0of2") + " " + dir.file("s1of2") +
                      " --no-races --json " + dir.file("merged_nr.json"),
                  &out, &err) == 0);
  const json a = json::parse(slurp(dir.file("whole_nr.json")));
  const json b = json::parse(slurp(dir.file("merged_nr.json")));
  CHECK(!b.contains("races"));
  CHECK(without_wall_clock(a) == without_wall_clock(b));
}

TEST_CASE("rapid tournament merge refuses shards that do not fit together, naming the problem") {
  TempDir dir;
  std::string out, err;
  auto shard = [&](const std::string& name, const std::string& flags,
                   const std::string& base = kTournament) {
    REQUIRE(run_cli(base + flags + " --json " + dir.file(name), &out, &err) == 0);
    return dir.file(name);
  };
  const std::string s0 = shard("s0", "--seed 11 --shard 0/2");
  const std::string s1 = shard("s1", "--seed 11 --shard 1/2");
  auto refused = [&](const std::string& files, const std::string& needle) {
    CAPTURE(files);
    CHECK(run_cli("tournament merge " + files + " --json " + dir.file("m.json"), &out, &err) == 2);
    CAPTURE(err);
    CHECK(err.find(needle) != std::string::npos);
    CHECK(!fs::exists(dir.file("m.json")));
  };
  REQUIRE(run_cli("tournament merge " + s0 + " " + s1, &out, &err) == 0);  // these two fit

  // Another seed, another protocol (opponent, model), other options.
  refused(s0 + " " + shard("seed", "--seed 12 --shard 1/2"),
          "shards of different tournaments: options.seed is 12");
  refused(s0 + " " + shard("opp", "--seed 11 --shard 1/2", tournament("seibr")),
          "options.opponent is \"seibr\"");
  refused(s0 + " " + shard("margin", "--seed 11 --shard 1/2 --safety-margin 0.3"),
          "options.planner.safety_margin is 0.3");
  refused(s0 + " " + shard("starts", "--seed 11 --shard 1/2", tournament("reactive", 9)),
          "options.starts is 9");
  {
    const std::string nb = dir.file("nobase");
    REQUIRE(run_cli("tournament --track hairpin --ego rapid --opponent reactive --starts 7 "
                    "--max-steps 40 --seed 11 --shard 1/2 --json " +
                        nb,
                    &out, &err) == 0);
    refused(s0 + " " + nb, "ran --baseline-ego, " + nb + " did not");
  }
  // Overlapping or missing starts.
  refused(s0 + " " + s0, "shard 0/2 is given twice");
  refused(s0 + " " + shard("t0", "--seed 11 --shard 0/3") + " " + s1, "is in both");
  refused(s0,
          "races 1, 3, 5 of the tournament's 7 starts are in no shard given (missing shard "
          "1/2)");
  // No per-race data, not a shard, not a tournament.
  {
    json d = json::parse(slurp(s1));
    d.erase("races");
    std::ofstream(dir.file("noraces")) << d.dump();
    refused(s0 + " " + dir.file("noraces"), "no per-race data");
    d = json::parse(slurp(s1));
    for (json& r : d["races"]) r.erase("solve_ms_samples");
    std::ofstream(dir.file("nosamples")) << d.dump();
    refused(s0 + " " + dir.file("nosamples"), "no per-race data");
    d = json::parse(slurp(s1));
    d["races"][0]["race"] = 2;  // a race of shard 0/2 in shard 1/2
    std::ofstream(dir.file("moved")) << d.dump();
    refused(s0 + " " + dir.file("moved"), "race 2 does not belong in shard 1/2");
    d = json::parse(slurp(s1));
    d["races"][0]["fallbacks"] = json::array({0});  // two agents, one count
    std::ofstream(dir.file("short")) << d.dump();
    refused(s0 + " " + dir.file("short"), "race 1: its per-agent lists do not have one entry");
    d = json::parse(slurp(s1));
    d["races"][0]["fallbacks"] = json::array({0, 1000000});  // more fallbacks than steps
    std::ofstream(dir.file("many")) << d.dump();
    refused(s0 + " " + dir.file("many"), "its per-agent counts are not in [0, steps]");
    d = json::parse(slurp(s1));
    d["races"][0]["seed"] = 1.8e20;  // a float where an integer belongs (the fuzzer's find)
    d["races"][1]["race"] = 3.5;
    std::ofstream(dir.file("float")) << d.dump();
    refused(s0 + " " + dir.file("float"), "races[0]");
    d = json::parse(slurp(s1));
    d["schema"] = 1;
    std::ofstream(dir.file("schema")) << d.dump();
    refused(s0 + " " + dir.file("schema"), "not a tournament");
  }
  REQUIRE(run_cli(kTournament + "--seed 11 --json " + dir.file("whole"), &out, &err) == 0);
  refused(s0 + " " + dir.file("whole"), "not a shard");
  std::ofstream(dir.file("junk")) << "not json";
  refused(s0 + " " + dir.file("junk"), "not JSON");
  refused(s0 + " " + dir.file("absent"), "cannot open");

  // Flags: --shard needs K/N with K < N, and --json; the per-race records stay in.
  CHECK(run_cli(kTournament + "--shard 2/2 --json " + dir.file("x"), &out, &err) == 2);
  CHECK(err.find("--shard") != std::string::npos);
  CHECK(run_cli(kTournament + "--shard 1 --json " + dir.file("x"), &out, &err) == 2);
  CHECK(run_cli(kTournament + "--shard 0/2", &out, &err) == 2);
  CHECK(err.find("--json") != std::string::npos);
  CHECK(run_cli(kTournament + "--shard 0/2 --no-races --json " + dir.file("x"), &out, &err) == 2);
  CHECK(err.find("--no-races") != std::string::npos);
  CHECK(run_cli("tournament merge", &out, &err) == 2);  // no files
}

TEST_CASE("rapid tournament --shard with Ipopt and --jobs 2: the shard's races in workers") {
  // Worker processes (MUMPS is not thread-safe) run the shard's races only.
  TempDir dir;
  std::string out, err;
  const std::string ipopt =
      "tournament --track hairpin --ego rapid --opponent reactive --starts 5 --seed 7 "
      "--max-steps 8 --solver ipopt ";
  REQUIRE(run_cli(ipopt + "--json " + dir.file("whole"), &out, &err) == 0);
  REQUIRE(run_cli(ipopt + "--jobs 2 --shard 0/2 --json " + dir.file("s0"), &out, &err) == 0);
  REQUIRE(run_cli(ipopt + "--shard 1/2 --json " + dir.file("s1"), &out, &err) == 0);
  const json s0 = json::parse(slurp(dir.file("s0")));
  CHECK(s0["machine"]["parallelism"] == "processes");
  CHECK(s0["races"].size() == 3);  // races 0, 2, 4
  REQUIRE(run_cli("tournament merge " + dir.file("s0") + " " + dir.file("s1") + " --json " +
                      dir.file("m"),
                  &out, &err) == 0);
  CHECK(without_wall_clock(json::parse(slurp(dir.file("m")))) ==
        without_wall_clock(json::parse(slurp(dir.file("whole")))));
}
