#pragma once
// The daemon's configuration: where it listens, where it keeps its state, its limits. Read from
// a JSON file (--config), then overridden by the command line. Defaults documented in docs/api.md
// and reported by /api/v1/info.
#include <cstddef>
#include <string>

#include "api_error.hpp"
#include "json_in.hpp"

namespace rapid::server {

struct Limits {
  int max_agents = 10;
  int max_horizon = 50;
  double min_dt = 0.01;  // [s]
  double max_dt = 1.0;   // [s]
  int max_races = 1000;
  std::size_t max_body_bytes = 1u << 20;
  int max_track_points = 20000;
  // Centerline length (as a polyline through the points) of an uploaded track: building a
  // track costs time and memory in proportion to its spline knots (docs/tracks.md: a 7 km TUM
  // circuit ~0.3 s, ~8 MB). 10 km admits every circuit of the TUM racetrack database (the
  // longest, Spa, is 7.0 km) with room to spare.
  double max_track_length_m = 10000.0;
  double state_margin_m = 5.0;  // how far outside the track's bounding box a state may be [m]
  double max_speed = 20.0;      // physical speed limit of a state [m/s]
  int queue_per_race = 8;       // plan requests waiting for one race (429 beyond)
  // Plans waiting per solve slot, and requests waiting for one worker process (503 beyond).
  int queue_per_worker = 64;
  int max_connections = 512;
  int request_timeout_ms = 10000;  // reading one request, and waiting for its worker
  int idle_timeout_ms = 60000;     // keep-alive connections with no request
  // A lingering close, after an error answered before its request was read to the end (413,
  // 431, 408, 400): what the client still sends is read and dropped until it closes, for at most
  // this long and this many bytes; then the socket is closed. 5 s: a 64 MiB body arrives in it
  // down to about 110 Mbit/s (loopback, LAN), and it is under request_timeout_ms, so a lingering
  // connection holds its thread no longer than a slow request already may. 128 MiB: twice the
  // largest body promised a clean answer (64 MiB), and on fast links (loopback: GB/s) the bound
  // that ends the reading of a client that sends without end.
  int linger_ms = 5000;  // 0: closed at once
  std::size_t linger_bytes = 128u << 20;
  int max_log_records = 1000000;  // per race; more is refused (never silently dropped)
  // A simulation's max_steps, given or by default (sim::default_max_steps: a 7.2 km lap with
  // Dubins' default 2.5 m/s needs ~58000).
  int max_sim_steps = 100000;
  // A plan with a deadline waits for its worker at most this long past the deadline, then is
  // answered 503 overloaded (its worker's answer is dropped); also a plan whose worker's queue
  // is expected to take longer than its deadline is refused at once (docs/load.md).
  int deadline_margin_ms = 20;
};

struct ServerConfig {
  std::string listen = "127.0.0.1:8080";
  std::string state_dir;  // default: $XDG_STATE_HOME/rapid or ~/.local/state/rapid
  std::string token;      // bearer token for mutating routes (required off loopback)
  // With a token: reads need it too (races, logs, tracks, metrics, the WebSocket stream); only
  // /healthz, /api/v1/info, /api/v1/openapi.json and the dashboard's files stay open.
  bool protect_reads = false;
  std::string web_root;  // the dashboard's files; default: web_static next to the sources
  // Concurrent solves on the daemon's threads (solve slots), and the number of solver worker
  // processes for Ipopt races; 0: one per core.
  int workers = 0;
  bool demo = true;  // create the built-in demo race when the state is empty
  Limits limits;
};

// Reads a config file's JSON into `config` (fields present override); errors name the field.
Expected<bool> read_config_json(std::string_view text, ServerConfig* config);
Json limits_json(const Limits& limits);
// Limits that accept any race definition the solver accepts: for definitions the daemon checked
// against its own limits already (stored races reloaded, races opened in a worker).
Limits unlimited_definitions();
std::string default_state_dir();

}  // namespace rapid::server
