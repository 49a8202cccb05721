#pragma once
// The HTTP/1.1 and WebSocket transport (Boost.Beast), one port for both. One thread per
// connection, each with its own io_context so every read and write has a timeout (slow or stuck
// clients are cut off); requests on a connection are served in order. Above max_connections a
// new connection gets a 503 and is closed.
#include <atomic>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <thread>

#include "config.hpp"
#include "routes.hpp"

namespace rapid::server {

class Registry;
class Metrics;

class HttpServer {
 public:
  HttpServer(const ServerConfig& config, Router* router, Registry* registry, Metrics* metrics);
  ~HttpServer();
  // Binds and listens; an error message on failure.
  Expected<bool> listen(const std::string& host, unsigned short port);
  unsigned short port() const;
  void run();   // accepts until stop(); returns when every connection has ended
  void stop();  // stops accepting; open connections finish their current request and close

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace rapid::server
