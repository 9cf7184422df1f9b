// The service's HTTP API as a plain function (service/api.hpp): the router's answers and their one error
// shape, the query strings (against an independent percent-encoder), the whole-number parameters on and
// beyond their limits, and the service configuration file's reader (config/service_config.hpp).
#include <fmt/format.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <random>
#include <string>

#include "dishmotion/config/service_config.hpp"
#include "dishmotion/core/error.hpp"
#include "dishmotion/presets.hpp"
#include "dishmotion/service/api.hpp"
#include "dishmotion/service/service.hpp"

using namespace dishmotion;
using namespace dishmotion::service;
using nlohmann::json;

namespace {

struct Api {
  std::string dir;
  std::unique_ptr<Service> s;
  Api() {
    dir = (std::filesystem::temp_directory_path() / fmt::format("dm-api-{}", ::getpid())).string();
    std::filesystem::remove_all(dir);
    ServiceConfig c;
    c.state_dir = dir;
    c.time_scale = 20.0;
    s = std::make_unique<Service>(c);
    s->start();
  }
  ~Api() {
    s->stop();
    s.reset();
    std::filesystem::remove_all(dir);
  }
  std::pair<int, json> call(std::string_view method, std::string_view target, std::string_view body = "",
                            bool authorised = true, bool reads_open = true) {
    const ApiReply r = route(*s, ApiRequest{method, target, body, authorised, reads_open, "gtest"});
    EXPECT_EQ(r.content_type, "application/json") << target;
    return {r.status, json::parse(r.body)};
  }
};

// Percent-encodes every byte but the unreserved ones (RFC 3986 §2.3): written here on its own.
std::string encode(const std::string& s) {
  std::string out;
  for (unsigned char c : s) {
    if (std::isalnum(c) || c == '-' || c == '.' || c == '_' || c == '~')
      out += static_cast<char>(c);
    else
      out += fmt::format("%{:02X}", c);
  }
  return out;
}

}  // namespace

TEST(Api, EveryErrorHasTheOneShape) {
  Api a;
  struct Case {
    const char* method;
    const char* target;
    const char* body;
    bool authorised, reads_open;
    int status;
    const char* code;
  };
  const Case cases[] = {
      {"GET", "/api/v1/nothing", "", true, true, 404, "not_found"},
      {"GET", "/api/v1/sky", "", true, true, 404, "not_found"},  // a subreflector has no sky map
      {"DELETE", "/api/v1/status", "", true, true, 405, "method"},
      {"GET", "/api/v1/status", "", false, false, 401, "token"},
      {"POST", "/api/v1/commands", "{\"command\":\"enable\"}", false, true, 401, "token"},
      {"POST", "/api/v1/commands", "{not json", true, true, 400, "argument"},
      {"POST", "/api/v1/commands", "{\"command\":\"fly\"}", true, true, 400, "argument"},
      {"GET", "/api/v1/events?limit=0", "", true, true, 400, "argument"},
      {"GET", "/api/v1/events?last=x", "", true, true, 400, "argument"},
      // Bytes that are not UTF-8, quoted in the reason: replaced (U+FFFD), the answer still JSON.
      {"GET", "/api/v1/events?last=%FF%FE", "", true, true, 400, "argument"},
      {"GET", "/api/v1/telemetry?from=%32%30GPO%FFnow+", "", true, true, 400, "argument"},
      {"GET", "/api/v1/commands/12x", "", true, true, 400, "argument"},
      {"GET", "/api/v1/commands/999999", "", true, true, 404, "not_found"},
      {"GET", "/api/v1/telemetry?interval_s=abc", "", true, true, 400, "argument"},
      {"GET", "/api/v1/telemetry?from=yesterday", "", true, true, 400, "argument"},
      {"GET", "/api/v1/position_at", "", true, true, 400, "argument"},
  };
  for (const Case& c : cases) {
    const auto [status, body] = a.call(c.method, c.target, c.body, c.authorised, c.reads_open);
    EXPECT_EQ(status, c.status) << c.method << " " << c.target << ": " << body.dump();
    ASSERT_TRUE(body.is_object());
    EXPECT_EQ(body.value("code", ""), c.code) << c.target << ": " << body.dump();
    EXPECT_FALSE(body.value("reason", "").empty()) << c.target;
    EXPECT_FALSE(body.contains("error")) << c.target;
  }
  // A command's refusal has the same two keys, with its answer and id.
  const auto [status, body] = a.call("POST", "/api/v1/commands", R"({"command":"move","args":{"AZ1_mm":1}})");
  EXPECT_EQ(status, 200);
  EXPECT_EQ(body["answer"], "rejected");
  EXPECT_EQ(body["code"], "state");  // STANDBY
  EXPECT_TRUE(body["id"].is_number_integer());
  EXPECT_EQ(a.call("GET", fmt::format("/api/v1/commands/{}", body["id"].get<int>())).second["code"], "state");
}

