#pragma once
// The daemon side of the adapter, through the C++ client only: the race (created from the
// configuration or attached to), its track, and the PlanService the control loop calls.
#include <optional>
#include <string>

#include "rapid/adapter/config.hpp"
#include "rapid/adapter/control_loop.hpp"
#include "rapid/client/client.hpp"

namespace rapid::adapter {

class DaemonPlanner : public PlanService {
 public:
  DaemonPlanner(client::Client* client, std::string race_id)
      : client_(client), race_id_(std::move(race_id)) {}
  client::Result<client::PlanResponse> plan(const client::PlanRequest& request,
                                            std::chrono::milliseconds timeout) override {
    return client_->plan(race_id_, request, timeout);
  }
  const std::string& race_id() const { return race_id_; }

 private:
  client::Client* client_;
  std::string race_id_;
};

struct RaceSetup {
  std::string race_id;
  bool created = false;
  client::Track track;
};

client::ClientOptions client_options(const AdapterConfig& config);
// The race definition the configuration asks for: every agent (controlled and observed) with its
// model, planner and speed limit; dt = 1 / rate_hz.
client::RaceDefinition race_definition(const AdapterConfig& config);
// Creates the race (or checks the configured one has every configured agent) and fetches its
// track. An Error names what went wrong.
client::Result<RaceSetup> setup_race(client::Client& client, const AdapterConfig& config);

}  // namespace rapid::adapter
