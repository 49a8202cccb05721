#include "rapid/client/stream.hpp"

#include <deque>

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/websocket.hpp>

#include "codec.hpp"

namespace rapid::client {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace websocket = beast::websocket;
using tcp = asio::ip::tcp;
using codec::json;
using Clock = std::chrono::steady_clock;

namespace {
Error transport(const char* code, const std::string& message) {
  Error e;
  e.code = code;
  e.message = message;
  return e;
}
}  // namespace

struct Stream::Impl {
  asio::io_context ioc;
  websocket::stream<beast::tcp_stream> ws{ioc};
  bool open = false;
  // One read is kept outstanding across calls (see the header).
  bool read_pending = false, read_done = false;
  beast::error_code read_ec;
  beast::flat_buffer buffer;
  std::deque<std::string> queued;  // watch messages read while waiting for a plan answer
  std::int64_t next_id = 1;

  // Runs handlers until `done` or the deadline; true when done.
  bool run_until(const bool& done, Clock::time_point deadline) {
    ioc.restart();
    while (!done) {
      if (ioc.run_one_until(deadline) == 0) break;
    }
    return done;
  }

  Result<std::string> read(Clock::time_point deadline) {
    if (!open) return transport(Error::connection_closed, "the stream is closed");
    if (!read_pending) {
      read_pending = true;
      read_done = false;
      ws.async_read(buffer, [this](beast::error_code ec, std::size_t) {
        read_ec = ec;
        read_done = true;
      });
    }
    if (!run_until(read_done, deadline)) return transport(Error::timeout, "no message in time");
    read_pending = false;
    if (read_ec) {
      open = false;
      return transport(Error::connection_closed, "stream read: " + read_ec.message());
    }
    std::string text = beast::buffers_to_string(buffer.data());
    buffer.consume(buffer.size());
    return text;
  }