TEST(Api, OnceStoppingNoCommandIsAcceptedButTheServicesOwnStop) {
  // A command the service accepts is one its loop will carry out: after SIGTERM's stop began, a client's
  // command is refused with code state, and recorded so.
  Api a;
  a.s->stop();
  const Submitted s = a.s->submit(cmd::Enable{}, "gtest", "me");
  EXPECT_FALSE(s.answer.accepted);
  EXPECT_EQ(s.answer.code, Refusal::kState) << s.answer.reason;
  const json c = a.s->command(s.id);
  EXPECT_EQ(c["answer"], "rejected") << c.dump();
  EXPECT_EQ(c["code"], "state") << c.dump();
}

TEST(Api, ReadsAnswerTheServicesViews) {
  Api a;
  EXPECT_EQ(a.call("GET", "/api/v1/status").second["summary_state"], "STANDBY");
  EXPECT_EQ(a.call("GET", "/api/v1/axes").second.size(), 7U);
  const auto [code, last] = a.call("GET", "/api/v1/events?last=10000");  // the maximum itself is taken
  EXPECT_EQ(code, 200);
  EXPECT_TRUE(last.is_array());
  const ApiReply csv = route(*a.s, ApiRequest{"GET", "/api/v1/telemetry?format=csv", "", false, true, "gtest"});
  EXPECT_EQ(csv.status, 200);
  EXPECT_EQ(csv.content_type, "text/csv");
  EXPECT_TRUE(csv.body.starts_with("time,axis,demand_mm"));
}

TEST(Api, QueryStringsDecodeWhatAnEncoderWrote) {
  std::mt19937 rng(20261217);
  std::uniform_int_distribution<int> byte(0, 255), len(0, 12);
  for (int n = 0; n < 20000; ++n) {
    std::map<std::string, std::string> want;
    std::string target = "/api/v1/x?";
    const int keys = 1 + n % 4;
    for (int k = 0; k < keys; ++k) {
      std::string key = fmt::format("k{}", k), value;
      const int l = len(rng);
      for (int i = 0; i < l; ++i) value += static_cast<char>(byte(rng));
      want[key] = value;
      target += fmt::format("{}{}={}", k ? "&" : "", key, encode(value));
    }
    ASSERT_EQ(parse_query(target), want) << target;
  }
  // '+' is a space; a '%' without two hex digits after it stays as it is; no '?' is no query.
  EXPECT_EQ(parse_query("/a?x=1+2&y=%zz&z=%4"), (std::map<std::string, std::string>{{"x", "1 2"}, {"y", "%zz"}, {"z", "%4"}}));
  EXPECT_TRUE(parse_query("/a").empty());
  EXPECT_EQ(parse_query("/a?flag").at("flag"), "");
}

TEST(Api, CountParametersAreTakenOnTheirLimitsAndRefusedBeyond) {
  std::mt19937_64 rng(7);
  for (int n = 0; n < 5000; ++n) {
    const std::uint64_t lo = rng() % 1000, hi = lo + rng() % 100000;
    for (std::uint64_t v : {lo, hi, lo + (hi - lo) / 2})
      EXPECT_EQ(count_param({{"p", std::to_string(v)}}, "p", 0, lo, hi), v);
    if (lo > 0) {
      EXPECT_THROW((void)count_param({{"p", std::to_string(lo - 1)}}, "p", 0, lo, hi), InputError);
    }
    EXPECT_THROW((void)count_param({{"p", std::to_string(hi + 1)}}, "p", 0, lo, hi), InputError);
  }
  EXPECT_EQ(count_param({}, "p", 42, 1, 10), 42U);  // absent: the fallback
  for (const char* bad : {"", "-1", "1e3", " 1", "0x10", "1.0", "99999999999999999999"}) {
    try {
      (void)count_param({{"limit", bad}}, "limit", 0, 0, 1000);
      ADD_FAILURE() << bad;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(fmt::format("limit = '{}'", bad)), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("[0, 1000]"), std::string::npos) << e.what();
    }
  }
}

