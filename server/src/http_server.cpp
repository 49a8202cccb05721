#include "http_server.hpp"

#include <sys/socket.h>
#include <unistd.h>

#include <spdlog/spdlog.h>

#include <array>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/write.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <condition_variable>
#include <deque>

#include "log_context.hpp"
#include "metrics.hpp"
#include "registry.hpp"
#include "request_target.hpp"
#include "ws_message.hpp"

namespace rapid::server {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace asio = boost::asio;
using tcp = asio::ip::tcp;

namespace {

constexpr std::size_t kWatchQueueLimit = 256;
// A replay is read from the log this many records at a time, each chunk once the previous one is
// written; live events meanwhile wait (up to kHeldLimit of them).
constexpr std::int64_t kReplayChunk = 128;
constexpr std::size_t kHeldLimit = 4096;

// Runs one asynchronous operation on the connection's own io_context to completion.
template <typename Start>
beast::error_code run_op(asio::io_context& ioc, Start&& start) {
  beast::error_code result;
  start([&result](beast::error_code ec, auto&&...) { result = ec; });
  ioc.restart();
  ioc.run();
  return result;
}

}  // namespace

// One WebSocket connection: the plan exchange and, once asked, watch mode. Lives on its
// connection's thread; send() may be called from any thread. A plan message is answered by the
// route of POST /api/v1/races/{id}/plan (one door: the same checks, token included, as HTTP).
class WsSession : public Watcher, public std::enable_shared_from_this<WsSession> {
 public:
  // `upgrade`: the upgrade request (its token is the plan messages').
  WsSession(asio::io_context& ioc, websocket::stream<beast::tcp_stream>& ws, std::string race,
            const HttpRequest& upgrade, const Router* router, Registry* registry,
            const std::string& request_id)
      : ioc_(ioc),
        ws_(ws),
        race_(std::move(race)),
        router_(router),
        registry_(registry),
        request_id_(request_id) {
    plan_request_.method = "POST";
    plan_request_.path = "/api/v1/races/" + race_ + "/plan";
    plan_request_.authorization = upgrade.authorization;
    if (auto it = upgrade.query.find("token"); it != upgrade.query.end()) {
      plan_request_.query["token"] = it->second;
    }
    plan_request_.content_type = "application/json";
  }

  bool send(std::string message) override {
    std::lock_guard lock(mutex_);
    if (closed_) return false;
    if (replaying_) {
      // Live events wait until the replay before them has been sent.
      if (held_.size() >= kHeldLimit) return overflow();
      held_.push_back(std::move(message));
      return true;
    }
    if (queued_ >= kWatchQueueLimit) return overflow();
    ++queued_;
    asio::post(ioc_, [self = shared_from_this(), m = std::move(message)]() mutable {
      self->enqueue(std::move(m));
    });
    return true;
  }

  void run() {
    read_next();
    ioc_.restart();
    ioc_.run();
    {
      std::lock_guard lock(mutex_);
      closed_ = true;
    }
    if (watching_) registry_->unwatch(race_, this);
  }

  void read_next() {
    ws_.async_read(buffer_, [self = shared_from_this()](beast::error_code ec, std::size_t) {
      if (ec) {
        self->stop();
        return;
      }
      std::string text = beast::buffers_to_string(self->buffer_.data());
      self->buffer_.consume(self->buffer_.size());
      self->on_message(text);
      if (!self->stopped_) self->read_next();
    });
  }

  // The daemon is stopping: a close frame, then the socket.
  void shutdown() {
    if (stopped_) return;
    ws_.async_close(websocket::close_code::going_away,
                    [self = shared_from_this()](beast::error_code) { self->stop(); });
  }

 private:
  // The connection is over: no more sends are accepted, and run() returns at once even with
  // handlers pending (watchers' posts, Beast's ping timer).
  void stop() {
    stopped_ = true;
    {
      std::lock_guard lock(mutex_);
      closed_ = true;
    }
    beast::error_code ignored;
    beast::get_lowest_layer(ws_).socket().close(ignored);
    ioc_.stop();
  }

  // With mutex_ held.
  bool overflow() {
    if (!overflow_) {
      overflow_ = true;
      asio::post(ioc_, [self = shared_from_this()] { self->close_slow(); });
    }
    return false;
  }

