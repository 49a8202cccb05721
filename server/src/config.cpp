#include "config.hpp"

#include <cstdlib>

namespace rapid::server {

Expected<bool> read_config_json(std::string_view text, ServerConfig* config) {
  auto doc = parse_json_body(text);
  if (!doc) return doc.error();
  ObjectReader top(*doc, "");
  if (auto v = top.string("listen")) config->listen = *v;
  if (auto v = top.string("state_dir")) config->state_dir = *v;
  if (auto v = top.string("web_root")) config->web_root = *v;
  if (auto v = top.integer("workers")) config->workers = *v;
  if (auto v = top.boolean("demo")) config->demo = *v;
  if (auto v = top.boolean("protect_reads")) config->protect_reads = *v;
  if (top.has("token")) {
    top.fail(api_error(400, "unknown_field",
                       "the token is not read from the config file: use --token or RAPID_TOKEN",
                       "token"));
  }
  if (const Json* l = top.object("limits")) {
    ObjectReader r(*l, "limits");
    Limits& x = config->limits;
    auto set_int = [&](const char* key, int* out, int lo) {
      if (auto v = r.integer(key)) {
        if (*v < lo) {
          r.fail(api_error(422, "out_of_range", "must be at least " + std::to_string(lo),
                           r.field(key)));
        }
        *out = *v;
      }
    };
    auto set_pos = [&](const char* key, double* out) {
      if (auto v = r.number(key)) {
        if (*v <= 0) r.fail(api_error(422, "out_of_range", "must be positive", r.field(key)));
        *out = *v;
      }
    };
    set_int("max_agents", &x.max_agents, 1);
    set_int("max_horizon", &x.max_horizon, 1);
    set_pos("min_dt", &x.min_dt);
    set_pos("max_dt", &x.max_dt);
    set_int("max_races", &x.max_races, 1);
    if (auto v = r.integer("max_body_bytes")) {
      if (*v < 1024)
        r.fail(api_error(422, "out_of_range", "at least 1024", r.field("max_body_bytes")));
      x.max_body_bytes = static_cast<std::size_t>(*v);
    }
    set_int("max_track_points", &x.max_track_points, 4);
    set_pos("max_track_length_m", &x.max_track_length_m);
    set_pos("state_margin_m", &x.state_margin_m);
    set_pos("max_speed", &x.max_speed);
    set_int("queue_per_race", &x.queue_per_race, 1);
    set_int("queue_per_worker", &x.queue_per_worker, 1);
    set_int("max_connections", &x.max_connections, 1);
    set_int("request_timeout_ms", &x.request_timeout_ms, 1);
    set_int("deadline_margin_ms", &x.deadline_margin_ms, 0);
    set_int("idle_timeout_ms", &x.idle_timeout_ms, 1);
    set_int("linger_ms", &x.linger_ms, 0);
    if (auto v = r.integer("linger_bytes")) {
      if (*v < 0)
        r.fail(api_error(422, "out_of_range", "must be at least 0", r.field("linger_bytes")));
      x.linger_bytes = static_cast<std::size_t>(*v);
    }
    set_int("max_log_records", &x.max_log_records, 1);
    set_int("max_sim_steps", &x.max_sim_steps, 1);
    r.finish();
    if (!r.ok()) return r.error();
    if (x.min_dt > x.max_dt) {
      return api_error(422, "out_of_range", "min_dt above max_dt", "limits.min_dt");
    }
  }
  top.finish();
  if (!top.ok()) return top.error();
  if (config->workers < 0) return api_error(422, "out_of_range", "workers >= 0", "workers");
  return true;
}

Json limits_json(const Limits& x) {
  return Json{{"max_agents", x.max_agents},
              {"max_horizon", x.max_horizon},
              {"min_dt", x.min_dt},
              {"max_dt", x.max_dt},
              {"max_races", x.max_races},
              {"max_body_bytes", x.max_body_bytes},
              {"max_track_points", x.max_track_points},
              {"max_track_length_m", x.max_track_length_m},
              {"state_margin_m", x.state_margin_m},
              {"max_speed", x.max_speed},
              {"queue_per_race", x.queue_per_race},
              {"queue_per_worker", x.queue_per_worker},
              {"max_connections", x.max_connections},
              {"request_timeout_ms", x.request_timeout_ms},
              {"deadline_margin_ms", x.deadline_margin_ms},
              {"idle_timeout_ms", x.idle_timeout_ms},
              {"linger_ms", x.linger_ms},
              {"linger_bytes", x.linger_bytes},
              {"max_log_records", x.max_log_records},
              {"max_sim_steps", x.max_sim_steps}};
}

Limits unlimited_definitions() {
  Limits l;
  l.max_agents = 1 << 20;
  l.max_horizon = 1 << 20;
  l.min_dt = 0;
  l.max_dt = 1e9;
  l.max_speed = 1e9;
  l.max_sim_steps = 1 << 30;
  return l;
}

std::string default_state_dir() {
  if (const char* xdg = std::getenv("XDG_STATE_HOME"); xdg && *xdg) {
    return std::string(xdg) + "/rapid";
  }
  if (const char* home = std::getenv("HOME"); home && *home) {
    return std::string(home) + "/.local/state/rapid";
  }
  return "./rapid-state";
}

}  // namespace rapid::server
