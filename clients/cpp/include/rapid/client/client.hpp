#pragma once
// The daemon's HTTP/JSON API (docs/api.md) as calls returning values or Errors. One Client keeps
// one HTTP/1.1 keep-alive connection (reconnecting once when the daemon closed an idle one), so a
// 10-100 Hz planning loop pays no TCP handshake per plan. Not thread-safe: one Client per thread.
#include <chrono>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "rapid/client/types.hpp"

namespace rapid::client {

struct ClientOptions {
  std::string host = "127.0.0.1";
  std::uint16_t port = 8080;
  std::string token;  // bearer token for daemons that want one; empty: none sent
  std::chrono::milliseconds connect_timeout{1000};
  std::chrono::milliseconds request_timeout{5000};  // per request, unless a call overrides it
};

// A raw answer, for routes without a typed call (or a client that wants the text).
struct RawResponse {
  int status = 0;
  std::string content_type;
  std::string body;
};

class Client {
 public:
  explicit Client(ClientOptions options);
  ~Client();
  Client(Client&&) noexcept;
  Client& operator=(Client&&) noexcept;
  Client(const Client&) = delete;
  Client& operator=(const Client&) = delete;

  const ClientOptions& options() const;

  Result<Health> health();
  Result<Info> info();
  Result<std::vector<TrackSummary>> tracks();
  Result<Track> track(const std::string& name);
  // body: a TUM racetrack CSV (content_type "text/csv") or our track JSON ("application/json").
  // closed: sends ?closed=true|false, forcing the track closed or open; unset, the daemon's
  // reader decides (a CSV whose last point is a few spacings from its first is closed).
  Result<std::string> upload_track(const std::string& name, const std::string& body,
                                   const std::string& content_type,
                                   std::optional<bool> closed = std::nullopt);

  Result<std::string> create_race(const RaceDefinition& definition);  // the race id
  // PUT /api/v1/races/{race_id}: the caller's id ([A-Za-z0-9_-]{1,64}), as a fleet of daemons
  // behind a balancer needs (docs/deploy.md). The race id on 201 (made) and on 200 (it exists with
  // the same definition); another definition is a 409 race_exists.
  Result<std::string> create_race(const RaceDefinition& definition, const std::string& race_id);
  Result<std::vector<RaceSummary>> races();
  Result<Race> race(const std::string& race_id);
  Result<std::string> delete_race(const std::string& race_id);  // the deleted id

  // One snapshot, one plan. timeout: this request's wall-clock budget (0: the client's default);
  // past it the call returns Error::timeout and the connection is dropped, so a late answer can
  // never be mistaken for the next request's.
  Result<PlanResponse> plan(const std::string& race_id, const PlanRequest& request,
                            std::chrono::milliseconds timeout = std::chrono::milliseconds{0});

  Result<SimulationState> simulate(const std::string& race_id, const SimulateRequest& request);
  Result<SimulationState> simulation(const std::string& race_id);
  // The recorded log as JSON lines (one object each), from seq `from`, at most `limit` (0: all).
  Result<std::vector<std::string>> log(const std::string& race_id, std::int64_t from = 1,
                                       std::int64_t limit = 0);

  // Any request; an HTTP error status is still a RawResponse (only transport errors are Errors).
  Result<RawResponse> request(const std::string& method, const std::string& target,
                              const std::string& body = "",
                              const std::string& content_type = "application/json",
                              std::chrono::milliseconds timeout = std::chrono::milliseconds{0});

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace rapid::client