  // The next chunk of the replay, once the previous one has been written; then the live events
  // that arrived meanwhile.
  void replay_next() {
    if (stopped_) return;
    if (replay_from_ <= replay_to_) {
      auto last = registry_->replay(race_, replay_from_, replay_to_, kReplayChunk,
                                    [this](std::string m) { enqueue_direct(std::move(m)); });
      if (!last || *last < replay_from_) {
        replay_from_ = replay_to_ + 1;  // the log was cleared or the race deleted meanwhile
      } else {
        replay_from_ = *last + 1;
      }
      if (!out_.empty()) return;  // write_next() calls back when the chunk is out
    }
    std::deque<std::string> held;
    {
      std::lock_guard lock(mutex_);
      replaying_ = false;
      held.swap(held_);
    }
    for (auto& m : held) enqueue_direct(std::move(m));
  }

  void close_slow() {
    enqueue_direct(
        R"({"type":"error","error":{"code":"slow_consumer","message":"more than 256 messages queued: watch again from the last seq you saw","field":""}})");
    closing_after_write_ = true;
  }

  // Any exception would end this connection's thread and with it the daemon: a 500 instead, as
  // the HTTP routes answer.
  void on_message(const std::string& text) {
    const auto started = std::chrono::steady_clock::now();
    Json id;
    try {
      handle_message(text, started, &id);
    } catch (const std::exception& e) {
      reply_error(id, api_error(500, "internal", e.what()));
    }
  }

  void handle_message(const std::string& text, std::chrono::steady_clock::time_point started,
                      Json* id) {
    auto message = parse_ws_message(text, id);
    set_log_request_id(request_id_ + "/" + (id->is_null() ? "-" : id->dump()));
    if (!message) return reply_error(*id, message.error());
    if (message->type == WsMessage::Type::plan) {
      HttpRequest request = plan_request_;
      request.started = started;
      request.parsed_body = &message->body;
      request.request_id = request_id_;
      HttpResponse out = router_->handle(request);
      // The route's answer, or its {"error": {...}}, as this message's reply.
      const std::string prefix =
          std::string(out.status == 200 ? "\"type\":\"plan\"" : "\"type\":\"error\"") +
          ",\"id\":" + id->dump();
      enqueue_direct(out.body.size() <= 2 ? "{" + prefix + "}"
                                          : "{" + prefix + "," + out.body.substr(1));
    } else {
      if (watching_) return;
      const std::int64_t from = message->from;
      watching_ = true;
      {
        std::lock_guard lock(mutex_);
        replaying_ = from > 0;
      }
      auto last = registry_->watch(race_, shared_from_this());
      if (!last) {
        watching_ = false;
        return reply_error(*id, last.error());
      }
      replay_from_ = std::max<std::int64_t>(from, 1);
      replay_to_ = from > 0 ? *last : 0;
      if (from > 0) replay_next();
    }
  }

  void reply_error(const Json& id, const ApiError& e) { enqueue_direct(ws_error_text(id, e)); }

  // From a watcher's send (counted in queued_) or from this thread (not counted).
  void enqueue(std::string m) {
    {
      std::lock_guard lock(mutex_);
      --queued_;
    }
    enqueue_direct(std::move(m));
  }
  void enqueue_direct(std::string m) {
    if (stopped_) return;
    out_.push_back(std::move(m));
    if (out_.size() == 1) write_next();
  }
  void write_next() {
    ws_.text(true);
    ws_.async_write(asio::buffer(out_.front()),
                    [self = shared_from_this()](beast::error_code ec, std::size_t) {
                      if (ec) return self->stop();
                      self->out_.pop_front();
                      if (!self->out_.empty()) {
                        self->write_next();
                      } else if (self->closing_after_write_) {
                        self->stop();
                      } else if (self->replaying()) {
                        self->replay_next();
                      }
                    });
  }

