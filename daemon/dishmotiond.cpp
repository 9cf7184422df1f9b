// dishmotiond: the positioner service (docs/service.md). A thin front: flags, the HTTP/WebSocket protocol
// (Boost.Beast, Debian's libboost-dev: header-only, the HTTP and WebSocket parsers of a well-kept library,
// and Asio's sockets without a second event library), the token, signals and the demonstration script.
// Everything it answers comes from dishmotion::service::Service.

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <signal.h>
#include <cstring>
#include <sys/stat.h>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>

#include <CLI/CLI.hpp>
#include <algorithm>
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

#include "dishmotion/config/service_config.hpp"
#include "dishmotion/core/error.hpp"
#include "dishmotion/hal/hal_hardware.hpp"
#include "dishmotion/service/api.hpp"
#include "dishmotion/service/json_text.hpp"
#include "dishmotion/service/service.hpp"
#include "dishmotion/sky/time.hpp"
#include "dishmotion/version.hpp"
#include "connections.hpp"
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
constexpr int kMaxConnections = 64, kMaxStreams = 16;
constexpr std::size_t kMaxStreamQueue = 256;  // messages queued for a slow WebSocket client, then dropped
constexpr std::size_t kMaxClientMessage = 4096;  // a WebSocket message from a client (this API needs none)
// The deadlines of a connection's steps [s] (connections.hpp): a whole request (headers and body, or the
// wait for the next one on a kept-alive connection), its answer (the service's work), each write.
constexpr double kRequestSeconds = 10, kAnswerSeconds = 120, kWriteSeconds = 10, kForever = 1e9;

std::atomic<bool> g_stop{false};

