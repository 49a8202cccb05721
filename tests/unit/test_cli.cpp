// The `rapid` binary run like a user would: exit codes, messages, and the JSON it writes.
#include <doctest/doctest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

struct Run {
  int code = -1;
  std::string out, err;
};

// A scratch directory for this test process, removed at exit.
struct Scratch {
  fs::path dir = fs::temp_directory_path() / ("rapid_test_cli_" + std::to_string(::getpid()));
  Scratch() { fs::create_directories(dir); }
  ~Scratch() {
    std::error_code ignored;
    fs::remove_all(dir, ignored);
  }
};

fs::path scratch_dir() {
  static const Scratch scratch;
  return scratch.dir;
}

std::string slurp(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Runs `rapid <args>` (arguments are passed through the shell: keep them free of quotes).
Run rapid(const std::string& args) {
  static int counter = 0;
  const fs::path out = scratch_dir() / ("out" + std::to_string(counter) + ".txt");
  const fs::path err = scratch_dir() / ("err" + std::to_string(counter) + ".txt");
  ++counter;
  const std::string cmd = std::string("'") + RAPID_CLI + "' " + args + " >'" + out.string() +
                          "' 2>'" + err.string() + "'";
  const int status = std::system(cmd.c_str());
  Run r;
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  r.out = slurp(out);
  r.err = slurp(err);
  return r;
}

bool contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

}  // namespace

TEST_CASE("rapid tracks list names the built-in tracks") {
  const Run r = rapid("tracks list");
  REQUIRE(r.code == 0);
  CHECK(contains(r.out, "oval"));
  CHECK(contains(r.out, "hairpin"));
  CHECK(contains(r.out, "narrow"));
  CHECK(contains(r.out, "closed"));
  CHECK(contains(r.out, "open"));

  const Run j = rapid("tracks list --json");
  REQUIRE(j.code == 0);
  const json doc = json::parse(j.out);
  REQUIRE(doc["tracks"].is_array());
  CHECK(doc["tracks"].size() >= 3);
  for (const json& t : doc["tracks"]) {
    CHECK(t["name"].is_string());
    CHECK(t["length"].is_number());
    CHECK(t["closed"].is_boolean());
    CHECK(t["min_radius_of_curvature"].is_number());
  }
}

TEST_CASE("rapid tracks show prints facts, JSON and an SVG; unknown tracks exit 2") {
  const fs::path svg = scratch_dir() / "oval.svg";
  const Run r = rapid("tracks show oval --svg " + svg.string());
  REQUIRE(r.code == 0);
  CHECK(contains(r.out, "oval"));
  CHECK(contains(r.out, "length"));
  CHECK(contains(r.out, "curvature"));
  CHECK(contains(slurp(svg), "<svg"));

  const Run j = rapid("tracks show hairpin --json");
  REQUIRE(j.code == 0);
  const json doc = json::parse(j.out);
  CHECK(doc["name"] == "hairpin");
  CHECK(doc["closed"] == false);
  CHECK(doc["length"].is_number());
  CHECK(doc["curvature_issues"].is_array());

  const Run bad = rapid("tracks show no_such_track");
  CHECK(bad.code == 2);
  CHECK(contains(bad.err, "no_such_track"));
}

TEST_CASE("rapid sim rejects bad input with exit code 2 and a message") {
  struct Case {
    std::string args, message;
  };
  const Case cases[] = {
      {"sim --track hairpin --planners rapid,bogus", "unknown planner"},
      {"sim --track hairpin --planners rapid,reactive --vmax 2.4", "--vmax"},
      {"sim --track hairpin --planners rapid,reactive --vmax 2.4,fast", "--vmax"},
      {"sim --track no_such_track --planners reactive", "no_such_track"},
      {"sim --planners reactive", "--track"},
      {"sim --track hairpin --planners reactive --horizon 0", "--horizon"},
      {"sim --track hairpin --planners reactive --dt -1", "--dt"},
      {"sim --track hairpin --planners reactive --vmax -1", "--vmax"},
      {"sim --track hairpin --planners reactive --model boat", "boat"},
      {"sim --track hairpin --planners reactive --laps 3", "--laps"},
      {"sim --track hairpin --planners reactive --no-such-flag", "no-such-flag"},
  };
  for (const Case& c : cases) {
    CAPTURE(c.args);
    const Run r = rapid(c.args);
    CHECK(r.code == 2);
    CHECK(contains(r.err, c.message));
  }
}

