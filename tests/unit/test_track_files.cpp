// Track files (TUM CSV, JSON), resolve_track, and the SVG renderer.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>

#include "rapid/io/svg.hpp"
#include "rapid/io/track_files.hpp"
#include "rapid/sim/builtin_tracks.hpp"

using namespace rapid;
using solver::ErrorCode;

namespace {

const std::string kData = RAPID_TEST_DATA_DIR;

int count(const std::string& text, const std::string& what) {
  int n = 0;
  for (size_t p = text.find(what); p != std::string::npos; p = text.find(what, p + 1)) ++n;
  return n;
}

std::string square_csv(bool repeat_first) {
  // 8 m x 8 m square with rounded-off corners sampled every 1 m.
  std::ostringstream os;
  os << "# x_m,y_m,w_tr_right_m,w_tr_left_m\n";
  const double r = 8.0;
  const int n = 40;
  for (int i = 0; i <= (repeat_first ? n : n - 1); ++i) {
    const double th = 2 * 3.141592653589793 * (i % n) / n;
    os << r * std::cos(th) << ", " << r * std::sin(th) << " , 1.0,1.0\n";
  }
  return os.str();
}

}  // namespace

TEST_CASE("TUM CSV: closed detection drops the repeated point") {
  io::TrackReading how;
  auto spec = io::parse_tum_csv(square_csv(true), {}, &how);
  REQUIRE(spec.ok());
  CHECK(spec->closed);
  CHECK(spec->points.size() == 40);
  CHECK(how.closed_by == io::TrackReading::ClosedBy::repeated_point);
  // Without the repeat the last point is one spacing from the first: closed too (TUM's way).
  auto gap = io::parse_tum_csv(square_csv(false), {}, &how);
  REQUIRE(gap.ok());
  CHECK(gap->closed);
  CHECK(gap->points.size() == 40);
  CHECK(how.closed_by == io::TrackReading::ClosedBy::short_gap);
  CHECK(how.gap == doctest::Approx(how.spacing));
  io::TrackFileOptions force;
  force.closed = false;
  auto forced = io::parse_tum_csv(square_csv(true), force, &how);
  REQUIRE(forced.ok());
  CHECK(!forced->closed);
  CHECK(forced->points.size() == 41);  // an open track keeps every point
  CHECK(how.closed_by == io::TrackReading::ClosedBy::option);
  CHECK(how.ends == io::TrackReading::ClosedBy::repeated_point);
}

TEST_CASE("TUM CSV: ends too far apart, or a gap that folds back, read open") {
  // A quarter of the square's points left out: the gap is ten spacings.
  std::string csv = square_csv(false);
  for (int k = 0; k < 10; ++k) csv.erase(csv.rfind('\n', csv.size() - 2) + 1);
  io::TrackReading how;
  auto arc = io::parse_tum_csv(csv, {}, &how);
  REQUIRE(arc.ok());
  CHECK(!arc->closed);
  CHECK(arc->points.size() == 30);
  CHECK(how.closed_by == io::TrackReading::ClosedBy::open_ends);
  // Out along y = 0 and back along y = 0.6: the last point is 0.6 m (1.2 spacings) beside the
  // first, but closing the gap would turn by 90 degrees twice: an open hairpin, not a loop.
  std::ostringstream os;
  for (int i = 0; i <= 20; ++i) os << 0.5 * i << ",0,0.2,0.2\n";
  for (int i = 20; i >= 0; --i) os << 0.5 * i << ",0.6,0.2,0.2\n";
  auto hairpin = io::parse_tum_csv(os.str(), {}, &how);
  REQUIRE(hairpin.ok());
  CHECK(!hairpin->closed);
  CHECK(how.gap == doctest::Approx(0.6));
  CHECK(how.spacing == doctest::Approx(0.5));
}