std::string read_or_create_token(const std::string& path, bool create) {
  if (std::filesystem::exists(path)) {
    std::ifstream in(path);
    if (!in)
      throw dishmotion::InputError(fmt::format("{}: cannot read the token file: {}", path, std::strerror(errno)));
    std::string t;
    std::getline(in, t);
    if (!t.empty() && t.back() == '\r') t.pop_back();  // a file written with CRLF line endings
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

struct Server {
  ds::Service& service;
  std::string token;
  bool reads_open = true;  // reads need no token: on loopback, unless --require-token
  dishmotiond::Connections connections{kMaxConnections, kMaxStreams};
  using Phase = dishmotiond::Connections::Phase;
  std::vector<std::string> hosts{};  // the Host header's admitted values (host_check); empty: any

  // The Host a request names must be this service's (its address, localhost on loopback, the configured
  // names): a page of another site whose name was rebound to this address (DNS rebinding) is refused. A
  // request without Host (HTTP/1.0 clients) is admitted.
  bool host_allowed(const http::request<http::string_body>& req) const {
    const auto h = req.find(http::field::host);
    if (h == req.end() || hosts.empty()) return true;
    std::string v(h->value());
    for (char& ch : v) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
    return std::find(hosts.begin(), hosts.end(), v) != hosts.end();
  }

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
    res.body() = ds::json_text(body) + "\n";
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
    const bool read_only = req.method() == http::verb::get || req.method() == http::verb::head;
    if (read_only)
      if (const dishmotiond::Asset* a = dishmotiond::find_asset(path)) return asset(req, *a);
    const std::string method(req.method_string());
    ds::ApiRequest r{method, target, req.body(), authorised(req), reads_open, who};
    const ds::ApiReply out = ds::route(service, r);
    http::response<http::string_body> res{static_cast<http::status>(out.status), req.version()};
    secure(res);
    res.set(http::field::content_type, out.content_type);
    res.set(http::field::cache_control, "no-store");
    if (!out.link.empty()) res.set(http::field::link, out.link);
    res.keep_alive(req.keep_alive());
    res.body() = out.body;
    res.prepare_payload();
    return res;
  }

  void stream(tcp::socket& socket, http::request<http::string_body> req, std::uint64_t conn) {
    websocket::stream<tcp::socket&> ws(socket);
    ws.read_message_max(kMaxClientMessage);  // larger: the stream is closed (too big)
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
      const std::string hello = ds::json_text(json{{"type", "status"}, {"status", service.status()}});
      connections.arm(conn, Phase::kStream, kWriteSeconds);
      ws.write(boost::asio::buffer(hello), ec);
    }
    while (!ec && !g_stop.load()) {
      std::unique_lock<std::mutex> lock(m);
      cv.wait_for(lock, std::chrono::milliseconds(200), [&] { return closed || !queue.empty(); });
      if (closed) break;
      std::deque<std::string> out;
      out.swap(queue);
      lock.unlock();
      // Each batch written within its deadline: a client that does not read is dropped.
      connections.arm(conn, Phase::kStream, kWriteSeconds);
      for (const std::string& s : out) {
        ws.write(boost::asio::buffer(s), ec);
        if (ec) break;
      }
      connections.arm(conn, Phase::kStream, kForever);
    }
    service.unsubscribe(id);
    beast::error_code ignore;
    socket.shutdown(tcp::socket::shutdown_both, ignore);
    reader.join();
  }

  // One connection, `conn` in the table (connections.hpp), until the client closes it, a deadline passes,
  // or its place is taken for a newcomer while it waits.
  void session(tcp::socket socket, std::uint64_t conn) {
    struct Leave {
      dishmotiond::Connections& c;
      std::uint64_t id;
      ~Leave() { c.leave(id); }  // before the socket closes (a parameter: destroyed after this)
    } leave{connections, conn};
    beast::error_code ec;
    const std::string who = socket.remote_endpoint(ec).address().to_string();
    // Each answer is one small write: no Nagle delay behind the client's delayed ACK.
    socket.set_option(tcp::no_delay(true), ec);
    beast::flat_buffer buffer(64 * 1024);
    for (;;) {
      // The whole request within its deadline (a client that sends nothing, or dribbles, is dropped).
      if (!connections.arm(conn, Phase::kWaiting, kRequestSeconds)) break;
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
        connections.arm(conn, Phase::kBusy, kWriteSeconds);
        http::request<http::string_body> dummy;
        http::response<http::string_body> res = reply(
            dummy, http::status::payload_too_large,
            ds::error_json("too_large",
                           fmt::format("the body ({} bytes) is larger than the limit {} bytes", *length, kMaxBody)));
        res.keep_alive(false);
        beast::error_code ignore;
        http::write(socket, res, ignore);
        break;
      }
      if (!ec) http::read(socket, buffer, parser, ec);
      if (ec == http::error::body_limit) {
        // A chunked body beyond the limit (no length to tell it at once): 413 as for a stated one.
        connections.arm(conn, Phase::kBusy, kWriteSeconds);
        http::request<http::string_body> dummy;
        http::response<http::string_body> res = reply(
            dummy, http::status::payload_too_large,
            ds::error_json("too_large", fmt::format("the body is larger than the limit {} bytes", kMaxBody)));
        res.keep_alive(false);
        beast::error_code ignore;
        http::write(socket, res, ignore);
        break;
      }
      if (ec) {
        connections.arm(conn, Phase::kBusy, kWriteSeconds);
        // Malformed: answer once and close (the parser cannot resynchronise).
        http::request<http::string_body> dummy;
        http::response<http::string_body> res = reply(
            dummy, http::status::bad_request, ds::error_json("bad_request", fmt::format("bad request: {}", ec.message())));
        res.keep_alive(false);
        beast::error_code ignore;
        http::write(socket, res, ignore);
        break;
      }
      http::request<http::string_body> req = parser.release();
      if (!host_allowed(req)) {
        connections.arm(conn, Phase::kBusy, kWriteSeconds);
        http::response<http::string_body> res = reply(
            req, http::status::forbidden,
            ds::error_json("host", fmt::format("Host '{}' is not this service's ({}; --host-name adds names)",
                                               std::string(req[http::field::host]), fmt::join(hosts, ", "))));
        res.keep_alive(false);
        http::write(socket, res, ec);
        break;
      }
      if (websocket::is_upgrade(req) && std::string(req.target()).rfind("/api/v1/stream", 0) == 0) {
        Refusal no = stream_refusal(req);
        std::string code = no.status == http::status::forbidden ? "origin" : "token";
        if (no.status == http::status::ok) {
          if (connections.arm(conn, Phase::kStream, kWriteSeconds)) {
            stream(socket, std::move(req), conn);
            return;
          }
          no = {http::status::service_unavailable,
                fmt::format("{} streams are open already (the most there may be): try again", kMaxStreams)};
          code = "busy";
        }
        connections.arm(conn, Phase::kBusy, kWriteSeconds);
        http::response<http::string_body> res = reply(req, no.status, ds::error_json(code, no.reason));
        res.keep_alive(false);
        http::write(socket, res, ec);
        break;
      }
      if (!connections.arm(conn, Phase::kBusy, kAnswerSeconds)) break;
      http::response<http::string_body> res = handle(req, who);
      connections.arm(conn, Phase::kBusy, kWriteSeconds);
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
  std::vector<std::string> host_names;       // the names the API is reached by (the Host header)
  double time_scale = 0, loop_rate = 100, telemetry_rate = 10;
  bool demo = false, allow_remote = false;
  bool require_token = false;  // every request needs the token, on loopback too (a shared machine)
  std::string drives = "simulated";  // or "hal"
  dishmotion::hal::HalOptions hal;
  bool print_hal_sim = false;
};

// The service configuration file (docs/service.md; read by config/service_config.hpp) into the options and
// the service's configuration, units converted here. What the reader cannot check (a site's name: the
// presets') is a ConfigError at the key's line.
void apply_config(const std::string& path, Options& o, ds::ServiceConfig& c) {
  const dishmotion::config::ServiceFile f = dishmotion::config::load_service_config_file(path);
  auto take = [](const auto& from, auto& to) {
    if (from) to = *from;
  };
  take(f.preset, o.preset);
  take(f.positioner_file, c.files.positioner);
  take(f.subreflector_file, c.files.subreflector);
  take(f.receivers_file, c.files.receivers);
  take(f.drives_file, c.files.drives);
  take(f.loop_rate_hz, o.loop_rate);
  take(f.telemetry_rate_hz, o.telemetry_rate);
  take(f.listen, o.listen);
  take(f.state_dir, o.state_dir);
  take(f.token_file, o.token_file);
  if (f.retention_days) c.retention = *f.retention_days * 86400;
  take(f.elevation_stale_s, c.controller.elevation_stale);
  if (f.following_error_mm) c.controller.following_error = dishmotion::units::mm_to_m(*f.following_error_mm);
  take(f.time_scale, o.time_scale);
  take(f.rotctld, o.rotctld);
  take(f.modbus, o.modbus);
  take(f.require_token, o.require_token);
  take(f.allowed_clients, o.allowed_clients);
  take(f.host_names, o.host_names);
  take(f.drives, o.drives);
  take(f.hal_component, o.hal.component);
  if (f.hal_heartbeat_periods) o.hal.heartbeat_periods = static_cast<int>(*f.hal_heartbeat_periods);
  if (f.site) {
    try {
      c.controller.site = dishmotion::presets::site(*f.site);
    } catch (const dishmotion::InputError& e) {
      const int line = f.line.at("site");
      throw dishmotion::ConfigError(fmt::format("{}:{}: {}", path, line, e.what()), path, line);
    }
  }
}

// The demonstration (README's first command): a short scripted observation through the typed command layer,
// as every in-process front (Service::submit(Command), Service::snapshot()).
class Demo {
 public:
  explicit Demo(ds::Service& s) : s_(s) {}

  void run() {
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    mount();
    send(ds::cmd::Enable{}, [](const ds::Status& st) { return st.summary == ds::SummaryState::kEnabled; }, 10);
    if (s_.positioner().xy_mount() != nullptr)
      xy_mount();
    else
      subreflector();
    fmt::print("demo done: the service keeps running (Ctrl-C to stop)\n");
    std::fflush(stdout);
  }

 private:
  using Until = std::function<bool(const ds::Status&)>;
  static Until motion_is(ds::MotionState m) {
    return [m](const ds::Status& st) { return st.motion == m; };
  }
  static Until never() {
    return [](const ds::Status&) { return false; };
  }

  // An XY mount: slew to a direction, track a source (Cas A when it is up, else Polaris, which always is at
  // the RPA's site), stow.
  void xy_mount() {
    namespace units = dishmotion::units;
    send(ds::cmd::Point{units::deg_to_rad(180.0), units::deg_to_rad(45.0)}, motion_is(ds::MotionState::kReady),
         600);
    auto track = [](double ra_deg, double dec_deg) {
      return ds::Command(ds::cmd::Track{units::deg_to_rad(ra_deg), units::deg_to_rad(dec_deg), 120.0});
    };
    const ds::Command cas_a = track(350.866, 58.812);
    const ds::Submitted a = s_.submit(cas_a, "demo", "demo");
    fmt::print("{}\n", describe(cas_a, a));
    if (!a.answer.accepted) send(track(37.954, 89.264), nullptr, 0);
    wait(motion_is(ds::MotionState::kTracking), 600);
    fmt::print("  (tracking: the actuators follow the source through the mount's kinematics)\n");
    wait(never(), 60);
    send(ds::cmd::Park{}, motion_is(ds::MotionState::kParked), 900);
  }

  // The subreflector: a receiver set up and tracked with the elevation, a beam switch, the focus change to the
  // primary focus and back, park.
  void subreflector() {
    namespace units = dishmotion::units;
    using dishmotion::operations::Focus;
    send(ds::cmd::Setup{"KQW"}, motion_is(ds::MotionState::kReady), 600);
    send(ds::cmd::ElevationTracking{true}, motion_is(ds::MotionState::kTracking), 10);
    for (double el : {50.0, 55.0, 60.0}) {
      elevation_ = el;
      fmt::print("  (the mount moves to {}°: the axes follow the receiver's elevation polynomials)\n", el);
      wait(never(), 10);
    }
    ds::cmd::BeamSwitch beam;
    beam.throw_angle = units::deg_to_rad(0.05), beam.about = 'x', beam.dwell = 2.0, beam.cycles = 3;
    send(beam, motion_is(ds::MotionState::kTracking), 600);
    send(ds::cmd::FocusChange{Focus::kPrimary, "XXP", {}}, motion_is(ds::MotionState::kReady), 900);
    send(ds::cmd::FocusChange{Focus::kSecondary, "KQW", {}},
         [](const ds::Status& st) {
           return st.motion == ds::MotionState::kReady || st.motion == ds::MotionState::kTracking;
         },
         900);
    send(ds::cmd::Park{}, motion_is(ds::MotionState::kParked), 900);
  }

  // The demo plays the antenna's mount too: it sends the elevation every simulated second, as DISCOS does
  // (without it the elevation goes stale and the service holds, as it must).
  void mount() {
    if (s_.positioner().xy_mount() != nullptr || s_.now() - sent_ < 1.0) return;
    sent_ = s_.now();
    (void)s_.submit(ds::cmd::SetElevation{dishmotion::units::deg_to_rad(elevation_)}, "demo", "mount");
  }
  // The state, printed when it changes.
  ds::Status show() {
    const ds::Status st = s_.snapshot();
    const bool receiver = st.receiver[0] != '\0' && st.receiver[0] != '-';
    const std::string now = fmt::format("{}/{}{}", ds::to_string(st.summary), ds::to_string(st.motion),
                                        receiver ? fmt::format(", receiver {}", st.receiver) : std::string());
    if (now != last_) {
      fmt::print("    state {}\n", now);
      last_ = now;
    }
    return st;
  }
  bool wait(const Until& until, double seconds) {
    const double t0 = s_.now();
    while (!g_stop.load() && s_.now() - t0 < seconds) {
      mount();
      if (until(show())) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(5));  // 1 s of a 200× clock: the elevation fresh
    }
    return false;
  }
  // Each command's completion (its event in the record), then the state `until` asks for: the next step
  // starts only once this one has ended, never superseding it.
  bool completed(std::uint64_t id, double seconds) {
    const double t0 = s_.now();
    const auto real0 = std::chrono::steady_clock::now();  // the record's own delay is in real time
    while (!g_stop.load() &&
           (s_.now() - t0 < seconds || std::chrono::steady_clock::now() - real0 < std::chrono::seconds(2))) {
      mount();
      (void)show();
      for (const json& e : s_.events(seen_, 1000)) {
        seen_ = std::max(seen_, e["id"].get<std::uint64_t>());
        if (e["kind"] == "completion" && e.value("command", std::uint64_t{0}) == id) {
          fmt::print("    {}: {}\n", e["completion"].get<std::string>(), e["text"].get<std::string>());
          return e["completion"] == "done";
        }
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    return false;
  }
  bool send(const ds::Command& cmd, const Until& until, double seconds) {
    if (g_stop.load()) return false;  // stopping: no further step
    const ds::Submitted a = s_.submit(cmd, "demo", "demo");
    fmt::print("{}\n", describe(cmd, a));
    std::fflush(stdout);
    if (a.answer.accepted) (void)completed(a.id, seconds);
    if (until) wait(until, seconds);
    return a.answer.accepted;
  }
  std::string describe(const ds::Command& c, const ds::Submitted& a) const {
    return fmt::format("> {} {}  ->  #{} {}{}", ds::to_string(c.kind()),
                       ds::json_text(ds::args_json(c, s_.positioner())), a.id,
                       a.answer.accepted ? "accepted" : "rejected",
                       a.answer.accepted ? "" : fmt::format(" [{}]: {}", ds::to_string(a.answer.code), a.answer.reason));
  }

  ds::Service& s_;
  double elevation_ = 45.0;  // [deg], the mount's
  double sent_ = -1e300;     // when the elevation was last sent [s of the service's clock]
  std::string last_;         // the state last shown
  std::uint64_t seen_ = 0;   // the last event read
};

// The service's configuration from the options: the file's (--config) under the flags given on the command
// line, each checked.
ds::ServiceConfig service_config(Options& o, const CLI::App& app) {
  ds::ServiceConfig c;
  if (!o.config.empty()) {
    // The file, then the flags given on the command line over it.
    Options f = o;
    apply_config(o.config, f, c);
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
    if (!app.count("--host-name")) o.host_names = f.host_names;
    if (!app.count("--drives")) o.drives = f.drives;
    if (!app.count("--hal-component")) o.hal.component = f.hal.component;
    if (!app.count("--hal-heartbeat-periods")) o.hal.heartbeat_periods = f.hal.heartbeat_periods;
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
  if (o.drives != "simulated" && o.drives != "hal")
    throw dishmotion::InputError(fmt::format("--drives {}: the drives are simulated or hal", o.drives));
  const bool hal = o.drives == "hal";
  // Real drives run on the wall clock: the demo's faster clock is the simulation's.
  c.time_scale = o.time_scale > 0 ? o.time_scale : (o.demo && !hal ? 5.0 : 1.0);
  if (hal) {
    if (!(o.hal.heartbeat_periods >= 0 && o.hal.heartbeat_periods <= 10000))
      throw dishmotion::InputError(
          fmt::format("--hal-heartbeat-periods {} is outside [0, 10000]", o.hal.heartbeat_periods));
    c.drives = [h = o.hal](const dishmotion::operations::Positioner& p, double) {
      return dishmotion::hal::make_hal_hardware(p, h);
    };
  }
  return c;
}

// The HAL file of the configured positioner's simulated plant, its axes at the service's rest positions.
void print_hal_sim(const ds::ServiceConfig& c, const Options& o) {
  const dishmotion::operations::Positioner p = ds::service_positioner(c);
  std::vector<ds::SwitchPositions> switches;
  for (const auto& a : p.axes()) switches.push_back(ds::switch_positions(a, p.drive_of(a).actuator));
  fmt::print("{}", dishmotion::hal::sim_hal_file(p, p.rest_at_secondary(), switches, o.hal, c.preset));
}

// The API's address from --listen: loopback unless --allow-remote says otherwise.
tcp::endpoint listen_endpoint(const Options& o) {
  return dishmotiond::parse_endpoint(o.listen, "--listen", o.allow_remote);
}

// The protocol fronts (off unless asked for), started before the loop: a line for each.
std::vector<std::string> start_fronts(ds::Service& service, const Options& o) {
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
  return fronts;
}

// Each connection on a thread of its own, with a place in the table (connections.hpp: at most
// kMaxConnections, a newcomer taking the place of the longest waiting), until g_stop. With every place busy
// answering, a newcomer is answered 503 at once (a write that cannot block) and closed.
void accept_connections(tcp::acceptor& acceptor, boost::asio::io_context& io, Server& server) {
  for (;;) {
    beast::error_code ec;
    tcp::socket socket(io);
    acceptor.accept(socket, ec);
    if (g_stop.load()) break;
    if (ec) continue;
    const std::uint64_t conn = server.connections.admit(socket.native_handle());
    if (conn == 0) {
      const std::string body = ds::json_text(ds::error_json(
          "busy", fmt::format("every one of the {} connections is answering a request: try again", kMaxConnections)));
      const std::string res = fmt::format(
          "HTTP/1.1 503 Service Unavailable\r\nContent-Type: application/json\r\nContent-Length: {}\r\n"
          "Connection: close\r\n\r\n{}",
          body.size(), body);
      (void)::send(socket.native_handle(), res.data(), res.size(), MSG_DONTWAIT | MSG_NOSIGNAL);
      socket.close(ec);
      continue;
    }
    std::thread([&server, conn, s = std::move(socket)]() mutable {
      try {
        server.session(std::move(s), conn);
      } catch (const std::exception&) {
      }
    }).detach();
  }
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
  app.add_option("--host-name", o.host_names,
                 "a name the API is reached by (repeatable): its Host header is admitted beside the address");
  app.add_option("--allow-client", o.allowed_clients,
                 "a client address the protocol fronts accept (repeatable; default: loopback clients)");
  app.add_option("--drives", o.drives,
                 "the drives: simulated, or hal (LinuxCNC's HAL, running: docs/hardware.md)");
  app.add_option("--hal-component", o.hal.component, "the HAL component's name, its pins' prefix (drives hal)");
  app.add_option("--hal-heartbeat-periods", o.hal.heartbeat_periods,
                 "HAL's heartbeat-in unchanged this many periods: link_loss on every axis (0: not watched)");
  app.add_flag("--print-hal-sim", o.print_hal_sim,
               "print the HAL file of the preset's simulated plant (packaging/hal/sim-<preset>.hal) and exit");
  app.set_version_flag("--version", dishmotion::kVersion);
  CLI11_PARSE(app, argc, argv);
  try {
    ds::ServiceConfig c = service_config(o, app);
    if (o.print_hal_sim) {
      print_hal_sim(c, o);
      return 0;
    }
    const tcp::endpoint listen = listen_endpoint(o);
    // Signals go to one thread (sigwait), not to whichever thread runs.
    sigset_t set;
    sigemptyset(&set);
    // SIGTERM, SIGINT and SIGQUIT stop the service safely (every axis to rest, the record flushed); SIGHUP,
    // SIGUSR1 and SIGUSR2 are ignored with a line (a daemon's reload and user signals: there is nothing to
    // reload, and their default action would kill the process mid-move).
    sigaddset(&set, SIGTERM);
    sigaddset(&set, SIGINT);
    sigaddset(&set, SIGQUIT);
    sigaddset(&set, SIGHUP);
    sigaddset(&set, SIGUSR1);
    sigaddset(&set, SIGUSR2);
    pthread_sigmask(SIG_BLOCK, &set, nullptr);
    signal(SIGPIPE, SIG_IGN);

    // The port first: a port in use exits (2) before anything is created on disk.
    boost::asio::io_context io;
    tcp::acceptor acceptor(io);
    try {
      acceptor.open(listen.protocol());
      acceptor.set_option(tcp::acceptor::reuse_address(true));
      acceptor.bind(listen);
      acceptor.listen();
    } catch (const boost::system::system_error& e) {
      throw dishmotion::InputError(fmt::format("cannot listen on {}:{}: {}", listen.address().to_string(),
                                               listen.port(), e.code().message()));
    }
    ds::Service service(c);
    const std::string token_path =
        o.token_file.empty() ? (std::filesystem::path(o.state_dir) / "token").string() : o.token_file;
    Server server{service, read_or_create_token(token_path, o.token_file.empty()),
                  listen.address().is_loopback() && !o.require_token};
    const auto ep = acceptor.local_endpoint();
    // The address as a URL names it: an IPv6 one in brackets.
    const std::string host =
        ep.address().is_v6() ? "[" + ep.address().to_string() + "]" : ep.address().to_string();
    {
      // The Host values admitted (host_allowed): the address and port, localhost's names on loopback, and
      // each configured name with the port (and without, as a proxy in front may send it).
      const std::string port = std::to_string(ep.port());
      server.hosts.push_back(host + ":" + port);
      if (ep.address().is_loopback())
        for (const char* n : {"localhost", "127.0.0.1", "[::1]"}) server.hosts.push_back(std::string(n) + ":" + port);
      for (std::string n : o.host_names) {
        for (char& ch : n) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
        server.hosts.push_back(n + ":" + port);
        server.hosts.push_back(n);
      }
    }
    fmt::print("dishmotiond listening on {}:{}\n", host, ep.port());
    fmt::print("  API http://{0}:{1}/api/v1/status  stream ws://{0}:{1}/api/v1/stream  token {2}\n",
               host, ep.port(), token_path);
    fmt::print("  operator's page http://{}:{}/\n", host, ep.port());
    fmt::print("  positioner {} ({} axes, {}, loop {} Hz, clock x{})\n",
               service.positioner().description().name, service.positioner().axes().size(),
               o.drives == "hal" ? fmt::format("drives on HAL as component '{}'", o.hal.component)
                                 : std::string("simulated drives"),
               o.loop_rate, c.time_scale);
    // The protocol fronts (off unless asked for), checked before the loop starts.
    const std::vector<std::string> fronts = start_fronts(service, o);
    for (const std::string& f : fronts) fmt::print("{}\n", f);
    std::fflush(stdout);
    service.start();

    std::thread acceptor_thread([&] { accept_connections(acceptor, io, server); });
    std::thread demo_thread;
    if (o.demo) demo_thread = std::thread([&] { Demo(service).run(); });

    int sig = 0;
    while (sigwait(&set, &sig) == 0 && (sig == SIGHUP || sig == SIGUSR1 || sig == SIGUSR2)) {
      fmt::print("dishmotiond: signal {} ({}) ignored: SIGTERM, SIGINT or SIGQUIT stop the service\n", sig,
                 strsignal(sig));
      std::fflush(stdout);
    }
    g_stop = true;
    fmt::print("dishmotiond: signal {}: every axis to rest, then exit\n", sig);
    std::fflush(stdout);
    const bool rest = service.stop();
    fmt::print("dishmotiond: {}\n", rest ? "every axis at rest; exit" : "the axes did not come to rest within 10 s; exit");
    beast::error_code ec;
    {
      // Wake the acceptor with a connection to itself (loopback) so that it sees the flag.
      tcp::socket wake(io);
      wake.connect(ep, ec);
    }
    acceptor_thread.join();
    acceptor.close(ec);
    if (demo_thread.joinable()) demo_thread.join();
    // Sessions still open are detached threads; exit without waiting for their clients. 1: not at rest.
    std::fflush(stdout);
    std::_Exit(rest ? 0 : 1);
  } catch (const dishmotion::ConfigError& e) {
    fmt::print(stderr, "dishmotiond: {}\n", e.what());  // the message names the file and the line
    return 2;
  } catch (const std::exception& e) {
    fmt::print(stderr, "dishmotiond: {}\n", e.what());
    return 2;
  }
}