  asio::io_context& ioc_;
  websocket::stream<beast::tcp_stream>& ws_;
  std::string race_;
  const Router* router_;
  HttpRequest plan_request_;  // POST .../plan with the upgrade's token
  Registry* registry_;
  std::string request_id_;
  beast::flat_buffer buffer_;
  std::deque<std::string> out_;
  bool stopped_ = false, watching_ = false, closing_after_write_ = false;
  bool replaying() {
    std::lock_guard lock(mutex_);
    return replaying_;
  }
  std::int64_t replay_from_ = 1, replay_to_ = 0;
  std::mutex mutex_;  // closed_, queued_, overflow_, replaying_, held_
  bool closed_ = false, overflow_ = false, replaying_ = false;
  std::deque<std::string> held_;
  std::size_t queued_ = 0;
};

struct HttpServer::Impl {
  ServerConfig config;
  Router* router;
  Registry* registry;
  Metrics* metrics;
  asio::io_context accept_ioc;
  tcp::acceptor acceptor{accept_ioc};
  asio::steady_timer accept_pause{accept_ioc};
  std::atomic<bool> stopping{false};
  std::atomic<std::uint64_t> next_request{1};
  std::mutex mutex;
  std::condition_variable all_closed;
  int active = 0;
  // How to close each connection that waits for a request, and each WebSocket, at stop().
  std::map<std::uint64_t, std::function<void()>> closers;
  std::uint64_t next_closer = 1;
  std::uint64_t add_closer(std::function<void()> f) {
    std::lock_guard lock(mutex);
    const std::uint64_t id = next_closer++;
    closers[id] = std::move(f);
    return id;
  }
  void remove_closer(std::uint64_t id) {
    std::lock_guard lock(mutex);
    closers.erase(id);
  }

  void accept_next() {
    acceptor.async_accept([this](beast::error_code ec, tcp::socket socket) {
      if (ec) {
        if (stopping) return;
        if (ec == asio::error::no_descriptors) {
          // Out of descriptors (RLIMIT_NOFILE): the pending connections wait in the backlog
          // until some close, instead of this thread spinning on accept().
          accept_pause.expires_after(std::chrono::milliseconds(20));
          accept_pause.async_wait([this](beast::error_code) {
            if (!stopping) accept_next();
          });
        } else {
          accept_next();
        }
        return;
      }
      bool full;
      {
        std::lock_guard lock(mutex);
        full = active >= config.limits.max_connections;
        if (!full) ++active;
      }
      if (!full) metrics->connection_opened();
      if (full) {
        refuse(socket, "too many connections");
      } else {
        beast::error_code ec;
        const auto endpoint = socket.local_endpoint(ec);
        if (ec) {
          socket.close(ec);
          closed_one();
        } else {
          const auto protocol = endpoint.protocol();
          const int fd = socket.release();
          try {
            std::thread([this, protocol, fd] { serve(protocol, fd); }).detach();
          } catch (const std::exception& e) {
            // No thread for it (the process's thread limit): refused, not a crash.
            spdlog::error("cannot serve a connection: {}", e.what());
            refuse_fd(fd, "the daemon cannot take another connection now; retry later");
            closed_one();
          }
        }
      }
      if (!stopping) accept_next();
    });
  }

  // 503 and close (non-blocking, plain system calls: a refusal never waits for a client and
  // needs no descriptor of its own).
  static void refuse_fd(int fd, const std::string& why) {
    const std::string body = error_body(with_retry_after(api_error(503, "overloaded", why), 1000));
    const std::string reply =
        "HTTP/1.1 503 Service Unavailable\r\nContent-Type: "
        "application/json\r\nRetry-After: 1\r\nConnection: close\r\nContent-Length: " +
        std::to_string(body.size()) + "\r\n\r\n" + body;
    [[maybe_unused]] const auto sent =
        ::send(fd, reply.data(), reply.size(), MSG_DONTWAIT | MSG_NOSIGNAL);
    ::close(fd);
  }
  static void refuse(tcp::socket& socket, const std::string& why) {
    beast::error_code ignored;
    const int fd = socket.release(ignored);
    if (!ignored) refuse_fd(fd, why);
  }

  void closed_one() {
    metrics->connection_closed();
    std::lock_guard lock(mutex);
    --active;
    all_closed.notify_all();
  }