TEST(ServiceConfigFile, EveryKeyIsReadWithItsUnit) {
  const config::ServiceFile f = config::parse_service_config(
      "preset = \"rpa\"\nloop_rate_hz = 200\nfollowing_error_mm = 2.5\nallowed_clients = [\"10.0.0.1\", \"::1\"]\n"
      "require_token = true\nsite = \"rpa\"\nhost_names = [\"dish.example.org\"]\n",
      "svc.toml");
  EXPECT_EQ(f.preset, "rpa");
  EXPECT_EQ(f.loop_rate_hz, 200.0);
  EXPECT_EQ(f.following_error_mm, 2.5);
  EXPECT_EQ(f.allowed_clients->size(), 2U);
  EXPECT_EQ(f.host_names->at(0), "dish.example.org");
  EXPECT_EQ(f.require_token, true);
  EXPECT_EQ(f.line.at("site"), 6);
  EXPECT_FALSE(f.telemetry_rate_hz);  // absent stays absent: the flags and defaults fill it
  EXPECT_FALSE(f.listen);
}

TEST(ServiceConfigFile, ErrorsNameTheFileTheLineTheValueAndTheLimit) {
  struct Case {
    const char* text;
    int line;
    const char* says;
  };
  const Case cases[] = {
      {"loop_rate_hz = 100\nloop_rate = 5\n", 2, "unknown key 'loop_rate'"},
      {"\n\nloop_rate_hz = 5000\n", 3, "loop_rate_hz = 5000 is outside [10, 1000]"},
      {"following_error_mm = nan\n", 1, "following_error_mm"},
      {"following_error_mm = \"big\"\n", 1, "must be a number"},
      {"require_token = 1\n", 1, "true or false"},
      {"allowed_clients = [\"10.0.0.1\", \"example.org\"]\n", 1, "'example.org' is not an IP address"},
      {"drives = \"ethercat\"\n", 1, "drives = 'ethercat'"},
      {"\nhost_names = [\"dish.example.org\", \"evil/x\"]\n", 2, "'evil/x' is not a DNS name"},
      {"hal_heartbeat_periods = 2.5\n", 1, "whole number"},
      {"preset = \"effelsberg\"\n", 1, "the presets are medicina and rpa"},
      {"listen = 8470\n", 1, "must be a string"},
      {"time_scale = [1]\n", 1, "must be a number"},
      {"a = = 1\n", 1, ""},
  };
  for (const Case& c : cases) {
    try {
      (void)config::parse_service_config(c.text, "svc.toml");
      ADD_FAILURE() << c.text;
    } catch (const ConfigError& e) {
      EXPECT_EQ(e.source(), "svc.toml");
      EXPECT_EQ(e.line(), c.line) << c.text << ": " << e.what();
      EXPECT_NE(std::string(e.what()).find(fmt::format("svc.toml:{}:", c.line)), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(c.says), std::string::npos) << e.what();
    }
  }
  EXPECT_THROW((void)config::load_service_config_file("/nonexistent/svc.toml"), Error);
}