TEST_CASE("TUM CSV: generated circuits in the TUM and F1TENTH conventions load closed") {
  // make_tracks.py: a 7.2 km full-size circuit (points every 5 m, half-widths 4.5-7 m) and a
  // 382 m circuit at 1:10 (points every 0.4 m, half-widths 1.1 m); neither repeats its first point.
  struct Case {
    std::string file;
    size_t points;
    double length;
    bool gap_overlaps;  // 4 points short, the open ends are closer than their half-widths
  };
  for (const Case& c :
       {Case{"circuit_7km", 1448, 7237.7, false}, Case{"circuit_tenth", 954, 381.6, true}}) {
    CAPTURE(c.file);
    const std::string path = kData + "/" + c.file + ".csv";
    auto t = io::load_track_file(path);
    REQUIRE_MESSAGE(t.ok(), (t.ok() ? "" : t.error().message));
    CHECK(t->closed());
    CHECK(t->spec().points.size() == c.points);
    CHECK(t->length() == doctest::Approx(c.length).epsilon(1e-3));
    CHECK(t->curvature_issues(0.15).empty());
    // s is arc length: |dc/ds| = 1 by central differences, on straights, arcs and their joins.
    double worst = 0;
    for (double s = 0; s < t->length(); s += t->length() / 997.0) {
      const double d = (t->position(s + 1e-4) - t->position(s - 1e-4)).norm() / 2e-4;
      worst = std::max(worst, std::abs(d - 1.0));
    }
    CHECK(worst < 1e-4);
    // The seam is smooth: no kink where the last point joins the first.
    CHECK(std::abs(t->curvature(0.0)) < 0.05);

    // Forced open, the ends overlap; the message says how the file would read without it.
    io::TrackFileOptions open;
    open.closed = false;
    auto refused = io::load_track_file(path, open);
    REQUIRE(!refused.ok());
    CHECK(refused.error().code == solver::ErrorCode::invalid_track);
    CHECK(count(refused.error().message, "overlaps itself") == 1);
    CHECK(count(refused.error().message, "forced open by the closed option") == 1);
    CHECK(count(refused.error().message, "without it the file reads as closed") == 1);

    // Its last four points missing, the gap (five spacings) is too wide to close by itself: read
    // as open. At 1:10 the open ends overlap and the message says how to force it closed.
    std::ifstream in(path);
    std::stringstream text;
    text << in.rdbuf();
    std::string csv = text.str();
    for (int k = 0; k < 4; ++k) csv.erase(csv.rfind('\n', csv.size() - 2) + 1);
    io::TrackReading how;
    auto spec = io::parse_tum_csv(csv, {}, &how);
    REQUIRE(spec.ok());
    CHECK(!spec->closed);
    CHECK(how.closed_by == io::TrackReading::ClosedBy::open_ends);
    CHECK(how.gap == doctest::Approx(5 * how.spacing).epsilon(1e-3));
    auto built = io::build_read_track(*spec, how);
    CHECK(built.ok() == !c.gap_overlaps);
    if (!built.ok()) {
      CHECK(count(built.error().message, "read as an open track: its last point is 2 m") == 1);
      CHECK(count(built.error().message,
                  "force it closed (rapid: --closed; upload: ?closed=true)") == 1);
    }
    io::TrackFileOptions closed;
    closed.closed = true;
    auto forced = io::parse_tum_csv(csv, closed, &how);
    REQUIRE(forced.ok());
    auto ok = io::build_read_track(*forced, how);
    CHECK_MESSAGE(ok.ok(), (ok.ok() ? "" : ok.error().message));
  }
}