  void serve(tcp protocol, int fd) {
    bool owned = false;  // by the stream, which closes it
    try {
      // The connection's own io_context needs descriptors of its own (epoll, eventfd, timerfd):
      // out of them (RLIMIT_NOFILE), the connection is refused and the daemon goes on.
      asio::io_context ioc;
      beast::tcp_stream stream(ioc);
      beast::error_code ec;
      stream.socket().assign(protocol, fd, ec);
      if (ec) {
        ::close(fd);
      } else {
        owned = true;
        stream.socket().set_option(tcp::no_delay(true), ec);
        serve_http(ioc, stream);
      }
    } catch (const std::exception& e) {
      spdlog::error("connection dropped: {}", e.what());
      if (!owned) refuse_fd(fd, "the daemon is out of file descriptors; retry later");
    }
    closed_one();
  }

  HttpResponse body_too_large() const {
    return error_response(api_error(
        413, "body_too_large",
        "bodies are limited to " + std::to_string(config.limits.max_body_bytes) + " bytes"));
  }

  void write_response(asio::io_context& ioc, beast::tcp_stream& stream, const HttpResponse& r,
                      bool keep_alive, const std::string& request_id) {
    http::response<http::string_body> res{static_cast<http::status>(r.status), 11};
    res.set(http::field::server, "rapid");
    res.set(http::field::content_type, r.content_type);
    res.set("X-Request-Id", request_id);
    for (const auto& [k, v] : r.headers) res.set(k, v);
    res.keep_alive(keep_alive);
    res.body() = r.body;
    res.prepare_payload();
    stream.expires_after(std::chrono::milliseconds(config.limits.request_timeout_ms));
    run_op(ioc, [&](auto handler) { http::async_write(stream, res, handler); });
    metrics->http_request(r.status);
  }

  // After an error answered before its request was read to the end (413, 431, 408, 400), what
  // nginx calls a lingering close: closing at once, with the client's data still arriving, would
  // reset the connection, and a client that sends its whole body before it reads (Python's
  // urllib, most clients) would report the reset instead of the answer. So the write side is
  // shut (the client reads the answer, then EOF), and what the client still sends is read and
  // dropped until it closes, for at most limits.linger_ms and limits.linger_bytes; then the
  // socket is closed (by the caller). The connection counts against max_connections meanwhile.
  void linger(asio::io_context& ioc, beast::tcp_stream& stream, beast::flat_buffer& buffer) {
    if (config.limits.linger_ms == 0) return;  // no lingering: closed at once
    beast::error_code ec;
    stream.socket().shutdown(tcp::socket::shutdown_send, ec);
    if (ec) return;
    const std::uint64_t closer = add_closer([&ioc, &stream] {
      asio::post(ioc, [&stream] {
        beast::error_code ignored;
        stream.socket().close(ignored);
      });
    });
    std::size_t dropped = buffer.size();
    buffer.consume(buffer.size());
    std::array<char, 64 * 1024> scratch;
    stream.expires_after(std::chrono::milliseconds(config.limits.linger_ms));
    while (!stopping && dropped < config.limits.linger_bytes) {
      std::size_t n = 0;
      ec = run_op(ioc, [&](auto handler) {
        stream.async_read_some(asio::buffer(scratch),
                               [&n, handler](beast::error_code e, std::size_t k) mutable {
                                 n = k;
                                 handler(e, k);
                               });
      });
      dropped += n;
      if (ec) break;  // EOF (the client closed), the time bound, or stop()
    }
    remove_closer(closer);
    spdlog::debug("lingering close: {} bytes dropped ({})", dropped,
                  ec ? ec.message() : std::string(stopping ? "stopping" : "byte bound"));
  }

