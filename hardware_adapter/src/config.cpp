#include "rapid/adapter/config.hpp"

#include <fstream>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>

namespace rapid::adapter {

using nlohmann::json;

namespace {

constexpr double kDegToRad = 3.14159265358979323846 / 180.0;

// Reads known keys of one object, reporting unknown ones (a typo must not silently fly defaults).
class Reader {
 public:
  Reader(const json& j, std::string path, std::vector<std::string>* errors)
      : j_(j), path_(std::move(path)), errors_(errors) {
    if (!j_.is_object()) errors_->push_back(path_ + ": expected an object");
  }
  ~Reader() {
    if (!j_.is_object()) return;
    for (auto& [k, v] : j_.items())
      if (!seen_.count(k)) errors_->push_back(prefix() + k + ": unknown field");
  }
  template <class T>
  void get(const char* key, T* out) {
    seen_.insert(key);
    if (!j_.is_object()) return;
    auto it = j_.find(key);
    if (it == j_.end()) return;
    try {
      *out = it->get<T>();
    } catch (const std::exception&) {
      errors_->push_back(prefix() + key + ": wrong type");
    }
  }
  template <class T>
  void get(const char* key, std::optional<T>* out) {
    T v{};
    seen_.insert(key);
    if (!j_.is_object() || !j_.contains(key)) return;
    get(key, &v);
    *out = v;
  }
  const json* sub(const char* key) {
    seen_.insert(key);
    if (!j_.is_object()) return nullptr;
    auto it = j_.find(key);
    return it == j_.end() ? nullptr : &*it;
  }
  std::string prefix() const { return path_.empty() ? "" : path_ + "."; }

