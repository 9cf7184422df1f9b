// dishmotiond: the positioner service (docs/service.md). A thin front: flags, the HTTP/WebSocket protocol
// (Boost.Beast, Debian's libboost-dev: header-only, the HTTP and WebSocket parsers of a well-kept library,
// and Asio's sockets without a second event library), the token, signals and the demonstration script.
// Everything it answers comes from dishmotion::service::Service.

#include <fmt/format.h>
#include <signal.h>
#include <sys/stat.h>
#include <toml++/toml.h>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>

#include <CLI/CLI.hpp>
#include <atomic>
#include <cctype>
#include <condition_variable>
#include <deque>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <map>
#include <random>
#include <thread>

#include "dishmotion/core/error.hpp"
#include "dishmotion/service/service.hpp"
#include "dishmotion/sky/time.hpp"
#include "dishmotion/version.hpp"
#include "fronts.hpp"
#include "page.hpp"

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using tcp = boost::asio::ip::tcp;
using nlohmann::json;
namespace ds = dishmotion::service;

namespace {

constexpr std::size_t kMaxBody = 1 << 20;  // 1 MiB: a program track of ~10 000 points
constexpr int kMaxConnections = 64;
constexpr std::size_t kMaxStreamQueue = 256;  // messages queued for a slow WebSocket client, then dropped

std::atomic<int> g_connections{0};
std::atomic<bool> g_stop{false};

std::string read_or_create_token(const std::string& path, bool create) {
  if (std::filesystem::exists(path)) {
    std::ifstream in(path);
    std::string t;
    std::getline(in, t);
    if (t.size() < 16)
      throw dishmotion::InputError(fmt::format("{}:1: the token is shorter than 16 characters", path));
    return t;
  }
  if (!create) throw dishmotion::InputError(fmt::format("{}: no such token file", path));
  std::random_device rd;
  std::string t;
  for (int i = 0; i < 32; ++i) t += "0123456789abcdef"[rd() % 16];
  const mode_t old = umask(077);
  {
    std::ofstream out(path);
    out << t << "\n";
  }
  umask(old);
  chmod(path.c_str(), 0600);
  return t;
}

bool same(const std::string& a, const std::string& b) {
  // Constant time in the token's length.
  if (a.size() != b.size()) return false;
  unsigned char d = 0;
  for (std::size_t i = 0; i < a.size(); ++i) d |= static_cast<unsigned char>(a[i] ^ b[i]);
  return d == 0;
}

std::map<std::string, std::string> query(std::string_view target) {
  std::map<std::string, std::string> q;
  const auto p = target.find('?');
  if (p == std::string_view::npos) return q;
  std::string_view s = target.substr(p + 1);
  while (!s.empty()) {
    const auto amp = s.find('&');
    const std::string_view kv = s.substr(0, amp);
    const auto eq = kv.find('=');
    std::string k(kv.substr(0, eq)), v(eq == std::string_view::npos ? "" : kv.substr(eq + 1));
    std::string dec;
    for (std::size_t i = 0; i < v.size(); ++i) {
      const auto hex = [](char c) { return std::isxdigit(static_cast<unsigned char>(c)) != 0; };
      if (v[i] == '%' && i + 2 < v.size() && hex(v[i + 1]) &&
          hex(v[i + 2])) {  // %XY (RFC 3986); else literal
        dec += static_cast<char>(std::stoi(v.substr(i + 1, 2), nullptr, 16));
        i += 2;
      } else {
        dec += v[i] == '+' ? ' ' : v[i];
      }
    }
    q[k] = dec;
    if (amp == std::string_view::npos) break;
    s = s.substr(amp + 1);
  }
  return q;
}

// A whole-number query parameter `name` within [lo, hi] (`fallback` when absent). InputError naming the
// parameter, its value and the range: never a bare "stoi", never clamped.
std::uint64_t count_param(const std::map<std::string, std::string>& q, const char* name, std::uint64_t fallback,
                          std::uint64_t lo, std::uint64_t hi) {
  const auto it = q.find(name);
  if (it == q.end()) return fallback;
  const std::string& v = it->second;
  std::uint64_t x = 0;
  const bool digits = !v.empty() && v.size() <= 19 && v.find_first_not_of("0123456789") == std::string::npos;
  if (digits) x = std::stoull(v);
  if (!digits || x < lo || x > hi)
    throw dishmotion::InputError(fmt::format("query parameter {} = '{}' must be a whole number in [{}, {}]", name,
                                             v, lo, hi));
  return x;
}

double parse_time(const std::string& s, const char* what) {
  return dishmotion::sky::parse_unix_time(s, what);
}

struct Server {
  ds::Service& service;
  std::string token;
  bool reads_open = true;  // reads need no token: on loopback, unless --require-token