TEST_CASE("TUM CSV: open defaults and overrides") {
  auto t = io::load_track_file(kData + "/chicane_open.csv");
  REQUIRE_MESSAGE(t.ok(), (t.ok() ? "" : t.error().message));
  CHECK(!t->closed());
  CHECK(t->name() == "chicane_open");
  CHECK(t->start_s() == solver::kDefaultOpenStartOffset);
  CHECK(t->finish_s() == doctest::Approx(t->length()));
  CHECK(t->curvature_issues(0.15).empty());
  CHECK(t->position(0).norm() < 1e-9);  // the first point (isApprox to zero is exact equality)

  io::TrackFileOptions o;
  o.start_s = 5.0;
  o.finish_s = 20.0;
  o.name = "mine";
  auto t2 = io::load_track_file(kData + "/chicane_open.csv", o);
  REQUIRE(t2.ok());
  CHECK(t2->start_s() == 5.0);
  CHECK(t2->finish_s() == 20.0);
  CHECK(t2->name() == "mine");
}

TEST_CASE("TUM CSV: the kidney test track is closed, curvy and valid") {
  auto t = io::load_track_file(kData + "/kidney.csv");
  REQUIRE_MESSAGE(t.ok(), (t.ok() ? "" : t.error().message));
  CHECK(t->closed());
  CHECK(t->length() > 40);
  CHECK(t->length() < 60);
  CHECK(t->start_s() == 0);
  CHECK(t->curvature_issues(0.15).empty());
  CHECK(t->spec().points.size() == 100);
  io::TrackFileOptions o;
  o.laps = 3;
  auto t3 = io::load_track_file(kData + "/kidney.csv", o);
  REQUIRE(t3.ok());
  CHECK(t3->finish_s() == doctest::Approx(3 * t3->length()));
  // A bend the other way: the limacon's dimple turns right.
  bool right = false;
  for (double s = 0; s < t->length(); s += 0.5) right = right || t->curvature(s) < -0.1;
  CHECK(right);
}

TEST_CASE("TUM CSV: malformed lines are reported with their number") {
  auto missing = io::load_track_file(kData + "/malformed.csv");
  REQUIRE(!missing.ok());
  CHECK(missing.error().code == ErrorCode::parse_error);
  CHECK_MESSAGE(missing.error().message.find("line 5: expected 4 comma-separated numbers") !=
                    std::string::npos,
                missing.error().message);
  CHECK(missing.error().message.find("got 3") != std::string::npos);
  auto nan = io::load_track_file(kData + "/bad_number.csv");
  REQUIRE(!nan.ok());
  CHECK_MESSAGE(
      nan.error().message.find("line 4: field 3 ('x') is not a number") != std::string::npos,
      nan.error().message);
  auto few = io::parse_tum_csv("# only a header\n\n");
  CHECK(!few.ok());
  // Geometry errors come from Track::build, prefixed with the path.
  const std::string path = "/tmp/rapid_test_neg_width.csv";
  REQUIRE(io::write_text_file(path, "0,0,1,1\n1,0,1,1\n2,0,-1,1\n3,0,1,1\n4,0,1,1\n").ok());
  auto neg = io::load_track_file(path);
  REQUIRE(!neg.ok());
  CHECK(neg.error().code == ErrorCode::invalid_track);
  CHECK(neg.error().message.find("point 2") != std::string::npos);
  auto none = io::load_track_file("/nonexistent/track.csv");
  REQUIRE(!none.ok());
  CHECK(none.error().code == ErrorCode::io_error);
  auto ext = io::load_track_file(kData + "/make_tracks.py");
  REQUIRE(!ext.ok());
  CHECK(ext.error().message.find("extension") != std::string::npos);
}

