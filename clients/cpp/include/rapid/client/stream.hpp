#pragma once
// The WebSocket stream of one race (docs/api.md, "WebSocket"): plan exchange and watch mode on one
// connection. A read that times out stays pending and is picked up by the next call, so polling
// with short timeouts loses no message. Not thread-safe.
#include <chrono>
#include <cstdint>
#include <memory>
#include <string>

#include "rapid/client/client.hpp"
#include "rapid/client/types.hpp"

namespace rapid::client {

class Stream {
 public:
  // Opens ws://host:port/api/v1/races/{race_id}/stream (the token, if any, on the upgrade).
  static Result<Stream> connect(const ClientOptions& options, const std::string& race_id);

  ~Stream();
  Stream(Stream&&) noexcept;
  Stream& operator=(Stream&&) noexcept;
  Stream(const Stream&) = delete;
  Stream& operator=(const Stream&) = delete;

  // Sends {"type": "plan", "id": N, ...} and waits for the answer with that id. Watch events that
  // arrive meanwhile are queued for next_event().
  Result<PlanResponse> plan(const PlanRequest& request,
                            std::chrono::milliseconds timeout = std::chrono::milliseconds{5000});

  // Sends {"type": "watch", "from": from}: 0 live events only, >= 1 replays the log from there.
  Result<bool> watch(std::int64_t from = 0);

  // The next watch-mode message (queued or read), or Error::timeout when none came in time.
  Result<StreamEvent> next_event(std::chrono::milliseconds timeout);

  // Sends any text message (for tests and new message types).
  Result<bool> send_text(const std::string& text);

  bool is_open() const;
  void close();

 private:
  struct Impl;
  explicit Stream(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace rapid::client