// args_json is parse_command's inverse: random commands of every kind, written as the API's arguments and
// read back, are the same commands (to the rounding of mm and degrees).
namespace round_trip {

bool near(double a, double b) { return std::abs(a - b) <= 1e-12 * std::max(1.0, std::abs(a)); }
bool near(const cmd::AxisValues& a, const cmd::AxisValues& b) {
  if (a.size() != b.size()) return false;
  for (std::size_t k = 0; k < a.size(); ++k)
    if (a[k].first != b[k].first || !near(a[k].second, b[k].second)) return false;
  return true;
}
// One comparison per command's struct, field by field (those without arguments: equal by kind).
template <class T>
bool same(const T&, const T&) {
  return true;
}
bool same(const cmd::Setup& a, const cmd::Setup& b) { return a.receiver == b.receiver; }
bool same(const cmd::SetElevation& a, const cmd::SetElevation& b) { return near(a.elevation, b.elevation); }
bool same(const cmd::ElevationTracking& a, const cmd::ElevationTracking& b) { return a.on == b.on; }
bool same(const cmd::Move& a, const cmd::Move& b) {
  if (!near(a.targets, b.targets) || a.pose.has_value() != b.pose.has_value() || a.start_time != b.start_time)
    return false;
  for (int k = 0; a.pose && k < kVirtualAxes; ++k)
    if (!near((*a.pose)[virtual_dof(k)], (*b.pose)[virtual_dof(k)])) return false;
  return true;
}
bool same(const cmd::SetOffset& a, const cmd::SetOffset& b) {
  return a.system == b.system && near(a.axes, b.axes) && near(a.virtual_axes, b.virtual_axes);
}
bool same(const cmd::ClearOffset& a, const cmd::ClearOffset& b) {
  return a.system == b.system && a.axis == b.axis && a.virtual_axis == b.virtual_axis;
}
bool same(const cmd::BeamSwitch& a, const cmd::BeamSwitch& b) {
  return near(a.throw_angle, b.throw_angle) && near(a.dwell, b.dwell) && a.about == b.about && a.cycles == b.cycles;
}
bool same(const cmd::FocusChange& a, const cmd::FocusChange& b) {
  return a.to == b.to && a.receiver == b.receiver && near(a.positions, b.positions);
}
bool same(const cmd::Scan& a, const cmd::Scan& b) {
  return a.axis == b.axis && a.virtual_axis == b.virtual_axis && near(a.range, b.range) &&
         near(a.duration, b.duration) && a.start_time == b.start_time;
}
bool same(const cmd::Configure& a, const cmd::Configure& b) {
  if (a.limits.size() != b.limits.size()) return false;
  for (std::size_t k = 0; k < a.limits.size(); ++k)
    if (a.limits[k].first != b.limits[k].first || !near(a.limits[k].second.velocity, b.limits[k].second.velocity) ||
        !near(a.limits[k].second.acceleration, b.limits[k].second.acceleration))
      return false;
  return true;
}
bool same(const cmd::SimulateFault& a, const cmd::SimulateFault& b) {
  return a.axis == b.axis && a.fault == b.fault && a.on == b.on;
}
bool same(const cmd::ProgramTrack& a, const cmd::ProgramTrack& b) {
  if (a.points.size() != b.points.size()) return false;
  for (std::size_t k = 0; k < a.points.size(); ++k) {
    if (a.points[k].mask != b.points[k].mask || a.points[k].time != b.points[k].time) return false;
    for (std::size_t i = 0; i < static_cast<std::size_t>(kMaxAxes); ++i)
      if (!near(a.points[k].position[i], b.points[k].position[i])) return false;
  }
  return true;
}
bool same(const cmd::Point& a, const cmd::Point& b) { return near(a.azimuth, b.azimuth) && near(a.elevation, b.elevation); }
bool same(const cmd::Track& a, const cmd::Track& b) {
  return near(a.ra, b.ra) && near(a.dec, b.dec) && near(a.duration, b.duration);
}
bool same(const Command& a, const Command& b) {
  return a.kind() == b.kind() &&
         std::visit([&](const auto& x) { return same(x, std::get<std::remove_cvref_t<decltype(x)>>(b.args())); },
                    a.args());
}

// A random command of kind `k` on `p` (its arguments within what the API takes).
Command random_command(CommandKind k, const operations::Positioner& p, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const bool xy = p.xy_mount() != nullptr;
  const int axis = static_cast<int>(u(rng) * static_cast<double>(p.axes().size()));
  switch (k) {
    case CommandKind::kSetup:
      return cmd::Setup{p.receivers()[static_cast<std::size_t>(u(rng) * static_cast<double>(p.receivers().size()))].code};
    case CommandKind::kSetElevation:
      return cmd::SetElevation{u(rng) * units::kPi / 2};
    case CommandKind::kElevationTracking:
      return cmd::ElevationTracking{u(rng) < 0.5};
    case CommandKind::kMove: {
      cmd::Move c;
      c.targets = {{axis, (u(rng) - 0.5) * 0.1}};
      if (!xy && u(rng) < 0.5) {
        subreflector::Pose q;
        for (int j = 0; j < kVirtualAxes; ++j) q[virtual_dof(j)] = (u(rng) - 0.5) * 1e-2;
        c.pose = q;
      }
      if (u(rng) < 0.5) c.start_time = 1.8e9 + u(rng);
      return c;
    }
    case CommandKind::kSetOffset: {
      cmd::SetOffset c;
      c.system = u(rng) < 0.5;
      c.axes = {{axis, (u(rng) - 0.5) * 0.1}};
      if (!xy) c.virtual_axes = {{static_cast<int>(u(rng) * kVirtualAxes), (u(rng) - 0.5) * 1e-3}};
      return c;
    }
    case CommandKind::kClearOffset: {
      cmd::ClearOffset c;
      c.system = u(rng) < 0.5;
      if (!xy && u(rng) < 0.3)
        c.virtual_axis = static_cast<int>(u(rng) * kVirtualAxes);
      else
        c.axis = u(rng) < 0.3 ? -1 : axis;
      return c;
    }
    case CommandKind::kBeamSwitch: {
      cmd::BeamSwitch c;
      c.throw_angle = units::deg_to_rad(0.01 + u(rng));
      c.about = u(rng) < 0.5 ? 'x' : 'y';
      c.dwell = u(rng) * 10;
      c.cycles = 1 + static_cast<int>(u(rng) * 10);
      return c;
    }
    case CommandKind::kFocusChange: {
      cmd::FocusChange c;
      c.to = u(rng) < 0.5 ? operations::Focus::kPrimary : operations::Focus::kSecondary;
      if (u(rng) < 0.5)
        c.receiver = "XXP";
      else
        c.positions = {{axis, (u(rng) - 0.5) * 0.1}};
      return c;
    }
    case CommandKind::kScan: {
      cmd::Scan c;
      if (!xy && u(rng) < 0.5) {
        c.virtual_axis = static_cast<int>(u(rng) * kVirtualAxes);
        c.range = subreflector::is_angle(virtual_dof(c.virtual_axis)) ? units::deg_to_rad(0.01 + u(rng))
                                                                      : 1e-3 + u(rng) * 0.01;
      } else {
        c.axis = axis;
        c.range = 1e-3 + u(rng) * 0.01;
      }
      c.duration = 1 + u(rng) * 100;
      return c;
    }
    case CommandKind::kConfigure: {
      motion::Limits l = p.axes()[static_cast<std::size_t>(axis)].limits;
      l.velocity *= u(rng), l.acceleration *= u(rng);
      return cmd::Configure{{{axis, l}}};
    }
    case CommandKind::kSimulateFault: {
      cmd::SimulateFault c;
      c.axis = u(rng) < 0.2 ? -1 : axis;
      c.fault = static_cast<FaultKind>(static_cast<int>(u(rng) * kFaultKinds));
      c.on = u(rng) < 0.5;
      return c;
    }
    case CommandKind::kProgramTrack: {
      cmd::ProgramTrack c;
      for (int j = 0; j < 1 + static_cast<int>(u(rng) * 5); ++j) {
        TrackPoint q;
        q.time = 1.8e9 + j * 0.2;
        q.mask = 1U << axis;
        q.position[static_cast<std::size_t>(axis)] = (u(rng) - 0.5) * 0.1;
        c.points.push_back(q);
      }
      return c;
    }
    case CommandKind::kPoint:
      return cmd::Point{u(rng) * 2 * units::kPi * 0.999, u(rng) * units::kPi / 2};
    case CommandKind::kTrack:
      return cmd::Track{u(rng) * 2 * units::kPi * 0.999, (u(rng) - 0.5) * units::kPi,
                        u(rng) < 0.5 ? 0.0 : 1 + u(rng) * 1000};
    default:
      return Command::of(k);
  }
}

}  // namespace round_trip