  // The headers of every answer: the page's Content-Security-Policy (page.hpp), no MIME sniffing, no
  // referrer, no framing.
  static void secure(http::response<http::string_body>& res) {
    res.set(http::field::server, std::string("dishmotiond/") + dishmotion::kVersion);
    res.set("Content-Security-Policy", std::string(dishmotiond::kContentSecurityPolicy));
    res.set("X-Content-Type-Options", "nosniff");
    res.set("Referrer-Policy", "no-referrer");
    res.set("X-Frame-Options", "DENY");
  }

  http::response<http::string_body> reply(const http::request<http::string_body>& req, http::status st,
                                          const json& body) {
    http::response<http::string_body> res{st, req.version()};
    secure(res);
    res.set(http::field::content_type, "application/json");
    res.set(http::field::cache_control, "no-store");
    res.keep_alive(req.keep_alive());
    res.body() = body.dump() + "\n";
    res.prepare_payload();
    return res;
  }

  // A file of the operator's page. Public (it holds no data: everything it shows comes from the API, with
  // the token where the API needs it).
  http::response<http::string_body> asset(const http::request<http::string_body>& req,
                                          const dishmotiond::Asset& a) {
    http::response<http::string_body> res{http::status::ok, req.version()};
    secure(res);
    res.set(http::field::content_type, std::string(a.content_type));
    res.set(http::field::cache_control, "no-cache");
    res.keep_alive(req.keep_alive());
    if (req.method() != http::verb::head) res.body() = std::string(a.body);
    res.prepare_payload();
    if (req.method() == http::verb::head) res.content_length(a.body.size());
    return res;
  }

  // A WebSocket upgrade to the stream is admitted when it comes from no browser or from this service's own
  // page (Origin: the Host it asked for: no other site's page can read the stream through a visitor's
  // browser), and, where the API needs the token, with it: in Authorization, or, from a browser (which
  // cannot set that header on a WebSocket), as the subprotocol "bearer.TOKEN" beside "dishmotion".
  struct Refusal {
    http::status status = http::status::ok;  // ok: admitted
    std::string reason;
  };
  Refusal stream_refusal(const http::request<http::string_body>& req) {
    const auto origin = req.find(http::field::origin);
    if (origin != req.end()) {
      const auto host = req.find(http::field::host);
      const std::string o(origin->value());
      if (host == req.end() ||
          (o != "http://" + std::string(host->value()) && o != "https://" + std::string(host->value())))
        return {http::status::forbidden,
                fmt::format("the stream is not open to pages of another origin ({})", o)};
    }
    if (reads_open || authorised(req)) return {};
    const auto proto = req.find(http::field::sec_websocket_protocol);
    if (proto != req.end()) {
      const std::string all(proto->value());
      std::string_view v = all;
      while (!v.empty()) {
        const auto comma = v.find(',');
        std::string_view item = v.substr(0, comma);
        while (!item.empty() && item.front() == ' ') item.remove_prefix(1);
        while (!item.empty() && item.back() == ' ') item.remove_suffix(1);
        if (item.rfind("bearer.", 0) == 0 && same(std::string(item.substr(7)), token)) return {};
        if (comma == std::string_view::npos) break;
        v.remove_prefix(comma + 1);
      }
    }
    return {http::status::unauthorized,
            "the stream needs the token (Authorization: Bearer TOKEN, or the subprotocol bearer.TOKEN)"};
  }

  bool authorised(const http::request<http::string_body>& req) {
    const auto h = req.find(http::field::authorization);
    if (h == req.end()) return false;
    const std::string v(h->value());
    return v.rfind("Bearer ", 0) == 0 && same(v.substr(7), token);
  }