TEST_CASE("JSON: round trip of every built-in track and a CSV track") {
  std::vector<solver::Track> tracks;
  for (const auto& name : sim::builtin_track_names()) tracks.push_back(*sim::builtin_track(name));
  tracks.push_back(*io::load_track_file(kData + "/kidney.csv"));
  for (const auto& t : tracks) {
    CAPTURE(t.name());
    const std::string text = io::track_to_json(t);
    auto spec = io::parse_track_json(text);
    REQUIRE_MESSAGE(spec.ok(), (spec.ok() ? "" : spec.error().message));
    auto back = solver::Track::build(*spec);
    REQUIRE(back.ok());
    CHECK(back->name() == t.name());
    CHECK(back->closed() == t.closed());
    CHECK(back->laps() == t.laps());
    CHECK(back->length() == t.length());
    CHECK(back->start_s() == t.start_s());
    CHECK(back->finish_s() == t.finish_s());
    REQUIRE(back->spec().points.size() == t.spec().points.size());
    for (size_t i = 0; i < t.spec().points.size(); ++i) {
      CHECK(back->spec().points[i].x == t.spec().points[i].x);
      CHECK(back->spec().points[i].w_left == t.spec().points[i].w_left);
    }
    CHECK(io::track_to_json(*back) == text);
  }
}

TEST_CASE("JSON: unknown and ill-typed fields are clear errors") {
  auto expect = [](const std::string& text, const std::string& field, const std::string& msg) {
    auto r = io::parse_track_json(text);
    REQUIRE(!r.ok());
    CHECK(r.error().code == ErrorCode::parse_error);
    CHECK(r.error().field == field);
    CHECK_MESSAGE(r.error().message.find(msg) != std::string::npos, r.error().message);
  };
  const std::string pts = R"("points": [[0,0,1,1],[1,0,1,1],[2,0,1,1],[3,0,1,1]])";
  expect("{" + pts + ", \"colour\": 1}", "colour", "unknown field 'colour'");
  expect("{" + pts + ", \"closed\": 1}", "closed", "must be a boolean");
  expect("{" + pts + ", \"laps\": 1.5}", "laps", "an integer");
  expect("{" + pts + ", \"name\": 3}", "name", "a string");
  expect(R"({"points": [[0,0,1],[1,0,1,1]]})", "points[0]", "4 numbers");
  expect(R"({"points": [[0,0,1,"a"]]})", "points[0][3]", "must be a number");
  expect(R"({"name": "x"})", "points", "missing field 'points'");
  expect("[1, 2]", "", "JSON object");
  auto bad = io::parse_track_json("{\n\"points\": [\n  [0, 0, 1, 1],,\n]}");
  REQUIRE(!bad.ok());
  CHECK_MESSAGE(bad.error().message.find("line 3") != std::string::npos, bad.error().message);
  auto ok = io::parse_track_json("{" + pts + R"(, "start_s": 0.5, "finish_s": null, "laps": 2})");
  REQUIRE(ok.ok());
  CHECK(*ok->start_s == 0.5);
  CHECK(!ok->finish_s);
  CHECK(ok->laps == 2);
}

TEST_CASE("resolve_track: built-in names, then files") {
  auto oval = io::resolve_track("oval");
  REQUIRE(oval.ok());
  CHECK(oval->name() == "oval");
  io::TrackFileOptions o;
  o.laps = 2;
  auto two = io::resolve_track("oval", o);
  REQUIRE(two.ok());
  CHECK(two->finish_s() == doctest::Approx(2 * two->length()));
  auto file = io::resolve_track(kData + "/kidney.csv");
  REQUIRE(file.ok());
  CHECK(file->name() == "kidney");
  const std::string json_path = "/tmp/rapid_test_track.json";
  REQUIRE(io::write_text_file(json_path, io::track_to_json(*oval)).ok());
  auto js = io::resolve_track(json_path);
  REQUIRE(js.ok());
  CHECK(js->length() == oval->length());
  auto unknown = io::resolve_track("no_such_track");
  REQUIRE(!unknown.ok());
  CHECK(unknown.error().field == "track");
  CHECK(unknown.error().message.find("hairpin") != std::string::npos);
}