  void serve_http(asio::io_context& ioc, beast::tcp_stream& stream) {
    beast::flat_buffer buffer;
    for (;;) {
      http::request_parser<http::string_body> parser;
      parser.header_limit(16 * 1024);
      parser.body_limit(config.limits.max_body_bytes);
      if (stopping) return;
      const std::uint64_t closer = add_closer([&ioc, &stream] {
        asio::post(ioc, [&stream] {
          beast::error_code ignored;
          stream.socket().shutdown(tcp::socket::shutdown_both, ignored);
          stream.socket().close(ignored);
        });
      });
      stream.expires_after(std::chrono::milliseconds(config.limits.idle_timeout_ms));
      beast::error_code ec = run_op(
          ioc, [&](auto handler) { http::async_read_header(stream, buffer, parser, handler); });
      remove_closer(closer);
      const std::string request_id = std::to_string(next_request++);
      if (ec) {
        if (ec == http::error::body_limit) {
          // The Content-Length alone is over the limit.
          write_response(ioc, stream, body_too_large(), false, request_id);
          linger(ioc, stream, buffer);
        } else if (ec == http::error::header_limit) {
          write_response(ioc, stream,
                         error_response(api_error(431, "header_too_large", "headers over 16 KiB")),
                         false, request_id);
          linger(ioc, stream, buffer);
        } else if (ec != http::error::end_of_stream && ec != beast::error::timeout &&
                   ec != asio::error::eof && ec != asio::error::operation_aborted &&
                   ec != asio::error::connection_reset) {
          write_response(ioc, stream,
                         error_response(api_error(400, "malformed_request", ec.message())), false,
                         request_id);
          linger(ioc, stream, buffer);
        }
        return;
      }
      HttpRequest request;
      request.started = std::chrono::steady_clock::now();
      auto& header = parser.get();
      // A client's own X-Request-Id (a plain token) is kept, so its logs and ours line up.
      request.request_id = request_id;
      if (auto given = header["X-Request-Id"]; is_plain_identifier(given)) {
        request.request_id = std::string(given);
      }
      set_log_request_id(request.request_id);
      if (auto len = parser.content_length(); len && *len > config.limits.max_body_bytes) {
        write_response(ioc, stream, body_too_large(), false, request.request_id);
        linger(ioc, stream, buffer);
        return;
      }
      if (beast::iequals(header[http::field::expect], "100-continue")) {
        static const std::string cont = "HTTP/1.1 100 Continue\r\n\r\n";
        stream.expires_after(std::chrono::milliseconds(config.limits.request_timeout_ms));
        run_op(ioc, [&](auto handler) { asio::async_write(stream, asio::buffer(cont), handler); });
      }
      // The body's deadline is a timer of ours, not the stream's: the stream's expiry closes the
      // socket, and a slow client should still be told 408.
      stream.expires_never();
      asio::steady_timer deadline(ioc);
      bool timed_out = false;
      deadline.expires_after(std::chrono::milliseconds(config.limits.request_timeout_ms));
      deadline.async_wait([&](beast::error_code e) {
        if (e) return;
        timed_out = true;
        beast::error_code ignored;
        stream.socket().cancel(ignored);
      });
      ec = run_op(ioc, [&](auto handler) {
        http::async_read(stream, buffer, parser,
                         [&deadline, handler](beast::error_code e, std::size_t n) mutable {
                           deadline.cancel();
                           handler(e, n);
                         });
      });
      if (timed_out) ec = beast::error::timeout;
      if (ec) {
        if (ec == http::error::body_limit) {
          write_response(ioc, stream, body_too_large(), false, request.request_id);
          linger(ioc, stream, buffer);
        } else if (ec == beast::error::timeout) {
          write_response(ioc, stream,
                         error_response(api_error(408, "request_timeout",
                                                  "the request did not arrive in time")),
                         false, request.request_id);
          linger(ioc, stream, buffer);
        }
        return;
      }
      auto req = parser.release();
      request.method = std::string(req.method_string());
      request.content_type = std::string(req[http::field::content_type]);
      request.authorization = std::string(req[http::field::authorization]);
      const bool keep_alive = req.keep_alive() && !stopping;
      if (!split_target(req.target(), &request)) {
        write_response(ioc, stream,
                       error_response(api_error(400, "invalid_query", "malformed request target")),
                       false, request.request_id);
        return;
      }
      if (websocket::is_upgrade(req)) {
        if (auto race = router->stream_race(request.path);
            race && router->reads_protected() && !router->authorized(request)) {
          HttpResponse r = error_response(api_error(401, "unauthorized",
                                                    "this daemon protects reads: the stream needs "
                                                    "?token= (or the Authorization header)"));
          r.headers.emplace_back("WWW-Authenticate", "Bearer");
          write_response(ioc, stream, r, false, request.request_id);
        } else if (race) {
          serve_websocket(ioc, stream, std::move(req), *race, request, request.request_id);
        } else {
          write_response(ioc, stream,
                         error_response(api_error(404, "not_found", "no WebSocket route here")),
                         false, request.request_id);
        }
        return;
      }
      request.body = std::move(req.body());
      HttpResponse response = router->handle(request);
      const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() -
                                                                  request.started)
                            .count();
      const bool quiet =
          response.status == 200 &&
          (request.path.size() > 5 && request.path.rfind("/plan") == request.path.size() - 5);
      if (quiet || request.path == "/metrics" || request.path == "/healthz") {
        spdlog::debug("{} {} -> {} ({:.2f} ms)", request.method, loggable_target(req.target()),
                      response.status, ms);
      } else {
        spdlog::info("{} {} -> {} ({:.2f} ms)", request.method, loggable_target(req.target()),
                     response.status, ms);
      }
      if (request.method == "HEAD") response.body.clear();
      write_response(ioc, stream, response, keep_alive, request.request_id);
      set_log_request_id("");
      if (!keep_alive) {
        beast::error_code ignored;
        stream.socket().shutdown(tcp::socket::shutdown_send, ignored);
        return;
      }
    }
  }

