#include "rapid/adapter/daemon.hpp"

#include <algorithm>

namespace rapid::adapter {

client::ClientOptions client_options(const AdapterConfig& c) {
  client::ClientOptions o;
  o.host = c.host;
  o.port = static_cast<std::uint16_t>(c.port);
  o.token = c.token;
  o.connect_timeout = std::chrono::milliseconds(500);
  o.request_timeout = std::chrono::milliseconds(3000);
  return o;
}

client::RaceDefinition race_definition(const AdapterConfig& c) {
  client::RaceDefinition d;
  d.track = c.track;
  for (const auto& a : c.agents) {
    client::AgentSpec s;
    s.id = a.id;
    s.model = a.model;
    s.planner = a.planner;
    s.v_max = a.v_max;
    d.agents.push_back(std::move(s));
  }
  d.planner.horizon = c.horizon;
  d.planner.dt = 1.0 / c.rate_hz;
  return d;
}

client::Result<RaceSetup> setup_race(client::Client& client, const AdapterConfig& c) {
  RaceSetup setup;
  if (c.race_id.empty()) {
    auto id = client.create_race(race_definition(c));
    if (!id) return id.error();
    setup.race_id = *id;
    setup.created = true;
  } else {
    auto race = client.race(c.race_id);
    if (!race) return race.error();
    for (const auto& a : c.agents) {
      const auto& ids = race->summary.agents;
      if (std::find(ids.begin(), ids.end(), a.id) == ids.end()) {
        client::Error e;
        e.code = "unknown_agent";
        e.message = "race " + c.race_id + " has no agent " + a.id;
        e.field = "agents";
        return e;
      }
    }
    setup.race_id = c.race_id;
  }
  std::string track_name = c.track;
  if (!c.race_id.empty()) {
    auto race = client.race(c.race_id);
    if (race) track_name = race->summary.track;
  }
  auto track = client.track(track_name);
  if (!track) return track.error();
  setup.track = std::move(track.value());
  return setup;
}

}  // namespace rapid::adapter