TEST_CASE("rapid --help and rapid sim --help list every flag") {
  const Run top = rapid("--help");
  CHECK(top.code == 0);
  CHECK(contains(top.out, "sim"));
  CHECK(contains(top.out, "bench"));
  CHECK(contains(top.out, "tracks"));
  const Run sim = rapid("sim --help");
  CHECK(sim.code == 0);
  for (const char* flag : {"--track",
                           "--planners",
                           "--vmax",
                           "--seed",
                           "--json",
                           "--svg",
                           "--model",
                           "--horizon",
                           "--dt",
                           "--d-min",
                           "--alpha-active",
                           "--alpha-inactive",
                           "--active-threshold-m2",
                           "--max-iterations",
                           "--max-steps",
                           "--laps",
                           "--grid-gap",
                           "--grid-lateral",
                           "--grid-speed",
                           "--jitter",
                           "--safety-margin"}) {
    CAPTURE(flag);
    CHECK(contains(sim.out, flag));
  }
  CHECK(rapid("").code == 2);  // a subcommand is required
}

TEST_CASE("rapid sim runs a race and writes the summary JSON and the SVG") {
  const fs::path json_path = scratch_dir() / "race.json";
  const fs::path svg_path = scratch_dir() / "race.svg";
  const Run r = rapid("sim --track hairpin --planners reactive,reactive --max-steps 30 --json " +
                      json_path.string() + " --svg " + svg_path.string());
  REQUIRE_MESSAGE(r.code == 0, r.err);
  CHECK(contains(r.out, "winner"));
  CHECK(contains(r.out, "collision"));
  CHECK(contains(r.out, "solve ms"));
  CHECK(contains(slurp(svg_path), "agent-path"));

  const json d = json::parse(slurp(json_path));
  CHECK(d["schema"] == "rapid.race/1");
  CHECK((d["winner"].is_null() || d["winner"].is_number_integer()));
  CHECK(d["collisions"].is_number_integer());
  CHECK(d["steps"].is_number_integer());
  CHECK(d["steps"].get<int>() <= 30);
  CHECK(d["stalled"].is_boolean());
  CHECK(d["seed"] == 1);
  CHECK(d["track"]["name"] == "hairpin");
  CHECK(d["order"].is_array());
  for (const char* key :
       {"finished", "finish_time", "offtrack_steps", "fallbacks", "solve_ms", "agents", "order"}) {
    CAPTURE(key);
    REQUIRE(d[key].is_array());
    CHECK(d[key].size() == 2);
  }
  for (int i = 0; i < 2; ++i) {
    CHECK(d["finished"][i].is_boolean());
    CHECK((d["finish_time"][i].is_null() || d["finish_time"][i].is_number()));
    CHECK(d["offtrack_steps"][i].is_number_integer());
    CHECK(d["fallbacks"][i].is_number_integer());
    for (const char* s : {"mean", "std", "median", "p90", "max"}) {
      CAPTURE(s);
      CHECK(d["solve_ms"][i][s].is_number());
    }
    const json& a = d["agents"][i];
    CHECK(a["id"].is_string());
    CHECK(a["planner"] == "reactive");
    CHECK(a["v_max"].is_number());
  }
  REQUIRE(d["log"].is_array());
  CHECK(d["log"].size() == d["steps"].get<std::size_t>() + 1);
  const json& step = d["log"][0];
  CHECK(step["time"] == 0.0);
  CHECK(step["states"].size() == 2);
  CHECK(step["states"][0].size() == 4);
  CHECK(step["controls"][0].size() == 2);
  CHECK(step["solve_ms"][0].is_number());
  CHECK(step["status"][0].is_string());
  CHECK(step["iterations"][0].is_number_integer());
  CHECK(d["log"].back()["controls"][0].is_null());
}