  Result<bool> write(const std::string& text, Clock::time_point deadline) {
    if (!open) return transport(Error::connection_closed, "the stream is closed");
    bool done = false;
    beast::error_code ec;
    ws.text(true);
    ws.async_write(asio::buffer(text), [&](beast::error_code e, std::size_t) {
      ec = e;
      done = true;
    });
    if (!run_until(done, deadline)) {
      // A half-written frame leaves the stream unusable: close it.
      open = false;
      beast::get_lowest_layer(ws).close();
      run_until(done, Clock::now() + std::chrono::milliseconds(100));
      return transport(Error::timeout, "stream write did not complete in time");
    }
    if (ec) {
      open = false;
      return transport(Error::connection_closed, "stream write: " + ec.message());
    }
    return true;
  }
};

Stream::Stream(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Stream::~Stream() {
  close();
}
Stream::Stream(Stream&&) noexcept = default;
Stream& Stream::operator=(Stream&&) noexcept = default;

Result<Stream> Stream::connect(const ClientOptions& options, const std::string& race_id) {
  auto impl = std::make_unique<Impl>();
  beast::error_code ec;
  tcp::resolver resolver(impl->ioc);
  auto endpoints = resolver.resolve(options.host, std::to_string(options.port), ec);
  if (ec)
    return transport(Error::connection_failed, "resolve " + options.host + ": " + ec.message());
  auto& lowest = beast::get_lowest_layer(impl->ws);
  lowest.expires_after(options.connect_timeout);
  bool done = false;
  lowest.async_connect(endpoints, [&](beast::error_code e, const tcp::endpoint&) {
    ec = e;
    done = true;
  });
  impl->ioc.run();
  if (ec)
    return transport(
        ec == beast::error::timeout ? Error::timeout : Error::connection_failed,
        "connect " + options.host + ":" + std::to_string(options.port) + ": " + ec.message());
  lowest.socket().set_option(tcp::no_delay(true), ec);
  impl->ws.set_option(websocket::stream_base::decorator([&options](websocket::request_type& req) {
    req.set(beast::http::field::user_agent, "rapid-client-cpp/1");
    if (!options.token.empty())
      req.set(beast::http::field::authorization, "Bearer " + options.token);
  }));
  websocket::response_type response;
  lowest.expires_after(options.request_timeout);
  done = false;
  impl->ws.async_handshake(response, options.host + ":" + std::to_string(options.port),
                           "/api/v1/races/" + race_id + "/stream", [&](beast::error_code e) {
                             ec = e;
                             done = true;
                           });
  impl->ioc.restart();
  impl->ioc.run();
  if (ec) {
    // A refused upgrade (404 unknown race, 401) carries the daemon's error body.
    int status = static_cast<int>(response.result_int());
    if (status >= 400) return codec::error_from(status, response.body());
    return transport(ec == beast::error::timeout ? Error::timeout : Error::connection_failed,
                     "WebSocket handshake: " + ec.message());
  }
  // Timeouts from here on are per call (run_until); Beast's own idle pings keep the link honest.
  lowest.expires_never();
  impl->ws.set_option(websocket::stream_base::timeout::suggested(beast::role_type::client));
  impl->open = true;
  return Stream(std::move(impl));
}

Result<PlanResponse> Stream::plan(const PlanRequest& request, std::chrono::milliseconds timeout) {
  const auto deadline = Clock::now() + timeout;
  const std::int64_t id = impl_->next_id++;
  json msg = codec::to_json(request);
  msg["type"] = "plan";
  msg["id"] = id;
  if (auto w = impl_->write(msg.dump(), deadline); !w) return w.error();
  for (;;) {
    auto text = impl_->read(deadline);
    if (!text) return text.error();
    json j = json::parse(*text, nullptr, false);
    if (j.is_discarded() || !j.is_object()) return codec::bad_response("not a JSON object", *text);
    const std::string type = j.value("type", "");
    const bool ours =
        j.contains("id") && j["id"].is_number_integer() && j["id"].get<std::int64_t>() == id;
    if (!ours) {
      // An answer to an older, timed-out request is dropped; watch events are kept.
      if (!(type == "plan" || (type == "error" && j.contains("id"))))
        impl_->queued.push_back(*text);
      continue;
    }
    if (type == "error") return codec::error_from_json(0, j, *text);
    try {
      return codec::plan_from(j);
    } catch (const std::exception& ex) {
      return codec::bad_response(std::string("unexpected plan shape: ") + ex.what(), *text);
    }
  }
}

Result<bool> Stream::watch(std::int64_t from) {
  json msg{{"type", "watch"}, {"from", from}};
  return impl_->write(msg.dump(), Clock::now() + std::chrono::seconds(5));
}

Result<bool> Stream::send_text(const std::string& text) {
  return impl_->write(text, Clock::now() + std::chrono::seconds(5));
}

Result<StreamEvent> Stream::next_event(std::chrono::milliseconds timeout) {
  std::string text;
  if (!impl_->queued.empty()) {
    text = std::move(impl_->queued.front());
    impl_->queued.pop_front();
  } else {
    auto r = impl_->read(Clock::now() + timeout);
    if (!r) return r.error();
    text = std::move(r.value());
  }
  json j = json::parse(text, nullptr, false);
  if (j.is_discarded() || !j.is_object()) return codec::bad_response("not a JSON object", text);
  StreamEvent ev;
  ev.type = j.value("type", "");
  if (auto it = j.find("seq"); it != j.end() && it->is_number_integer())
    ev.seq = it->get<std::int64_t>();
  ev.replay = j.value("replay", false);
  if (ev.type == "error") ev.error = codec::error_from_json(0, j, text);
  ev.json = std::move(text);
  return ev;
}

bool Stream::is_open() const {
  return impl_ && impl_->open;
}

void Stream::close() {
  if (!impl_ || !impl_->open) return;
  impl_->open = false;
  bool done = false;
  impl_->ws.async_close(websocket::close_code::normal, [&](beast::error_code) { done = true; });
  impl_->run_until(done, Clock::now() + std::chrono::milliseconds(500));
  beast::error_code ignored;
  beast::get_lowest_layer(impl_->ws).socket().close(ignored);
}

}  // namespace rapid::client