TEST_CASE("SVG: track layers, agents, markers, collisions") {
  auto t = std::make_shared<const solver::Track>(*sim::builtin_track("hairpin"));
  io::SvgScene scene;
  scene.track = t;
  scene.title = "hairpin <test> & co";
  for (int a = 0; a < 3; ++a) {
    io::SvgAgentPath p;
    p.label = "agent " + std::to_string(a);
    for (int k = 0; k <= 40; ++k) {
      const double s = 1.0 + 0.5 * k;
      p.points.push_back(t->position(s) + (0.5 - 0.5 * a) * t->normal(s));
    }
    p.marker_every = 10;
    scene.agents.push_back(p);
  }
  scene.collisions = {t->position(8.0), t->position(12.0)};
  const std::string svg = io::render_svg(scene);
  CHECK(io::write_text_file("/tmp/rapid_race_scene.svg", svg).ok());
  CHECK(svg.rfind("<svg", 0) == 0);
  CHECK(svg.find("</svg>") != std::string::npos);
  CHECK(count(svg, "<polyline") == 3);
  CHECK(count(svg, "class=\"agent-marker\"") == 3 * 5);  // samples 0, 10, 20, 30, 40
  CHECK(count(svg, "class=\"collision\"") == 2);
  CHECK(count(svg, "class=\"start-line\"") == 1);
  CHECK(count(svg, "class=\"finish-line\"") == 1);
  CHECK(svg.find("#8b4513") != std::string::npos);  // brown start
  CHECK(svg.find("#ffd700") != std::string::npos);  // gold finish
  CHECK(count(svg, "class=\"edge\"") == 2);
  CHECK(count(svg, "class=\"asphalt\"") == 1);
  CHECK(svg.find("stroke-dasharray") != std::string::npos);
  CHECK(count(svg, "class=\"scale-bar\"") == 1);
  CHECK(svg.find("hairpin &lt;test&gt; &amp; co") != std::string::npos);
  CHECK(svg.find(io::agent_color(0)) != std::string::npos);
  CHECK(svg.find("agent 2</text>") != std::string::npos);
  CHECK(io::agent_color(0) == "#2ca02c");  // green
  CHECK(io::agent_color(1) == "#1f77b4");  // blue
  CHECK(io::agent_color(2) == "#ff7f0e");  // orange
  CHECK(io::agent_color(3) == "#9467bd");  // purple

  io::SvgScene bare;
  bare.track = t;
  const std::string plain = io::render_svg(bare);
  CHECK(count(plain, "<polyline") == 0);
  CHECK(plain.find(">hairpin</text>") != std::string::npos);  // title defaults to the name
  CHECK(io::render_svg(io::SvgScene{}).find("no track") != std::string::npos);
  auto bad = io::write_text_file("/nonexistent/dir/x.svg", svg);
  REQUIRE(!bad.ok());
  CHECK(bad.error().code == ErrorCode::io_error);
}

TEST_CASE("SVG: every built-in and test track renders (written to /tmp for a look)") {
  std::vector<std::shared_ptr<const solver::Track>> tracks;
  for (const auto& name : sim::builtin_track_names())
    tracks.push_back(std::make_shared<const solver::Track>(*sim::builtin_track(name)));
  for (const char* f : {"/kidney.csv", "/chicane_open.csv"})
    tracks.push_back(std::make_shared<const solver::Track>(*io::load_track_file(kData + f)));
  for (const auto& t : tracks) {
    io::SvgScene scene;
    scene.track = t;
    const std::string svg = io::render_svg(scene);
    CHECK(io::write_text_file("/tmp/rapid_track_" + t->name() + ".svg", svg).ok());
  }
}

TEST_CASE("track JSON: a number beyond a double is a parse error, not an exception") {
  // nlohmann throws out_of_range (not parse_error) for 1e400; found by fuzz_track_files' seeds.
  auto r = rapid::io::parse_track_json(R"({"points": [[0, 0, 1, 1e400]]})");
  REQUIRE_FALSE(r.ok());
  CHECK(r.error().code == rapid::solver::ErrorCode::parse_error);
}
