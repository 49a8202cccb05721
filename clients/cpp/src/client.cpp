#include "rapid/client/client.hpp"

#include <optional>

#include <boost/asio/connect.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>

#include "codec.hpp"

namespace rapid::client {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
using tcp = asio::ip::tcp;
using codec::json;

namespace {

Error transport(const char* code, const std::string& message) {
  Error e;
  e.code = code;
  e.message = message;
  return e;
}

// Percent-encodes a path segment (ids are plain identifiers, but a caller may pass anything).
std::string segment(const std::string& s) {
  static const char* hex = "0123456789ABCDEF";
  std::string out;
  for (unsigned char c : s) {
    if (std::isalnum(c) || c == '-' || c == '_' || c == '.' || c == '~') {
      out += static_cast<char>(c);
    } else {
      out += '%';
      out += hex[c >> 4];
      out += hex[c & 15];
    }
  }
  return out;
}

}  // namespace

struct Client::Impl {
  ClientOptions options;
  asio::io_context ioc;
  std::optional<beast::tcp_stream> stream;

  explicit Impl(ClientOptions o) : options(std::move(o)) {}

  void drop() {
    if (stream) {
      beast::error_code ignored;
      stream->socket().shutdown(tcp::socket::shutdown_both, ignored);
      stream->close();
    }
    stream.reset();
  }

  // Runs the io_context until the started operation's handler has run.
  void run() {
    ioc.restart();
    ioc.run();
  }

  std::optional<Error> connect() {
    tcp::resolver resolver(ioc);
    beast::error_code ec;
    auto endpoints = resolver.resolve(options.host, std::to_string(options.port), ec);
    if (ec)
      return transport(Error::connection_failed, "resolve " + options.host + ": " + ec.message());
    stream.emplace(ioc);
    stream->expires_after(options.connect_timeout);
    stream->async_connect(endpoints, [&](beast::error_code e, const tcp::endpoint&) { ec = e; });
    run();
    if (ec) {
      stream.reset();
      return transport(
          ec == beast::error::timeout ? Error::timeout : Error::connection_failed,
          "connect " + options.host + ":" + std::to_string(options.port) + ": " + ec.message());
    }
    stream->socket().set_option(tcp::no_delay(true), ec);
    return std::nullopt;
  }

  Result<RawResponse> exchange(const std::string& method, const std::string& target,
                               const std::string& body, const std::string& content_type,
                               std::chrono::milliseconds timeout) {
    if (timeout.count() <= 0) timeout = options.request_timeout;
    http::request<http::string_body> req{http::string_to_verb(method), target, 11};
    req.set(http::field::host, options.host + ":" + std::to_string(options.port));
    req.set(http::field::user_agent, "rapid-client-cpp/1");
    req.keep_alive(true);
    if (!options.token.empty()) req.set(http::field::authorization, "Bearer " + options.token);
    if (!body.empty() || method == "POST") {
      req.set(http::field::content_type, content_type);
      req.body() = body;
    }
    req.prepare_payload();

    // A reused connection the daemon closed while idle fails at once: retry on a fresh one,
    // but only when nothing of an answer was read (the request cannot have been half-served).
    for (int attempt = 0; attempt < 2; ++attempt) {
      bool reused = stream.has_value();
      if (!stream) {
        if (auto e = connect()) return *e;
      }
      const auto deadline = std::chrono::steady_clock::now() + timeout;
      beast::error_code ec;
      stream->expires_at(deadline);
      http::async_write(*stream, req, [&](beast::error_code e, std::size_t) { ec = e; });
      run();
      beast::flat_buffer buffer;
      http::response_parser<http::string_body> parser;
      parser.body_limit(256u << 20);
      parser.header_limit(64u << 10);
      if (!ec) {
        stream->expires_at(deadline);
        http::async_read(*stream, buffer, parser,
                         [&](beast::error_code e, std::size_t) { ec = e; });
        run();
      }
      if (ec) {
        bool stale = reused && attempt == 0 && !parser.got_some() &&
                     (ec == http::error::end_of_stream || ec == asio::error::connection_reset ||
                      ec == asio::error::broken_pipe || ec == asio::error::eof);
        drop();
        if (stale) continue;
        if (ec == beast::error::timeout)
          return transport(Error::timeout, method + " " + target + ": no answer within " +
                                               std::to_string(timeout.count()) + " ms");
        return transport(Error::connection_closed, method + " " + target + ": " + ec.message());
      }
      auto res = parser.release();
      RawResponse out;
      out.status = static_cast<int>(res.result_int());
      out.content_type = std::string(res[http::field::content_type]);
      out.body = std::move(res.body());
      if (!res.keep_alive()) drop();
      return out;
    }
    return transport(Error::connection_closed, method + " " + target + ": connection lost");
  }