  http::response<http::string_body> handle(const http::request<http::string_body>& req,
                                           const std::string& who) {
    const std::string target(req.target());
    const std::string path = target.substr(0, target.find('?'));
    auto error = [&](http::status st, const std::string& why) { return reply(req, st, {{"error", why}}); };
    try {
      const bool read_only = req.method() == http::verb::get;
      if (read_only || req.method() == http::verb::head)
        if (const dishmotiond::Asset* a = dishmotiond::find_asset(path)) return asset(req, *a);
      if (!reads_open && !authorised(req))
        return error(http::status::unauthorized, "a valid bearer token is needed");
      if (req.method() == http::verb::post && path == "/api/v1/commands") {
        if (!authorised(req))
          return error(http::status::unauthorized,
                       "commands need 'Authorization: Bearer TOKEN' (the token is in the state directory)");
        const json body = json::parse(req.body(), nullptr, false);
        if (body.is_discarded()) return error(http::status::bad_request, "the body is not valid JSON");
        int status = 200;
        json answer = service.submit(body, "http", who, status);
        return reply(req, static_cast<http::status>(status), answer);
      }
      if (!read_only)
        return error(http::status::method_not_allowed,
                     fmt::format("{} {} is not an API call", std::string(req.method_string()), path));
      const auto q = query(target);
      if (path == "/api/v1/status") return reply(req, http::status::ok, service.status());
      if (path == "/api/v1/axes") return reply(req, http::status::ok, service.axes());
      if (path == "/api/v1/config") return reply(req, http::status::ok, service.config());
      if (path == "/api/v1/sky") {
        const json sky = service.sky();
        if (sky.is_null())
          return error(http::status::not_found, "this positioner is not an XY mount: it has no sky map");
        return reply(req, http::status::ok, sky);
      }
      if (path == "/api/v1/position_at") {
        if (!q.count("time"))
          return error(http::status::bad_request,
                       "position_at needs ?time= (ISO 8601 UTC or seconds since 1970)");
        const json r = service.position_at(parse_time(q.at("time"), "time"));
        if (r.is_null())
          return error(http::status::not_found,
                       fmt::format("the record holds no samples around {}", q.at("time")));
        return reply(req, http::status::ok, r);
      }
      if (path == "/api/v1/loop") {
        const ds::LoopStats l = service.loop_stats();
        return reply(req, http::status::ok,
                     {{"periods", l.periods},
                      {"overruns", l.overruns},
                      {"late_p50_us", l.late_p50 * 1e6},
                      {"late_p99_us", l.late_p99 * 1e6},
                      {"late_max_us", l.late_max * 1e6},
                      {"compute_p50_us", l.compute_p50 * 1e6},
                      {"compute_p99_us", l.compute_p99 * 1e6},
                      {"compute_max_us", l.compute_max * 1e6},
                      {"commands", l.commands},
                      {"command_p50_ms", l.command_p50 * 1e3},
                      {"command_p99_ms", l.command_p99 * 1e3},
                      {"command_max_ms", l.command_max * 1e3},
                      {"window", "the last 65536 periods"}});
      }
      if (path == "/api/v1/events") {
        if (q.count("last"))
          return reply(req, http::status::ok,
                       service.last_events(static_cast<int>(count_param(q, "last", 0, 1, 10000))));
        const std::uint64_t since = count_param(q, "since", 0, 0, std::numeric_limits<std::int64_t>::max());
        return reply(req, http::status::ok,
                     service.events(since, static_cast<int>(count_param(q, "limit", 1000, 1, 10000))));
      }
      if (path.rfind("/api/v1/commands/", 0) == 0) {
        const json c = service.command(count_param({{"id", path.substr(17)}}, "id", 0, 1,
                                                   std::numeric_limits<std::int64_t>::max()));
        if (c.is_null()) return error(http::status::not_found, fmt::format("no command {}", path.substr(17)));
        return reply(req, http::status::ok, c);
      }
      if (path == "/api/v1/telemetry") {
        const double to = q.count("to") ? parse_time(q.at("to"), "to") : service.now();
        const double from = q.count("from") ? parse_time(q.at("from"), "from") : to - 60;
        std::vector<std::string> axes;
        if (q.count("axes")) {
          std::string s = q.at("axes");
          for (std::size_t p = 0; p <= s.size();) {
            const std::size_t c = std::min(s.find(',', p), s.size());
            if (c > p) axes.push_back(s.substr(p, c - p));
            p = c + 1;
          }
        }
        double interval = 0;
        if (q.count("interval_s")) {
          std::size_t used = 0;
          const std::string& v = q.at("interval_s");
          try {
            interval = std::stod(v, &used);
          } catch (const std::exception&) {
            used = 0;
          }
          if (used == 0 || used != v.size())
            return error(http::status::bad_request, fmt::format("interval_s = '{}' is not a number", v));
        }
        json rows = service.telemetry(from, to, axes, 200000, interval);
        if (q.count("format") && q.at("format") == "csv") {
          http::response<http::string_body> res{http::status::ok, req.version()};
          res.set(http::field::content_type, "text/csv");
          std::string csv =
              "time,axis,demand_mm,actual_mm,error_mm,speed_mm_s,current_a,winding_temperature_c,motion_"
              "state\n";
          for (const json& r : rows)
            csv += fmt::format(
                "{:.3f},{},{:.6f},{:.6f},{:.6f},{:.6f},{:.4f},{:.3f},{}\n", r["time"].get<double>(),
                r["axis"].get<std::string>(), r["demand_mm"].get<double>(), r["actual_mm"].get<double>(),
                r["error_mm"].get<double>(), r["speed_mm_s"].get<double>(), r["current_a"].get<double>(),
                r["winding_temperature_c"].get<double>(), r["motion_state"].get<std::string>());
          res.body() = std::move(csv);
          res.keep_alive(req.keep_alive());
          res.prepare_payload();
          return res;
        }
        return reply(req, http::status::ok, rows);
      }
      return error(http::status::not_found,
                   fmt::format("no such resource {} (see / for the operator's page, /api/v1/status, "
                               "/api/v1/axes, /api/v1/config, /api/v1/sky, /api/v1/events, "
                               "/api/v1/telemetry, /api/v1/commands, /api/v1/stream)",
                               path));
    } catch (const std::exception& e) {
      return error(http::status::bad_request, e.what());
    }
  }