 private:
  const json& j_;
  std::string path_;
  std::vector<std::string>* errors_;
  std::set<std::string> seen_;
};

}  // namespace

std::vector<std::string> AdapterConfig::controlled_ids() const {
  std::vector<std::string> out;
  for (const auto& a : agents)
    if (a.controlled) out.push_back(a.id);
  return out;
}

std::vector<std::string> AdapterConfig::validate() const {
  std::vector<std::string> e;
  if (port <= 0 || port > 65535) e.push_back("port: 1..65535");
  if (race_id.empty() && track.empty()) e.push_back("track: required without race_id");
  if (!(rate_hz >= 1 && rate_hz <= 100)) e.push_back("rate_hz: 1..100");
  if (horizon < 1) e.push_back("horizon: >= 1");
  if (!(plan_timeout_ms > 0)) e.push_back("plan_timeout_ms: > 0");
  if (!(setpoint_keepalive_s >= 0.02 && setpoint_keepalive_s <= 0.35)) {
    e.push_back("setpoint_keepalive_s: 0.02..0.35 (the firmware levels after 0.5 s)");
  }
  if (plan_timeout_ms >= 1000.0 / rate_hz) e.push_back("plan_timeout_ms: below the period");
  if (!(altitude_m >= safety.z_min && altitude_m <= safety.z_max))
    e.push_back("altitude_m: inside [safety.z_min, safety.z_max]");
  if (!(safety.mocap_hold_s > 0 && safety.mocap_land_s > safety.mocap_hold_s))
    e.push_back("safety.mocap_land_s: > safety.mocap_hold_s > 0");
  if (!(safety.daemon_land_s > 0)) e.push_back("safety.daemon_land_s: > 0");
  if (!(safety.max_step_m > 0)) e.push_back("safety.max_step_m: > 0");
  if (!(safety.geofence_margin_m >= 0)) e.push_back("safety.geofence_margin_m: >= 0");
  if (!(velocity_tau_s >= 0)) e.push_back("velocity_tau_s: >= 0");
  if (agents.empty()) e.push_back("agents: at least one");
  std::set<std::string> ids, frames;
  bool any_controlled = false;
  for (std::size_t i = 0; i < agents.size(); ++i) {
    const auto& a = agents[i];
    const std::string p = "agents[" + std::to_string(i) + "].";
    if (a.id.empty()) e.push_back(p + "id: required");
    if (!ids.insert(a.id).second) e.push_back(p + "id: duplicate");
    if (!frames.insert(a.mocap_frame).second) e.push_back(p + "mocap_frame: duplicate");
    if (a.planner != "rapid" && a.planner != "reactive" && a.planner != "seibr")
      e.push_back(p + "planner: rapid | reactive | seibr");
    if (a.model != "quadrotor" && a.model != "dubins") e.push_back(p + "model: quadrotor | dubins");
    if (a.heading != "pose" && a.heading != "velocity") e.push_back(p + "heading: pose | velocity");
    any_controlled |= a.controlled;
  }
  if (!agents.empty() && !any_controlled) e.push_back("agents: none is controlled");
  if (source != "sim" && source != "replay" && source != "ros-tf")
    e.push_back("source: sim | replay | ros-tf");
  if (source == "replay" && replay_path.empty()) e.push_back("replay_path: required for replay");
  if (sink != "sim" && sink != "crazyswarm-ros") e.push_back("sink: sim | crazyswarm-ros");
  if (!sim_start.empty() && sim_start.size() != agents.size())
    e.push_back("sim_start: one [x, y] per agent");
  for (const auto& s : sim_start)
    if (s.size() != 2) e.push_back("sim_start: rows of [x, y]");
  return e;
}

std::optional<AdapterConfig> parse_config(const std::string& text, std::string* error) {
  json j = json::parse(text, nullptr, false);
  if (j.is_discarded()) {
    *error = "the configuration is not JSON";
    return std::nullopt;
  }
  AdapterConfig c;
  std::vector<std::string> errors;
  {
    Reader r(j, "", &errors);
    if (const json* d = r.sub("daemon")) {
      Reader rd(*d, "daemon", &errors);
      rd.get("host", &c.host);
      rd.get("port", &c.port);
      rd.get("token", &c.token);
      rd.get("race_id", &c.race_id);
      rd.get("track", &c.track);
      rd.get("plan_deadline_ms", &c.plan_deadline_ms);
      rd.get("plan_timeout_ms", &c.plan_timeout_ms);
      rd.get("delete_race_at_exit", &c.delete_race_at_exit);
    }
    r.get("rate_hz", &c.rate_hz);
    r.get("horizon", &c.horizon);
    r.get("altitude_m", &c.altitude_m);
    r.get("takeoff_duration_s", &c.takeoff_duration_s);
    r.get("land_duration_s", &c.land_duration_s);
    r.get("yaw_deg", &c.yaw_deg);
    r.get("setpoint_keepalive_s", &c.setpoint_keepalive_s);
    r.get("velocity_tau_s", &c.velocity_tau_s);
    r.get("source", &c.source);
    r.get("sink", &c.sink);
    r.get("replay_path", &c.replay_path);
    r.get("world_frame", &c.world_frame);
    r.get("pid_file", &c.pid_file);
    r.get("sim_start", &c.sim_start);
    if (const json* f = r.sub("frame")) {
      Reader rf(*f, "frame", &errors);
      double theta_deg = 0;
      rf.get("theta_deg", &theta_deg);
      c.frame.theta = theta_deg * kDegToRad;
      rf.get("tx", &c.frame.tx);
      rf.get("ty", &c.frame.ty);
    }
    if (const json* s = r.sub("safety")) {
      Reader rs(*s, "safety", &errors);
      rs.get("mocap_hold_s", &c.safety.mocap_hold_s);
      rs.get("mocap_land_s", &c.safety.mocap_land_s);
      rs.get("daemon_land_s", &c.safety.daemon_land_s);
      rs.get("geofence_margin_m", &c.safety.geofence_margin_m);
      rs.get("max_step_m", &c.safety.max_step_m);
      rs.get("z_min", &c.safety.z_min);
      rs.get("z_max", &c.safety.z_max);
      rs.get("max_duration_s", &c.safety.max_duration_s);
    }
    if (const json* s = r.sub("sim")) {
      Reader rs(*s, "sim", &errors);
      rs.get("lag_tau_s", &c.sim.lag_tau_s);
      rs.get("noise_std_m", &c.sim.noise_std_m);
      rs.get("dropout", &c.sim.dropout);
      rs.get("latency_s", &c.sim.latency_s);
      rs.get("rate_hz", &c.sim.rate_hz);
      rs.get("seed", &c.sim.seed);
    }
    if (const json* a = r.sub("agents")) {
      if (!a->is_array()) errors.push_back("agents: expected an array");
      for (std::size_t i = 0; a->is_array() && i < a->size(); ++i) {
        AgentConfig ac;
        Reader ra((*a)[i], "agents[" + std::to_string(i) + "]", &errors);
        ra.get("id", &ac.id);
        ra.get("mocap_frame", &ac.mocap_frame);
        ra.get("controlled", &ac.controlled);
        ra.get("planner", &ac.planner);
        ra.get("model", &ac.model);
        ra.get("v_max", &ac.v_max);
        ra.get("heading", &ac.heading);
        if (ac.mocap_frame.empty()) ac.mocap_frame = ac.id;
        c.agents.push_back(std::move(ac));
      }
    }
  }
  for (auto& e : c.validate()) errors.push_back(e);
  if (!errors.empty()) {
    std::ostringstream out;
    for (std::size_t i = 0; i < errors.size(); ++i) out << (i ? "; " : "") << errors[i];
    *error = out.str();
    return std::nullopt;
  }
  return c;
}

std::optional<AdapterConfig> load_config(const std::string& path, std::string* error) {
  std::ifstream in(path);
  if (!in) {
    *error = "cannot read " + path;
    return std::nullopt;
  }
  std::stringstream ss;
  ss << in.rdbuf();
  auto c = parse_config(ss.str(), error);
  if (!c) *error = path + ": " + *error;
  return c;
}

}  // namespace rapid::adapter
