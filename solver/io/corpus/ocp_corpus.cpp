#include "ocp_corpus.hpp"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "ocp_tnlp.hpp"
#include "rapid/io/track_files.hpp"

namespace rapid::io {

using nlohmann::json;
using solver::ErrorCode;
using solver::make_error;
using solver::Result;
namespace sd = solver::detail;

namespace {

json vec(const std::vector<double>& v) {
  return json(v);
}
json vec(const Eigen::VectorXd& v) {
  return json(std::vector<double>(v.data(), v.data() + v.size()));
}
Eigen::VectorXd to_eigen(const json& j) {
  const std::vector<double> v = j.get<std::vector<double>>();
  return Eigen::Map<const Eigen::VectorXd>(v.data(), static_cast<Eigen::Index>(v.size()));
}

json problem_json(const sd::OcpProblem& p, const std::string& track) {
  json agents = json::array();
  for (const auto& a : p.agents) {
    const auto& l = a.limits;
    agents.push_back({{"id", a.id},
                      {"model", solver::to_string(a.model->kind())},
                      {"limits",
                       {{"v_max", l.v_max},
                        {"v_min", l.v_min},
                        {"a_min", l.a_min},
                        {"a_max", l.a_max},
                        {"omega_max", l.omega_max},
                        {"radius", l.radius}}},
                      {"x0", vec(a.x0)},
                      {"w", a.progress_weight},
                      {"s_hint", vec(a.s_hint)},
                      {"track_constraint", a.track_constraint},
                      {"soft_track", a.soft_track}});
  }
  json obstacles = json::array();
  for (const auto& o : p.obstacles) {
    json pts = json::array();
    for (const auto& q : o.p) pts.push_back({q.x(), q.y()});
    obstacles.push_back({{"id", o.id}, {"p", pts}});
  }
  json pair_costs = json::array(), collisions = json::array(), linear = json::array(),
       half = json::array();
  for (const auto& c : p.pair_costs)
    pair_costs.push_back({c.a, c.b.obstacle ? 1 : 0, c.b.index, c.t, c.weight});
  for (const auto& c : p.collisions)
    collisions.push_back({c.a, c.b.obstacle ? 1 : 0, c.b.index, c.t, c.d_min, c.soft ? 1 : 0});
  for (const auto& c : p.linear_costs) linear.push_back({c.a, c.t, c.c.x(), c.c.y()});
  for (const auto& h : p.half_planes)
    half.push_back({h.a, h.t, h.other_id, h.n.x(), h.n.y(), h.b, h.soft ? 1 : 0});
  return {{"T", p.T},
          {"dt", p.dt},
          {"soft_penalty", p.soft_penalty},
          {"track", track},
          {"agents", agents},
          {"obstacles", obstacles},
          {"pair_costs", pair_costs},
          {"collisions", collisions},
          {"linear_costs", linear},
          {"half_planes", half}};
}

}  // namespace

std::string corpus_line(const CorpusEntry& e) {
  json start = {{"warm", e.warm}, {"has_duals", e.has_duals}, {"x", vec(e.start.x)}};
  if (e.has_duals) {
    start["z_l"] = vec(e.start.z_l);
    start["z_u"] = vec(e.start.z_u);
    start["lambda"] = vec(e.start.lambda);
  }
  const auto& s = e.source;
  const auto& r = e.production;
  json j = {{"id", e.id},
            {"labels", e.labels},
            {"source",
             {{"scenario", s.scenario},
              {"seed", s.seed},
              {"step", s.step},
              {"agent", s.agent},
              {"planner", s.planner},
              {"purpose", s.purpose},
              {"round", s.round}}},
            {"problem", problem_json(e.problem, e.track)},
            {"start", start},
            {"settings", {{"max_iterations", e.max_iterations}, {"tolerance", e.tolerance}}},
            {"at_start", {{"objective", e.start_objective}, {"g_l1", e.start_g_l1}}},
            {"production",
             {{"status", r.status},
              {"iterations", r.iterations},
              {"objective", r.objective},
              {"E", r.kkt_error},
              {"active_collision_rows", r.active_collision_rows}}}};
  return j.dump();
}

namespace {

Result<CorpusEntry> parse_entry(
    const json& j, const std::map<std::string, std::shared_ptr<const solver::Track>>& tracks) {
  CorpusEntry e;
  e.id = j.at("id").get<std::string>();
  e.labels = j.at("labels").get<std::vector<std::string>>();
  const json& s = j.at("source");
  e.source.scenario = s.at("scenario").get<std::string>();
  e.source.seed = s.at("seed").get<unsigned long long>();
  e.source.step = s.at("step").get<int>();
  e.source.agent = s.at("agent").get<int>();
  e.source.planner = s.at("planner").get<std::string>();
  e.source.purpose = s.at("purpose").get<std::string>();
  e.source.round = s.at("round").get<int>();

  const json& pj = j.at("problem");
  sd::OcpProblem& p = e.problem;
  p.T = pj.at("T").get<int>();
  p.dt = pj.at("dt").get<double>();
  p.soft_penalty = pj.at("soft_penalty").get<double>();
  if (p.T < 1 || p.T > 1000 || !(p.dt > 0))
    return make_error(ErrorCode::parse_error, "T must be in [1, 1000] and dt positive",
                      "problem.T");
  e.track = pj.at("track").get<std::string>();
  const auto it = tracks.find(e.track);
  if (it == tracks.end())
    return make_error(ErrorCode::parse_error, "unknown corpus track '" + e.track + "'",
                      "problem.track");
  e.track_owner = it->second;
  p.track = e.track_owner.get();
  for (const json& aj : pj.at("agents")) {
    sd::OcpAgent a;
    a.id = aj.at("id").get<int>();
    solver::ModelKind kind;
    if (!solver::parse_model_kind(aj.at("model").get<std::string>(), &kind))
      return make_error(ErrorCode::parse_error, "unknown model", "problem.agents.model");
    e.model_owners.push_back(solver::make_dynamics(kind));
    a.model = e.model_owners.back().get();
    const json& l = aj.at("limits");
    a.limits.v_max = l.at("v_max").get<double>();
    a.limits.v_min = l.at("v_min").get<double>();
    a.limits.a_min = l.at("a_min").get<double>();
    a.limits.a_max = l.at("a_max").get<double>();
    a.limits.omega_max = l.at("omega_max").get<double>();
    a.limits.radius = l.at("radius").get<double>();
    a.x0 = to_eigen(aj.at("x0"));
    a.progress_weight = aj.at("w").get<double>();
    a.s_hint = aj.at("s_hint").get<std::vector<double>>();
    a.track_constraint = aj.at("track_constraint").get<bool>();
    a.soft_track = aj.at("soft_track").get<bool>();
    if (a.x0.size() != a.model->nx() || static_cast<int>(a.s_hint.size()) != p.T + 1)
      return make_error(ErrorCode::parse_error, "agent sizes do not match the model and T",
                        "problem.agents");
    p.agents.push_back(std::move(a));
  }
  for (const json& oj : pj.at("obstacles")) {
    sd::OcpObstacle o;
    o.id = oj.at("id").get<int>();
    for (const json& q : oj.at("p")) o.p.emplace_back(q.at(0).get<double>(), q.at(1).get<double>());
    p.obstacles.push_back(std::move(o));
  }
  for (const json& c : pj.at("pair_costs"))
    p.pair_costs.push_back({c.at(0).get<int>(),
                            {c.at(1).get<int>() != 0, c.at(2).get<int>()},
                            c.at(3).get<int>(),
                            c.at(4).get<double>()});
  for (const json& c : pj.at("collisions"))
    p.collisions.push_back({c.at(0).get<int>(),
                            {c.at(1).get<int>() != 0, c.at(2).get<int>()},
                            c.at(3).get<int>(),
                            c.at(4).get<double>(),
                            c.at(5).get<int>() != 0});
  for (const json& c : pj.at("linear_costs"))
    p.linear_costs.push_back({c.at(0).get<int>(), c.at(1).get<int>(),
                              Eigen::Vector2d(c.at(2).get<double>(), c.at(3).get<double>())});
  for (const json& c : pj.at("half_planes")) {
    sd::OcpHalfPlane h;
    h.a = c.at(0).get<int>();
    h.t = c.at(1).get<int>();
    h.other_id = c.at(2).get<int>();
    h.n = Eigen::Vector2d(c.at(3).get<double>(), c.at(4).get<double>());
    h.b = c.at(5).get<double>();
    h.soft = c.at(6).get<int>() != 0;
    p.half_planes.push_back(h);
  }
  // Indices must stay inside the lists (a corrupt line must not crash the evaluator).
  const int K = static_cast<int>(p.agents.size()), O = static_cast<int>(p.obstacles.size());
  auto other_ok = [&](const sd::Other& b) {
    return b.index >= 0 && b.index < (b.obstacle ? O : K);
  };
  auto t_ok = [&](int t) { return t >= 1 && t <= p.T; };
  for (const auto& o : p.obstacles)
    if (static_cast<int>(o.p.size()) != p.T + 1)
      return make_error(ErrorCode::parse_error, "obstacle path size", "problem.obstacles");
  for (const auto& c : p.pair_costs)
    if (c.a < 0 || c.a >= K || !other_ok(c.b) || !t_ok(c.t))
      return make_error(ErrorCode::parse_error, "bad pair cost", "problem.pair_costs");
  for (const auto& c : p.collisions)
    if (c.a < 0 || c.a >= K || !other_ok(c.b) || !t_ok(c.t))
      return make_error(ErrorCode::parse_error, "bad collision", "problem.collisions");
  for (const auto& c : p.linear_costs)
    if (c.a < 0 || c.a >= K || !t_ok(c.t))
      return make_error(ErrorCode::parse_error, "bad linear cost", "problem.linear_costs");
  for (const auto& h : p.half_planes)
    if (h.a < 0 || h.a >= K || !t_ok(h.t))
      return make_error(ErrorCode::parse_error, "bad half-plane", "problem.half_planes");

  const json& st = j.at("start");
  e.warm = st.at("warm").get<bool>();
  e.has_duals = st.at("has_duals").get<bool>();
  e.start.x = st.at("x").get<std::vector<double>>();
  const sd::OcpTnlp layout(p);
  const size_t n = layout.num_variables(), m = layout.num_constraints();
  if (e.start.x.size() != n)
    return make_error(ErrorCode::parse_error, "start.x has the wrong size", "start.x");
  if (e.has_duals) {
    e.start.z_l = st.at("z_l").get<std::vector<double>>();
    e.start.z_u = st.at("z_u").get<std::vector<double>>();
    e.start.lambda = st.at("lambda").get<std::vector<double>>();
    if (e.start.z_l.size() != n || e.start.z_u.size() != n || e.start.lambda.size() != m)
      return make_error(ErrorCode::parse_error, "start duals have the wrong size", "start");
  } else {
    e.start.z_l.assign(n, 0.0);
    e.start.z_u.assign(n, 0.0);
    e.start.lambda.assign(m, 0.0);
  }
  e.max_iterations = j.at("settings").at("max_iterations").get<int>();
  e.tolerance = j.at("settings").at("tolerance").get<double>();
  e.start_objective = j.at("at_start").at("objective").get<double>();
  e.start_g_l1 = j.at("at_start").at("g_l1").get<double>();
  const json& r = j.at("production");
  e.production.status = r.at("status").get<std::string>();
  e.production.iterations = r.at("iterations").get<int>();
  e.production.objective = r.at("objective").get<double>();
  e.production.kkt_error = r.at("E").get<double>();
  e.production.active_collision_rows = r.at("active_collision_rows").get<int>();
  return e;
}

}  // namespace

Result<CorpusEntry> parse_corpus_line(
    std::string_view line,
    const std::map<std::string, std::shared_ptr<const solver::Track>>& tracks) {
  try {
    const json j = json::parse(line);
    return parse_entry(j, tracks);
  } catch (const std::exception& ex) {
    return make_error(ErrorCode::parse_error, std::string("corpus line: ") + ex.what());
  }
}

Result<Corpus> load_corpus(const std::string& folder, int every) {
  namespace fs = std::filesystem;
  Corpus c;
  std::error_code ec;
  std::vector<fs::path> track_files, lines_files;
  for (const auto& f : fs::directory_iterator(fs::path(folder) / "tracks", ec))
    if (f.path().extension() == ".json") track_files.push_back(f.path());
  if (ec) return make_error(ErrorCode::io_error, "cannot list " + folder + "/tracks", "corpus");
  for (const auto& f : fs::directory_iterator(folder, ec))
    if (f.path().extension() == ".jsonl") lines_files.push_back(f.path());
  std::sort(track_files.begin(), track_files.end());
  std::sort(lines_files.begin(), lines_files.end());
  for (const auto& f : track_files) {
    auto t = load_track_file(f.string());
    if (!t) return t.error();
    c.tracks[f.stem().string()] = std::make_shared<const solver::Track>(std::move(*t));
  }
  for (const auto& f : lines_files) {
    std::ifstream in(f);
    if (!in) return make_error(ErrorCode::io_error, "cannot read " + f.string(), "corpus");
    std::string line;
    int k = 0;
    while (std::getline(in, line)) {
      if (line.empty()) continue;
      if (k++ % std::max(1, every) != 0) continue;
      auto e = parse_corpus_line(line, c.tracks);
      if (!e) {
        solver::Error err = e.error();
        err.message = f.filename().string() + ":" + std::to_string(k) + ": " + err.message;
        return err;
      }
      c.entries.push_back(std::move(*e));
    }
  }
  return c;
}

}  // namespace rapid::io