  void stream(tcp::socket socket, http::request<http::string_body> req) {
    websocket::stream<tcp::socket> ws(std::move(socket));
    // The subprotocol "dishmotion" when the client offered it (the page does, with its token beside it).
    const auto offered = req.find(http::field::sec_websocket_protocol);
    const bool named =
        offered != req.end() && std::string(offered->value()).find("dishmotion") != std::string::npos;
    ws.set_option(websocket::stream_base::decorator([named](websocket::response_type& res) {
      res.set(http::field::server, std::string("dishmotiond/") + dishmotion::kVersion);
      if (named) res.set(http::field::sec_websocket_protocol, "dishmotion");
    }));
    beast::error_code accept_ec;
    ws.accept(req, accept_ec);
    if (accept_ec) return;
    std::mutex m;
    std::condition_variable cv;
    std::deque<std::string> queue;
    bool closed = false;
    const int id = service.subscribe([&](const std::string& msg) {
      std::lock_guard<std::mutex> lock(m);
      if (queue.size() < kMaxStreamQueue) queue.push_back(msg);  // a slow client loses messages, not memory
      cv.notify_one();
    });
    // A reader notices the close.
    std::thread reader([&] {
      beast::flat_buffer b;
      beast::error_code ec;
      while (!ec) ws.read(b, ec), b.clear();
      std::lock_guard<std::mutex> lock(m);
      closed = true;
      cv.notify_one();
    });
    beast::error_code ec;
    ws.text(true);
    {
      const std::string hello = json{{"type", "status"}, {"status", service.status()}}.dump();
      ws.write(boost::asio::buffer(hello), ec);
    }
    while (!ec && !g_stop.load()) {
      std::unique_lock<std::mutex> lock(m);
      cv.wait_for(lock, std::chrono::milliseconds(200), [&] { return closed || !queue.empty(); });
      if (closed) break;
      std::deque<std::string> out;
      out.swap(queue);
      lock.unlock();
      for (const std::string& s : out) {
        ws.write(boost::asio::buffer(s), ec);
        if (ec) break;
      }
    }
    service.unsubscribe(id);
    beast::error_code ignore;
    ws.next_layer().shutdown(tcp::socket::shutdown_both, ignore);
    reader.join();
  }