  void serve_websocket(asio::io_context& ioc, beast::tcp_stream& stream,
                       http::request<http::string_body> req, const std::string& race,
                       const HttpRequest& upgrade, const std::string& request_id) {
    // Unknown races are refused before the upgrade, with a JSON 404.
    if (!registry->get_race(race)) {
      write_response(ioc, stream, error_response(api_error(404, "not_found", "no race " + race)),
                     false, request_id);
      return;
    }
    stream.expires_never();
    websocket::stream<beast::tcp_stream> ws(std::move(stream));
    ws.set_option(websocket::stream_base::timeout::suggested(beast::role_type::server));
    ws.read_message_max(config.limits.max_body_bytes);
    beast::error_code ec = run_op(ioc, [&](auto handler) { ws.async_accept(req, handler); });
    if (ec) return;
    spdlog::info("WebSocket open on race {}", race);
    metrics->ws_opened();
    auto session =
        std::make_shared<WsSession>(ioc, ws, race, upgrade, router, registry, request_id);
    const std::uint64_t closer =
        add_closer([&ioc, session] { asio::post(ioc, [session] { session->shutdown(); }); });
    if (stopping) session->shutdown();
    session->run();
    remove_closer(closer);
    metrics->ws_closed();
    spdlog::info("WebSocket closed");
  }
};

HttpServer::HttpServer(const ServerConfig& config, Router* router, Registry* registry,
                       Metrics* metrics)
    : impl_(std::make_unique<Impl>()) {
  impl_->config = config;
  impl_->router = router;
  impl_->registry = registry;
  impl_->metrics = metrics;
}

HttpServer::~HttpServer() {
  stop();
}

Expected<bool> HttpServer::listen(const std::string& host, unsigned short port) {
  beast::error_code ec;
  const auto address = asio::ip::make_address(host, ec);
  if (ec) return api_error(400, "invalid_argument", "not an IP address: " + host, "listen");
  const tcp::endpoint endpoint(address, port);
  auto& a = impl_->acceptor;
  a.open(endpoint.protocol(), ec);
  if (!ec) a.set_option(asio::socket_base::reuse_address(true), ec);
  if (!ec) a.bind(endpoint, ec);
  if (!ec) a.listen(asio::socket_base::max_listen_connections, ec);
  if (ec) {
    return api_error(500, "internal",
                     "cannot listen on " + host + ":" + std::to_string(port) + ": " + ec.message(),
                     "listen");
  }
  return true;
}

unsigned short HttpServer::port() const {
  beast::error_code ec;
  return impl_->acceptor.local_endpoint(ec).port();
}

void HttpServer::run() {
  impl_->accept_next();
  impl_->accept_ioc.run();
  std::unique_lock lock(impl_->mutex);
  impl_->all_closed.wait(lock, [this] { return impl_->active == 0; });
}

void HttpServer::stop() {
  if (impl_->stopping.exchange(true)) return;
  asio::post(impl_->accept_ioc, [this] {
    beast::error_code ignored;
    impl_->acceptor.close(ignored);
  });
  std::lock_guard lock(impl_->mutex);
  for (auto& [id, close] : impl_->closers) close();
}

}  // namespace rapid::server
