// dishmotiond's API from a client (api_client.hpp). Boost.Beast over Asio; every operation asynchronous on an
// io_context of its own so that one timer bounds it (Beast's tcp_stream timeouts apply to async operations
// only).

#include "api_client.hpp"

#include <fmt/format.h>

#include <atomic>
#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <fstream>
#include <optional>
#include <thread>

namespace dishmotion::api {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using tcp = asio::ip::tcp;
using nlohmann::json;

namespace {
// The service's own limit on a body is 1 MiB; a status of a few axes is a few KiB.
constexpr std::size_t kMaxBody = 16U << 20;
}  // namespace

Endpoint Endpoint::parse(const std::string& url) {
  const std::string prefix = "http://";
  auto bad = [&] {
    return std::invalid_argument(fmt::format("'{}' is not a dishmotiond URL (http://HOST:PORT)", url));
  };
  if (url.rfind(prefix, 0) != 0) throw bad();
  std::string rest = url.substr(prefix.size());
  if (const auto slash = rest.find('/'); slash != std::string::npos) rest = rest.substr(0, slash);
  const auto colon = rest.rfind(':');
  if (colon == std::string::npos || colon == 0 || colon + 1 >= rest.size()) throw bad();
  Endpoint e{rest.substr(0, colon), rest.substr(colon + 1)};
  if (e.port.find_first_not_of("0123456789") != std::string::npos || e.port.size() > 5 ||
      std::stoi(e.port) > 65535 || std::stoi(e.port) == 0)
    throw bad();
  return e;
}

std::string read_token(const std::string& path) {
  std::ifstream in(path);
  std::string t;
  if (!in || !std::getline(in, t))
    throw std::runtime_error(fmt::format("{}: cannot read the token", path));
  while (!t.empty() && (t.back() == '\r' || t.back() == ' ')) t.pop_back();
  if (t.empty()) throw std::runtime_error(fmt::format("{}: line 1: the token is empty", path));
  return t;
}

Client::Client(const std::string& url, std::string token, std::chrono::milliseconds timeout)
    : url_(url), endpoint_(Endpoint::parse(url)), token_(std::move(token)), timeout_(timeout) {}

std::pair<int, std::string> Client::request(bool post, const std::string& target,
                                            const std::string& body) const {
  asio::io_context io;
  tcp::resolver resolver(io);
  beast::tcp_stream stream(io);
  http::request<http::string_body> req{post ? http::verb::post : http::verb::get, target, 11};
  req.set(http::field::host, endpoint_.host + ":" + endpoint_.port);
  req.set(http::field::content_type, "application/json");
  if (!token_.empty()) req.set(http::field::authorization, "Bearer " + token_);
  if (post) {
    req.body() = body;
    req.prepare_payload();
  }
  http::response_parser<http::string_body> parser;
  parser.body_limit(kMaxBody);
  beast::flat_buffer buffer;
  beast::error_code failure;
  const char* stage = "resolve";
  auto fail = [&](beast::error_code ec, const char* where) {
    failure = ec;
    stage = where;
  };
  stream.expires_after(timeout_);
  resolver.async_resolve(
      endpoint_.host, endpoint_.port, [&](beast::error_code ec, tcp::resolver::results_type r) {
        if (ec) return fail(ec, "resolve");
        stream.async_connect(r, [&](beast::error_code ec2, const tcp::endpoint&) {
          if (ec2) return fail(ec2, "connect");
          http::async_write(stream, req, [&](beast::error_code ec3, std::size_t) {
            if (ec3) return fail(ec3, "send");
            http::async_read(stream, buffer, parser, [&](beast::error_code ec4, std::size_t) {
              if (ec4) fail(ec4, "answer");
            });
          });
        });
      });
  io.run();
  if (failure) {
    const std::string why = failure == beast::error::timeout
                                ? fmt::format("no answer within {} ms", timeout_.count())
                                : failure.message();
    throw Unreachable(fmt::format("dishmotiond at {} ({}): {}", url_, stage, why));
  }
  beast::error_code ec;
  stream.socket().shutdown(tcp::socket::shutdown_both, ec);
  return {static_cast<int>(parser.get().result_int()), parser.get().body()};
}

json Client::get(const std::string& target) const {
  const auto [code, body] = request(false, target, "");
  if (code != 200)
    throw std::runtime_error(fmt::format("dishmotiond at {}: GET {}: HTTP {}: {}", url_, target, code, body));
  json j = json::parse(body, nullptr, false);
  if (j.is_discarded())
    throw Unreachable(fmt::format("dishmotiond at {}: GET {}: the answer is not JSON", url_, target));
  return j;
}

Answer Client::command(const std::string& name, const json& args) const {
  const auto [code, body] = request(true, "/api/v1/commands", json{{"command", name}, {"args", args}}.dump());
  Answer a;
  a.http_status = code;
  a.body = json::parse(body, nullptr, false);
  if (a.body.is_discarded()) a.body = json{{"reason", body}};
  if (!a.body.is_object()) a.body = json{{"reason", a.body}};
  a.accepted = code == 200 && a.body.value("answer", "") == "accepted";
  if (a.body.contains("id") && a.body["id"].is_number_integer()) a.id = a.body["id"].get<long>();
  auto text = [&](const char* key) {
    return a.body.contains(key) && a.body[key].is_string() ? a.body[key].get<std::string>() : std::string();
  };
  a.reason = text("reason");
  if (a.reason.empty() && !a.accepted) a.reason = fmt::format("HTTP {}: {}", code, body);
  a.refused_by = text("refused_by");
  a.code = text("code");
  return a;
}

// ---- the stream -------------------------------------------------------------------------------------------

struct Stream::Impl {
  Impl(const std::string& url, const std::string& token_, OnMessage m, OnLink l, std::chrono::milliseconds r,
       std::chrono::milliseconds i)
      : endpoint(Endpoint::parse(url)),
        token(token_),
        on_message(std::move(m)),
        on_link(std::move(l)),
        retry(r),
        idle(i),
        resolver(io),
        timer(io) {}