  void session(tcp::socket socket) {
    struct Count {
      Count() { ++g_connections; }
      ~Count() { --g_connections; }
    } count;
    beast::error_code ec;
    const std::string who = socket.remote_endpoint(ec).address().to_string();
    // A client that sends nothing for 60 s is dropped (bounded: no thread waits for ever).
    timeval tv{60, 0};
    setsockopt(socket.native_handle(), SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
    // Each answer is one small write: no Nagle delay behind the client's delayed ACK.
    socket.set_option(tcp::no_delay(true), ec);
    beast::flat_buffer buffer(64 * 1024);
    for (;;) {
      http::request_parser<http::string_body> parser;
      parser.body_limit(kMaxBody);
      parser.header_limit(16 * 1024);
      http::read_header(socket, buffer, parser, ec);
      if (ec == http::error::end_of_stream || ec == beast::errc::not_connected) break;
      const auto length = parser.content_length();
      if ((!ec || ec == http::error::body_limit) && length && *length > kMaxBody) {
        ec = {};
        // Too large: discard what the client sends (up to a bound, so that it reads the answer rather than
        // a reset), answer 413 and close.
        std::size_t left = std::min<std::uint64_t>(*length, 16 * kMaxBody);
        left -= std::min(left, buffer.size());
        buffer.consume(buffer.size());
        std::array<char, 65536> sink;
        while (left > 0 && !ec)
          left -= socket.read_some(boost::asio::buffer(sink.data(), std::min(left, sink.size())), ec);
        http::request<http::string_body> dummy;
        http::response<http::string_body> res = reply(
            dummy, http::status::payload_too_large,
            {{"error",
              fmt::format("the body ({} bytes) is larger than the limit {} bytes", *length, kMaxBody)}});
        res.keep_alive(false);
        beast::error_code ignore;
        http::write(socket, res, ignore);
        break;
      }
      if (!ec) http::read(socket, buffer, parser, ec);
      if (ec) {
        // Malformed: answer once and close (the parser cannot resynchronise).
        http::request<http::string_body> dummy;
        http::response<http::string_body> res = reply(
            dummy, http::status::bad_request, {{"error", fmt::format("bad request: {}", ec.message())}});
        res.keep_alive(false);
        beast::error_code ignore;
        http::write(socket, res, ignore);
        break;
      }
      http::request<http::string_body> req = parser.release();
      if (websocket::is_upgrade(req) && std::string(req.target()).rfind("/api/v1/stream", 0) == 0) {
        const Refusal no = stream_refusal(req);
        if (no.status == http::status::ok) {
          stream(std::move(socket), std::move(req));
          return;
        }
        http::response<http::string_body> res = reply(req, no.status, {{"error", no.reason}});
        res.keep_alive(false);
        http::write(socket, res, ec);
        break;
      }
      http::response<http::string_body> res = handle(req, who);
      http::write(socket, res, ec);
      if (ec || !res.keep_alive()) break;
    }
    socket.shutdown(tcp::socket::shutdown_send, ec);
  }
};

struct Options {
  std::string config, listen = "127.0.0.1:8470", state_dir = "dishmotion-state", token_file,
                      preset = "medicina";
  std::string rotctld, modbus;               // the protocol fronts' ADDRESS:PORT (empty: off)
  std::vector<std::string> allowed_clients;  // their clients (empty: loopback ones)
  double time_scale = 0, loop_rate = 100, telemetry_rate = 10;
  bool demo = false, allow_remote = false;
  bool require_token = false;  // every request needs the token, on loopback too (a shared machine)
};

// The service configuration file (docs/service.md): strict like the others, every key known.
// A ConfigError whose message starts with "<file>:<line>: ", as the library's.
dishmotion::ConfigError config_error(const std::string& message, const std::string& path, int line) {
  return dishmotion::ConfigError(fmt::format("{}:{}: {}", path, line, message), path, line);
}

void read_config(const std::string& path, Options& o, ds::ServiceConfig& c) {
  toml::table t;
  try {
    t = toml::parse_file(path);
  } catch (const toml::parse_error& e) {
    throw config_error(std::string(e.description()), path, static_cast<int>(e.source().begin.line));
  }
  const std::set<std::string> known = {"preset",
                                       "positioner_file",
                                       "subreflector_file",
                                       "receivers_file",
                                       "drives_file",
                                       "drive_backend",
                                       "loop_rate_hz",
                                       "telemetry_rate_hz",
                                       "listen",
                                       "state_dir",
                                       "token_file",
                                       "retention_days",
                                       "elevation_stale_s",
                                       "following_error_mm",
                                       "time_scale",
                                       "site",
                                       "rotctld",
                                       "modbus",
                                       "allowed_clients",
                                       "require_token"};
  for (const auto& [k, v] : t) {
    const std::string key(k.str());
    if (!known.count(key))
      throw config_error(fmt::format("unknown key '{}'", key), path, static_cast<int>(v.source().begin.line));
  }
  auto str = [&](const char* k, std::string& out) {
    if (auto v = t[k].value<std::string>())
      out = *v;
    else if (t.contains(k))
      throw config_error(fmt::format("'{}' must be a string", k), path,
                         static_cast<int>(t[k].node()->source().begin.line));
  };
  auto num = [&](const char* k, double& out, double lo, double hi) {
    if (!t.contains(k)) return;
    const auto v = t[k].value<double>();
    const int line = static_cast<int>(t[k].node()->source().begin.line);
    if (!v) throw config_error(fmt::format("'{}' must be a number", k), path, line);
    if (!(*v >= lo && *v <= hi))
      throw config_error(fmt::format("{} = {} is outside [{}, {}]", k, *v, lo, hi), path, line);
    out = *v;
  };
  str("preset", o.preset);
  str("positioner_file", c.files.positioner);
  str("subreflector_file", c.files.subreflector);
  str("receivers_file", c.files.receivers);
  str("drives_file", c.files.drives);
  std::string backend = "simulated";
  str("drive_backend", backend);
  if (backend != "simulated")
    throw config_error(fmt::format("drive_backend = '{}': this build has the simulated drives only", backend),
                       path, static_cast<int>(t["drive_backend"].node()->source().begin.line));
  num("loop_rate_hz", o.loop_rate, 10, 1000);
  num("telemetry_rate_hz", o.telemetry_rate, 0.1, 100);
  str("listen", o.listen);
  str("state_dir", o.state_dir);
  str("token_file", o.token_file);
  double days = c.retention / 86400;
  num("retention_days", days, 0.001, 3650);
  c.retention = days * 86400;
  num("elevation_stale_s", c.controller.elevation_stale, 0.1, 3600);
  double fe = dishmotion::units::m_to_mm(c.controller.following_error);
  num("following_error_mm", fe, 0.01, 100);
  c.controller.following_error = dishmotion::units::mm_to_m(fe);
  num("time_scale", o.time_scale, 1, 1000);
  str("rotctld", o.rotctld);
  str("modbus", o.modbus);
  if (t.contains("require_token")) {
    const auto v = t["require_token"].value<bool>();
    if (!v)
      throw config_error("'require_token' must be true or false", path,
                         static_cast<int>(t["require_token"].node()->source().begin.line));
    o.require_token = *v;
  }
  if (t.contains("allowed_clients")) {
    const int line = static_cast<int>(t["allowed_clients"].node()->source().begin.line);
    const toml::array* a = t["allowed_clients"].as_array();
    if (!a) throw config_error("'allowed_clients' must be an array of IP addresses", path, line);
    o.allowed_clients.clear();
    for (const auto& v : *a) {
      const auto x = v.value<std::string>();
      if (!x) throw config_error("'allowed_clients' must be an array of IP addresses (strings)", path, line);
      o.allowed_clients.push_back(*x);
    }
    try {
      dishmotiond::AllowList check(o.allowed_clients);
    } catch (const dishmotion::InputError& e) {
      throw config_error(e.what(), path, line);
    }
  }
  std::string site;
  str("site", site);
  if (!site.empty()) {
    try {
      c.controller.site = dishmotion::presets::site(site);
    } catch (const dishmotion::InputError& e) {
      throw config_error(e.what(), path, static_cast<int>(t["site"].node()->source().begin.line));
    }
  }
}

// The demonstration (README's first command): a short scripted observation through the same command layer.
void demo(ds::Service& s) {
  // The demo plays the antenna's mount too: it sends the elevation every simulated second, as DISCOS does
  // (without it the elevation goes stale and the service holds, as it must).
  double elevation = 45.0, sent = -1e300;
  const bool xy = s.positioner().xy_mount() != nullptr;
  auto mount = [&] {
    if (xy || s.now() - sent < 1.0) return;
    sent = s.now();
    int code = 0;
    (void)s.submit({{"command", "set_elevation"}, {"args", {{"elevation_deg", elevation}}}}, "demo", "mount",
                   code);
  };
  std::string last;  // the state last shown
  auto show = [&] {
    const json st = s.status();
    const std::string now = fmt::format(
        "{}/{}{}", st["summary_state"].get<std::string>(), st["motion_state"].get<std::string>(),
        st["receiver"].is_string() ? ", receiver " + st["receiver"].get<std::string>() : std::string());
    if (now != last) {
      fmt::print("    state {}\n", now);
      last = now;
    }
    return st;
  };
  auto wait = [&](const std::function<bool(const json&)>& until, double seconds) {
    const double t0 = s.now();
    while (!g_stop.load() && s.now() - t0 < seconds) {
      mount();
      const json st = show();
      if (until(st)) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(5));  // 1 s of a 200× clock: the elevation fresh
    }
    return false;
  };
  // Each command's completion (its event in the record), then the state `until` asks for: the next step
  // starts only once this one has ended, never superseding it.
  std::uint64_t seen = 0;
  auto completed = [&](std::uint64_t id, double seconds) {
    const double t0 = s.now();
    const auto real0 = std::chrono::steady_clock::now();  // the record's own delay is in real time
    while (!g_stop.load() &&
           (s.now() - t0 < seconds || std::chrono::steady_clock::now() - real0 < std::chrono::seconds(2))) {
      mount();
      (void)show();
      for (const json& e : s.events(seen, 1000)) {
        seen = std::max(seen, e["id"].get<std::uint64_t>());
        if (e["kind"] == "completion" && e.value("command", std::uint64_t{0}) == id) {
          fmt::print("    {}: {}\n", e["completion"].get<std::string>(), e["text"].get<std::string>());
          return e["completion"] == "done";
        }
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    return false;
  };
  auto send = [&](json cmd, const std::function<bool(const json&)>& until, double seconds) {
    int code = 0;
    const json a = s.submit(cmd, "demo", "demo", code);
    fmt::print("> {}  ->  {}\n", cmd.dump(), a.dump());
    std::fflush(stdout);
    if (a.value("answer", "") == "accepted" && a.contains("id"))
      (void)completed(a["id"].get<std::uint64_t>(), seconds);
    if (until) wait(until, seconds);
  };
  auto motion_is = [](const char* m) { return [m](const json& st) { return st["motion_state"] == m; }; };
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  mount();
  send(
      {{"command", "enable"}}, [](const json& st) { return st["summary_state"] == "ENABLED"; }, 10);
  if (xy) {
    // An XY mount: slew to a direction, track a source (Cas A when it is up, else Polaris, which always is
    // at the RPA's site), stow.
    send({{"command", "point"}, {"args", {{"az_deg", 180.0}, {"el_deg", 45.0}}}}, motion_is("READY"), 600);
    int code = 0;
    json cmd = {{"command", "track"},
                {"args", {{"ra_deg", 350.866}, {"dec_deg", 58.812}, {"duration_s", 120}}}};
    json a = s.submit(cmd, "demo", "demo", code);
    fmt::print("> {}  ->  {}\n", cmd.dump(), a.dump());
    if (a["answer"] != "accepted")
      send({{"command", "track"}, {"args", {{"ra_deg", 37.954}, {"dec_deg", 89.264}, {"duration_s", 120}}}},
           nullptr, 0);
    wait(motion_is("TRACKING"), 600);
    fmt::print("  (tracking: the actuators follow the source through the mount's kinematics)\n");
    wait([](const json&) { return false; }, 60);
    send({{"command", "park"}}, motion_is("PARKED"), 900);
    fmt::print("demo done: the service keeps running (Ctrl-C to stop)\n");
    std::fflush(stdout);
    return;
  }
  send({{"command", "setup"}, {"args", {{"receiver", "KQW"}}}}, motion_is("READY"), 600);
  send({{"command", "elevation_tracking"}, {"args", {{"on", true}}}}, motion_is("TRACKING"), 10);
  for (double el : {50.0, 55.0, 60.0}) {
    elevation = el;
    fmt::print("  (the mount moves to {}°: the axes follow the receiver's elevation polynomials)\n", el);
    wait([](const json&) { return false; }, 10);
  }
  send({{"command", "beam_switch"},
        {"args", {{"throw_deg", 0.05}, {"about", "x"}, {"dwell_s", 2.0}, {"cycles", 3}}}},
       motion_is("TRACKING"), 600);
  send({{"command", "focus_change"}, {"args", {{"to", "primary"}, {"receiver", "XXP"}}}}, motion_is("READY"),
       900);
  send(
      {{"command", "focus_change"}, {"args", {{"to", "secondary"}, {"receiver", "KQW"}}}},
      [](const json& st) { return st["motion_state"] == "READY" || st["motion_state"] == "TRACKING"; }, 900);
  send({{"command", "park"}}, motion_is("PARKED"), 900);
  fmt::print("demo done: the service keeps running (Ctrl-C to stop)\n");
  std::fflush(stdout);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"dishmotiond: the positioner service (docs/service.md)"};
  Options o;
  app.add_option("--config", o.config, "service configuration (TOML)");
  app.add_option("--listen", o.listen, "address:port of the API (port 0: a free one)");
  app.add_option("--state-dir", o.state_dir, "where the record and the token are kept");
  app.add_option("--token-file", o.token_file, "the API token (default: <state dir>/token, created 0600)");
  app.add_option("--preset", o.preset,
                 "positioner preset: medicina (subreflector and receivers) or rpa (the RPA XY mount)");
  app.add_option("--time-scale", o.time_scale, "simulated clock K times faster than real time (1 to 1000)");
  app.add_option("--loop-rate-hz", o.loop_rate, "control loop rate (10 to 1000 Hz)");
  app.add_option("--telemetry-rate-hz", o.telemetry_rate, "telemetry rate (0.1 to 100 Hz)");
  app.add_flag("--demo", o.demo,
               "run a short scripted observation (setup, tracking, beam switch, focus change, park)");
  app.add_flag("--allow-remote", o.allow_remote,
               "allow listening on a non-loopback address (every request then needs the token)");
  app.add_flag("--require-token", o.require_token,
               "every request needs the token, also on loopback (reads, the stream and the page's data)");
  app.add_option("--rotctld", o.rotctld,
                 "serve Hamlib's rotctld protocol on ADDRESS:PORT (an XY mount; 4533 is rotctld's port)");
  app.add_option("--modbus", o.modbus,
                 "play the Medicina MSCU over Modbus TCP on ADDRESS:PORT (the Medicina positioner; DISCOS)");
  app.add_option("--allow-client", o.allowed_clients,
                 "a client address the protocol fronts accept (repeatable; default: loopback clients)");
  app.set_version_flag("--version", dishmotion::kVersion);
  CLI11_PARSE(app, argc, argv);
  try {
    ds::ServiceConfig c;
    if (!o.config.empty()) {
      // The file, then the flags given on the command line over it.
      Options f = o;
      read_config(o.config, f, c);
      if (!app.count("--listen")) o.listen = f.listen;
      if (!app.count("--state-dir")) o.state_dir = f.state_dir;
      if (!app.count("--token-file")) o.token_file = f.token_file;
      if (!app.count("--preset")) o.preset = f.preset;
      if (!app.count("--time-scale")) o.time_scale = f.time_scale;
      if (!app.count("--loop-rate-hz")) o.loop_rate = f.loop_rate;
      if (!app.count("--telemetry-rate-hz")) o.telemetry_rate = f.telemetry_rate;
      if (!app.count("--rotctld")) o.rotctld = f.rotctld;
      if (!app.count("--modbus")) o.modbus = f.modbus;
      if (!app.count("--allow-client")) o.allowed_clients = f.allowed_clients;
    }
    if (o.preset != "medicina" && o.preset != "rpa")
      throw dishmotion::InputError(fmt::format("--preset {}: the presets are medicina and rpa", o.preset));
    c.preset = o.preset;
    if (!(o.loop_rate >= 10 && o.loop_rate <= 1000))
      throw dishmotion::InputError(fmt::format("--loop-rate-hz {} is outside [10, 1000]", o.loop_rate));
    if (!(o.telemetry_rate >= 0.1 && o.telemetry_rate <= o.loop_rate))
      throw dishmotion::InputError(fmt::format("--telemetry-rate-hz {} is outside [0.1, the loop rate {}]",
                                               o.telemetry_rate, o.loop_rate));
    c.controller.period = 1.0 / o.loop_rate;
    c.controller.telemetry_interval = 1.0 / o.telemetry_rate;
    c.state_dir = o.state_dir;
    c.time_scale = o.time_scale > 0 ? o.time_scale : (o.demo ? 5.0 : 1.0);
    const auto colon = o.listen.rfind(':');
    if (colon == std::string::npos)
      throw dishmotion::InputError(fmt::format("--listen {}: must be ADDRESS:PORT", o.listen));
    const auto address = boost::asio::ip::make_address(o.listen.substr(0, colon));
    const int port = std::stoi(o.listen.substr(colon + 1));
    if (port < 0 || port > 65535)
      throw dishmotion::InputError(fmt::format("--listen port {} is outside [0, 65535]", port));
    if (!address.is_loopback() && !o.allow_remote)
      throw dishmotion::InputError(
          fmt::format("--listen {}: not a loopback address; add --allow-remote to mean it", o.listen));

    // Signals go to one thread (sigwait), not to whichever thread runs.
    sigset_t set;
    sigemptyset(&set);
    sigaddset(&set, SIGTERM);
    sigaddset(&set, SIGINT);
    pthread_sigmask(SIG_BLOCK, &set, nullptr);
    signal(SIGPIPE, SIG_IGN);

    ds::Service service(c);
    const std::string token_path =
        o.token_file.empty() ? (std::filesystem::path(o.state_dir) / "token").string() : o.token_file;
    Server server{service, read_or_create_token(token_path, o.token_file.empty()),
                  address.is_loopback() && !o.require_token};

    boost::asio::io_context io;
    tcp::acceptor acceptor(io, tcp::endpoint(address, static_cast<unsigned short>(port)));
    const auto ep = acceptor.local_endpoint();
    fmt::print("dishmotiond listening on {}:{}\n", ep.address().to_string(), ep.port());
    fmt::print("  API http://{0}:{1}/api/v1/status  stream ws://{0}:{1}/api/v1/stream  token {2}\n",
               ep.address().to_string(), ep.port(), token_path);
    fmt::print("  operator's page http://{}:{}/\n", ep.address().to_string(), ep.port());
    fmt::print("  positioner {} ({} axes, simulated drives, loop {} Hz, clock x{})\n",
               service.positioner().description().name, service.positioner().axes().size(), o.loop_rate,
               c.time_scale);
    // The protocol fronts (off unless asked for), checked before the loop starts.
    const dishmotiond::AllowList allow(o.allowed_clients);
    std::vector<std::string> fronts;
    if (!o.rotctld.empty()) {
      const auto e = dishmotiond::start_rotctld(
          service, dishmotiond::parse_endpoint(o.rotctld, "--rotctld", o.allow_remote), allow);
      fronts.push_back(fmt::format("  rotctld on {}:{} (clients: {})", e.address().to_string(), e.port(),
                                   allow.describe()));
    }
    if (!o.modbus.empty()) {
      const auto e = dishmotiond::start_modbus(
          service, dishmotiond::parse_endpoint(o.modbus, "--modbus", o.allow_remote), allow);
      fronts.push_back(fmt::format("  modbus (Medicina MSCU) on {}:{} (clients: {})", e.address().to_string(),
                                   e.port(), allow.describe()));
    }
    for (const std::string& f : fronts) fmt::print("{}\n", f);
    std::fflush(stdout);
    service.start();

    std::thread acceptor_thread([&] {
      for (;;) {
        beast::error_code ec;
        tcp::socket socket(io);
        acceptor.accept(socket, ec);
        if (g_stop.load()) break;
        if (ec) continue;
        if (g_connections.load() >= kMaxConnections) {
          socket.close(ec);  // bounded: the client retries
          continue;
        }
        std::thread([&server, s = std::move(socket)]() mutable {
          try {
            server.session(std::move(s));
          } catch (const std::exception&) {
          }
        }).detach();
      }
    });
    std::thread demo_thread;
    if (o.demo) demo_thread = std::thread([&] { demo(service); });

    int sig = 0;
    sigwait(&set, &sig);
    g_stop = true;
    fmt::print("dishmotiond: signal {}: every axis to rest, record flushed\n", sig);
    std::fflush(stdout);
    service.stop();
    beast::error_code ec;
    {
      // Wake the acceptor with a connection to itself (loopback) so that it sees the flag.
      tcp::socket wake(io);
      wake.connect(ep, ec);
    }
    acceptor_thread.join();
    acceptor.close(ec);
    if (demo_thread.joinable()) demo_thread.join();
    // Sessions still open are detached threads; exit without waiting for their clients.
    std::fflush(stdout);
    std::_Exit(0);
  } catch (const dishmotion::ConfigError& e) {
    fmt::print(stderr, "dishmotiond: {}\n", e.what());  // the message names the file and the line
    return 2;
  } catch (const std::exception& e) {
    fmt::print(stderr, "dishmotiond: {}\n", e.what());
    return 2;
  }
}