TEST_CASE("rapid sim is deterministic for a seed (states in the log)") {
  const fs::path a = scratch_dir() / "det_a.json";
  const fs::path b = scratch_dir() / "det_b.json";
  const std::string args =
      "sim --track oval --planners reactive,reactive --max-steps 20 --jitter 0.1 --seed 3 "
      "--json ";
  REQUIRE(rapid(args + a.string()).code == 0);
  REQUIRE(rapid(args + b.string()).code == 0);
  const json da = json::parse(slurp(a)), db = json::parse(slurp(b));
  REQUIRE(da["log"].size() == db["log"].size());
  for (std::size_t k = 0; k < da["log"].size(); ++k) {
    CHECK(da["log"][k]["states"] == db["log"][k]["states"]);
  }
}

TEST_CASE("rapid bench writes one entry per (ego, agents) with the ego's solve times") {
  const fs::path path = scratch_dir() / "bench.json";
  const Run r = rapid("bench --agents 2,3 --ego rapid,reactive --track oval --steps 5 --json " +
                      path.string());
  REQUIRE_MESSAGE(r.code == 0, r.err);
  CHECK(contains(r.out, "ratio"));
  const json d = json::parse(slurp(path));
  REQUIRE(d["results"].is_array());
  REQUIRE(d["results"].size() == 4);
  for (const json& e : d["results"]) {
    CHECK(e["ego"].is_string());
    CHECK(e["agents"].is_number_integer());
    CHECK(e["steps"] == 5);
    for (const char* s : {"mean", "std", "median", "p90", "max"}) {
      CAPTURE(s);
      CHECK(e["solve_ms"][s].is_number());
    }
    CHECK(e["solve_ms"]["count"] == 5);
    CHECK(e["iterations"].is_number());
    CHECK(e["fallbacks"].is_number_integer());
    CHECK(e["collisions"].is_number_integer());
  }
  CHECK(d["machine"]["nproc"].is_number_integer());
  CHECK(d["machine"]["compiler"].is_string());

  const Run open = rapid("bench --agents 2 --track hairpin --steps 5");
  CHECK(open.code == 2);
  CHECK(contains(open.err, "closed"));
  CHECK(rapid("bench --agents 2,x").code == 2);
  CHECK(rapid("bench --ego nope").code == 2);
}

TEST_CASE("rapid bench --solver a,b: the others solve the closed loop's very problems") {
  const fs::path path = scratch_dir() / "bench_solvers.json";
  const Run r =
      rapid("bench --agents 2 --solver ipm,ipopt --track oval --steps 8 --json " + path.string());
  REQUIRE_MESSAGE(r.code == 0, r.err);
  CHECK(contains(r.out, "ipopt / ipm"));
  const json d = json::parse(slurp(path));
  REQUIRE(d["results"].size() == 1);
  const json& solvers = d["results"][0]["solvers"];
  REQUIRE(solvers.size() == 2);
  CHECK(solvers[0]["solver"] == "ipm");
  CHECK(solvers[0]["closed_loop"] == true);
  CHECK(solvers[1]["solver"] == "ipopt");
  CHECK(solvers[1]["closed_loop"] == false);
  // One re-solve per solve of the ego (at least one per step), the same count for both.
  CHECK(solvers[0]["solves"].get<int>() >= 8);
  CHECK(solvers[1]["solves"] == solvers[0]["solves"]);
  for (const json& s : solvers) {
    for (const char* k : {"median", "p90", "p99", "max"}) CHECK(s["solve_ms"][k].is_number());
    CHECK(s["per_iteration_ms"].get<double>() > 0);
  }
  // Both solve these easy problems, to the same optimum.
  CHECK(solvers[1]["both_converged"] == solvers[0]["solves"]);
  CHECK(solvers[1]["same_objective"] == solvers[1]["both_converged"]);
  CHECK(d["solver_median_ratios"].size() == 1);
  CHECK(d["machine"]["load_start"].is_number());

  const Run bad = rapid("bench --agents 2 --solver ipm,mumps --steps 2");
  CHECK(bad.code == 2);
  CHECK(contains(bad.err, "unknown solver 'mumps'"));
  CHECK(rapid("bench --agents 2 --solver ipm,ipm --steps 2").code == 2);
  const Run sim = rapid("sim --track oval --planners reactive --max-steps 2 --solver nope");
  CHECK(sim.code == 2);
  CHECK(contains(sim.err, "unknown solver 'nope'"));
  CHECK(rapid("sim --track oval --planners reactive --max-steps 2 --solver ipm").code == 0);
}