TEST(CommandJson, EveryKindRoundTripsThroughTheApisArguments) {
  const operations::Positioner medicina = presets::medicina_positioner(), rpa = presets::rpa_positioner();
  std::mt19937_64 rng(17);
  int checked = 0;
  for (int n = 0; n < 20000; ++n) {
    const bool xy = n % 4 == 3;
    const operations::Positioner& p = xy ? rpa : medicina;
    const auto kind = static_cast<CommandKind>(n % kCommandKinds);
    if ((xy && subreflector_only(kind)) || (!xy && xy_only(kind))) continue;
    const Command c = round_trip::random_command(kind, p, rng);
    ASSERT_EQ(c.kind(), kind);
    const json request = {{"command", std::string(to_string(c.kind()))}, {"args", args_json(c, p)}};
    const Command r = parse_command(request, p);
    ASSERT_TRUE(round_trip::same(r, c)) << request.dump();
    ++checked;
  }
  EXPECT_GT(checked, 15000);
}

TEST(CommandJson, EachStructHoldsItsKind) {
  // The variant's alternatives in CommandKind's order (commands.cpp checks it at compile time); of() gives
  // the command of each kind.
  for (int k = 0; k < kCommandKinds; ++k)
    EXPECT_EQ(Command::of(static_cast<CommandKind>(k)).kind(), static_cast<CommandKind>(k)) << k;
  EXPECT_EQ(Command(cmd::Scan{}).kind(), CommandKind::kScan);
  EXPECT_NE(Command(cmd::Move{}).get<cmd::Move>(), nullptr);
  EXPECT_EQ(Command(cmd::Move{}).get<cmd::Scan>(), nullptr);
}