  Endpoint endpoint;
  std::string token;
  OnMessage on_message;
  OnLink on_link;
  std::chrono::milliseconds retry, idle;
  asio::io_context io;
  tcp::resolver resolver;
  asio::steady_timer timer;
  std::optional<websocket::stream<beast::tcp_stream>> ws;
  beast::flat_buffer buffer;
  std::thread thread;

  void start() {
    resolver.async_resolve(
        endpoint.host, endpoint.port, [this](beast::error_code ec, tcp::resolver::results_type r) {
          if (ec) return lost(ec, "resolve");
          ws.emplace(io);
          ws->read_message_max(kMaxBody);
          beast::get_lowest_layer(*ws).expires_after(idle);
          beast::get_lowest_layer(*ws).async_connect(r, [this](beast::error_code ec2, const tcp::endpoint&) {
            if (ec2) return lost(ec2, "connect");
            beast::get_lowest_layer(*ws).expires_never();
            // The idle timeout: no frame for `idle` closes the link (the service sends samples at its
            // telemetry rate, so silence means a service that hangs).
            websocket::stream_base::timeout t{};
            t.handshake_timeout = idle;
            t.idle_timeout = idle;
            t.keep_alive_pings = false;
            ws->set_option(t);
            const std::string tok = token;
            ws->set_option(websocket::stream_base::decorator([tok](websocket::request_type& req) {
              if (!tok.empty()) req.set(http::field::sec_websocket_protocol, "bearer." + tok);
            }));
            ws->async_handshake(endpoint.host + ":" + endpoint.port, "/api/v1/stream",
                                [this](beast::error_code ec3) {
                                  if (ec3) return lost(ec3, "handshake");
                                  on_link(true, "");
                                  read();
                                });
          });
        });
  }

  void read() {
    ws->async_read(buffer, [this](beast::error_code ec, std::size_t) {
      if (ec) return lost(ec, "read");
      const json m = json::parse(beast::buffers_to_string(buffer.data()), nullptr, false);
      buffer.consume(buffer.size());
      if (m.is_object()) {
        try {
          on_message(m);
        } catch (const std::exception&) {
          // A message the handler cannot use (a field of another type) is skipped; the stream goes on.
        }
      }
      read();
    });
  }

  void lost(beast::error_code ec, const char* stage) {
    const std::string why =
        ec == beast::error::timeout ? fmt::format("no message for {} ms", idle.count()) : ec.message();
    on_link(false, fmt::format("dishmotiond at http://{}:{} ({} of the stream): {}", endpoint.host,
                               endpoint.port, stage, why));
    // The stream object is replaced by the next attempt's (start), not destroyed here: this may run inside one
    // of its own completion handlers.
    buffer.consume(buffer.size());
    timer.expires_after(retry);
    timer.async_wait([this](beast::error_code ec2) {
      if (!ec2) start();
    });
  }
};

Stream::Stream(const std::string& url, const std::string& token, OnMessage on_message, OnLink on_link,
               std::chrono::milliseconds retry, std::chrono::milliseconds idle)
    : impl_(std::make_unique<Impl>(url, token, std::move(on_message), std::move(on_link), retry, idle)) {
  impl_->start();
  impl_->thread = std::thread([this] { impl_->io.run(); });
}

Stream::~Stream() {
  impl_->io.stop();
  if (impl_->thread.joinable()) impl_->thread.join();
}

}  // namespace dishmotion::api