  // An answer with the expected status (or `also`, when not 0) decoded by `decode`, else the
  // daemon's Error.
  template <class T, class F>
  Result<T> call(const std::string& method, const std::string& target, const std::string& body,
                 int expected, F decode,
                 std::chrono::milliseconds timeout = std::chrono::milliseconds{0},
                 const std::string& content_type = "application/json", int also = 0) {
    auto raw = exchange(method, target, body, content_type, timeout);
    if (!raw) return raw.error();
    if (raw->status != expected && (also == 0 || raw->status != also)) {
      return codec::error_from(raw->status, raw->body);
    }
    json j;
    Error e;
    if (!codec::parse_object(raw->body, &j, &e)) {
      e.status = raw->status;
      return e;
    }
    try {
      return decode(j);
    } catch (const std::exception& ex) {
      Error err =
          codec::bad_response(std::string("unexpected answer shape: ") + ex.what(), raw->body);
      err.status = raw->status;
      return err;
    }
  }
};

Client::Client(ClientOptions options) : impl_(std::make_unique<Impl>(std::move(options))) {}
Client::~Client() = default;
Client::Client(Client&&) noexcept = default;
Client& Client::operator=(Client&&) noexcept = default;

const ClientOptions& Client::options() const {
  return impl_->options;
}

Result<Health> Client::health() {
  return impl_->call<Health>("GET", "/healthz", "", 200, codec::health_from);
}

Result<Info> Client::info() {
  return impl_->call<Info>("GET", "/api/v1/info", "", 200, codec::info_from);
}

Result<std::vector<TrackSummary>> Client::tracks() {
  return impl_->call<std::vector<TrackSummary>>("GET", "/api/v1/tracks", "", 200,
                                                codec::tracks_from);
}

Result<Track> Client::track(const std::string& name) {
  return impl_->call<Track>("GET", "/api/v1/tracks/" + segment(name), "", 200, codec::track_from);
}

Result<std::string> Client::upload_track(const std::string& name, const std::string& body,
                                         const std::string& content_type,
                                         std::optional<bool> closed) {
  std::string target = "/api/v1/tracks?name=" + segment(name);
  if (closed) target += *closed ? "&closed=true" : "&closed=false";
  return impl_->call<std::string>(
      "POST", target, body, 201, [](const json& j) { return j.at("name").get<std::string>(); },
      std::chrono::milliseconds{0}, content_type);
}

Result<std::string> Client::create_race(const RaceDefinition& definition) {
  return impl_->call<std::string>("POST", "/api/v1/races", codec::to_json(definition).dump(), 201,
                                  [](const json& j) { return j.at("race_id").get<std::string>(); });
}

Result<std::string> Client::create_race(const RaceDefinition& definition,
                                        const std::string& race_id) {
  return impl_->call<std::string>(
      "PUT", "/api/v1/races/" + segment(race_id), codec::to_json(definition).dump(), 201,
      [](const json& j) { return j.at("race_id").get<std::string>(); },
      std::chrono::milliseconds{0}, "application/json", 200);
}

Result<std::vector<RaceSummary>> Client::races() {
  return impl_->call<std::vector<RaceSummary>>("GET", "/api/v1/races", "", 200, [](const json& j) {
    std::vector<RaceSummary> out;
    for (const auto& r : j.at("races")) out.push_back(codec::race_summary_from(r));
    return out;
  });
}

Result<Race> Client::race(const std::string& race_id) {
  return impl_->call<Race>("GET", "/api/v1/races/" + segment(race_id), "", 200, codec::race_from);
}

Result<std::string> Client::delete_race(const std::string& race_id) {
  return impl_->call<std::string>("DELETE", "/api/v1/races/" + segment(race_id), "", 200,
                                  [](const json& j) { return j.at("deleted").get<std::string>(); });
}

Result<PlanResponse> Client::plan(const std::string& race_id, const PlanRequest& request,
                                  std::chrono::milliseconds timeout) {
  return impl_->call<PlanResponse>("POST", "/api/v1/races/" + segment(race_id) + "/plan",
                                   codec::to_json(request).dump(), 200, codec::plan_from, timeout);
}

Result<SimulationState> Client::simulate(const std::string& race_id,
                                         const SimulateRequest& request) {
  return impl_->call<SimulationState>("POST", "/api/v1/races/" + segment(race_id) + "/simulate",
                                      codec::to_json(request).dump(), 200, codec::simulation_from);
}

Result<SimulationState> Client::simulation(const std::string& race_id) {
  return impl_->call<SimulationState>("GET", "/api/v1/races/" + segment(race_id) + "/simulation",
                                      "", 200, codec::simulation_from);
}

Result<std::vector<std::string>> Client::log(const std::string& race_id, std::int64_t from,
                                             std::int64_t limit) {
  std::string target = "/api/v1/races/" + segment(race_id) + "/log?from=" + std::to_string(from);
  if (limit > 0) target += "&limit=" + std::to_string(limit);
  auto raw = impl_->exchange("GET", target, "", "", std::chrono::milliseconds{0});
  if (!raw) return raw.error();
  if (raw->status != 200) return codec::error_from(raw->status, raw->body);
  std::vector<std::string> lines;
  std::size_t pos = 0;
  while (pos < raw->body.size()) {
    std::size_t end = raw->body.find('\n', pos);
    if (end == std::string::npos) end = raw->body.size();
    if (end > pos) lines.push_back(raw->body.substr(pos, end - pos));
    pos = end + 1;
  }
  return lines;
}

Result<RawResponse> Client::request(const std::string& method, const std::string& target,
                                    const std::string& body, const std::string& content_type,
                                    std::chrono::milliseconds timeout) {
  return impl_->exchange(method, target, body, content_type, timeout);
}

}  // namespace rapid::client