TEST_CASE("track files work wherever a track name does; a malformed file exits 2") {
  const std::string kidney = std::string(RAPID_TEST_DATA_DIR) + "/kidney.csv";
  const Run show = rapid("tracks show " + kidney + " --json");
  REQUIRE_MESSAGE(show.code == 0, show.err);
  CHECK(json::parse(show.out)["closed"] == true);
  const fs::path path = scratch_dir() / "kidney.json";
  const Run sim = rapid("sim --track " + kidney +
                        " --planners reactive,reactive --laps 2 --max-steps 10 --no-log --json " +
                        path.string());
  REQUIRE_MESSAGE(sim.code == 0, sim.err);
  const json d = json::parse(slurp(path));
  CHECK(d["track"]["laps"] == 2);
  CHECK(d["track"]["source"] == kidney);
  CHECK_FALSE(d.contains("log"));

  const Run bad = rapid("sim --track " + std::string(RAPID_TEST_DATA_DIR) +
                        "/malformed.csv --planners reactive");
  CHECK(bad.code == 2);
  CHECK(contains(bad.err, "malformed.csv"));
}

TEST_CASE("closed circuits without a repeated first point: --closed / --open on every command") {
  const std::string tenth = std::string(RAPID_TEST_DATA_DIR) + "/circuit_tenth.csv";
  const std::string full = std::string(RAPID_TEST_DATA_DIR) + "/circuit_7km.csv";
  for (const std::string& file : {tenth, full}) {
    CAPTURE(file);
    const Run show = rapid("tracks show " + file + " --json");
    REQUIRE_MESSAGE(show.code == 0, show.err);
    CHECK(json::parse(show.out)["closed"] == true);
    CHECK(rapid("tracks show " + file + " --closed").code == 0);
  }
  // Forced open, the 1:10 circuit's ends overlap: refused, saying how it reads without --open.
  const Run open = rapid("tracks show " + tenth + " --open");
  CHECK(open.code == 2);
  CHECK(contains(open.err, "overlaps itself"));
  CHECK(contains(open.err, "forced open by the closed option"));
  CHECK(contains(open.err, "without it the file reads as closed"));
  CHECK(rapid("tracks show " + tenth + " --open --closed").code == 2);
  CHECK(contains(rapid("tracks show oval --open").err, "cannot change whether built-in track"));
  for (const std::string& cmd :
       {"sim --planners reactive --max-steps 2 --track ", "bench --agents 2 --steps 2 --track ",
        "tournament --starts 1 --max-steps 2 --track "}) {
    CAPTURE(cmd);
    const Run ok = rapid(cmd + tenth + " --closed");
    CHECK_MESSAGE(ok.code == 0, ok.err);
    const Run refused = rapid(cmd + tenth + " --open");
    CHECK(refused.code == 2);
    CHECK(contains(refused.err, "forced open by the closed option"));
  }
}

TEST_CASE("rapid sim: the default step budget follows the track, and a 1:10 race finishes") {
  // 382 m at 1:10 with two agents: ~1500 steps; the fixed 600 of old stalled such races.
  const fs::path path = scratch_dir() / "tenth.json";
  const Run r =
      rapid("sim --track " + std::string(RAPID_TEST_DATA_DIR) +
            "/circuit_tenth.csv --planners rapid,reactive --no-log --json " + path.string());
  REQUIRE_MESSAGE(r.code == 0, r.err);
  const json d = json::parse(slurp(path));
  // From the rear slot (1.7 m behind the line) to the finish at half of 2.5 m/s, dt 0.1 s.
  const double distance = d["track"]["finish_s"].get<double>() + 0.5 + 1.2;
  CHECK(d["max_steps"] == static_cast<int>(std::ceil(distance / 1.25 / 0.1)));
  CHECK(d["stalled"] == false);
  CHECK(d["finished"] == json::array({true, true}));
  CHECK(d["steps"].get<int>() > 600);
  // Short tracks keep the old 600.
  const fs::path hairpin = scratch_dir() / "hairpin_budget.json";
  REQUIRE(
      rapid("sim --track hairpin --planners reactive --no-log --json " + hairpin.string()).code ==
      0);
  CHECK(json::parse(slurp(hairpin))["max_steps"] == 600);
}
