#include "dishmotion/service/api.hpp"
#include "dishmotion/service/json_text.hpp"

#include <fmt/format.h>

#include <cctype>
#include <limits>

#include "dishmotion/core/error.hpp"
#include "dishmotion/service/service.hpp"
#include "dishmotion/sky/time.hpp"

namespace dishmotion::service {

using nlohmann::json;

json error_json(std::string_view code, std::string_view reason) {
  return {{"code", std::string(code)}, {"reason", std::string(reason)}};
}

std::map<std::string, std::string> parse_query(std::string_view target) {
  std::map<std::string, std::string> q;
  const auto p = target.find('?');
  if (p == std::string_view::npos) return q;
  std::string_view s = target.substr(p + 1);
  auto hex = [](char c) { return std::isxdigit(static_cast<unsigned char>(c)) != 0; };
  auto value = [](char c) { return c <= '9' ? c - '0' : (c | 0x20) - 'a' + 10; };
  auto decode = [&](std::string_view v) {
    std::string out;
    for (std::size_t i = 0; i < v.size(); ++i) {
      if (v[i] == '%' && i + 2 < v.size() && hex(v[i + 1]) && hex(v[i + 2])) {
        out += static_cast<char>(value(v[i + 1]) * 16 + value(v[i + 2]));  // %XY (RFC 3986); else literal
        i += 2;
      } else {
        out += v[i] == '+' ? ' ' : v[i];
      }
    }
    return out;
  };
  while (!s.empty()) {
    const auto amp = s.find('&');
    const std::string_view kv = s.substr(0, amp);
    const auto eq = kv.find('=');
    q[decode(kv.substr(0, eq))] = eq == std::string_view::npos ? "" : decode(kv.substr(eq + 1));
    if (amp == std::string_view::npos) break;
    s = s.substr(amp + 1);
  }
  return q;
}

std::uint64_t count_param(const std::map<std::string, std::string>& q, const char* name, std::uint64_t fallback,
                          std::uint64_t lo, std::uint64_t hi) {
  const auto it = q.find(name);
  if (it == q.end()) return fallback;
  const std::string& v = it->second;
  std::uint64_t x = 0;
  const bool digits = !v.empty() && v.size() <= 19 && v.find_first_not_of("0123456789") == std::string::npos;
  if (digits) x = std::stoull(v);
  if (!digits || x < lo || x > hi)
    throw InputError(
        fmt::format("query parameter {} = '{}' must be a whole number in [{}, {}]", name, v, lo, hi));
  return x;
}

namespace {

ApiReply reply(int status, const json& body) { return ApiReply{status, "application/json", json_text(body) + "\n", {}}; }
ApiReply error(int status, std::string_view code, std::string_view reason) {
  return reply(status, error_json(code, reason));
}

double parse_time(const std::map<std::string, std::string>& q, const char* name, double fallback) {
  const auto it = q.find(name);
  return it == q.end() ? fallback : sky::parse_unix_time(it->second, name);
}

ApiReply loop_view(Service& service) {
  const LoopStats l = service.loop_stats();
  return reply(200, {{"periods", l.periods},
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

// The target of the next page: this request's, its `after` replaced by the cursor (percent-encoded: a
// cursor holds '+' and '@').
std::string next_target(std::string_view target, const std::string& cursor) {
  const std::size_t q = target.find('?');
  std::string out(target.substr(0, q));
  char sep = '?';
  if (q != std::string_view::npos)
    for (std::size_t p = q + 1; p <= target.size();) {
      const std::size_t amp = std::min(target.find('&', p), target.size());
      const std::string_view kv = target.substr(p, amp - p);
      if (!kv.empty() && !kv.starts_with("after=") && kv != "after") {
        out += sep;
        out += kv;
        sep = '&';
      }
      p = amp + 1;
    }
  out += sep;
  out += "after=";
  for (const char c : cursor) {
    if (std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '-' || c == '_')
      out += c;
    else
      out += fmt::format("%{:02X}", static_cast<unsigned char>(c));
  }
  return out;
}

ApiReply telemetry_view(Service& service, std::string_view target, const std::map<std::string, std::string>& q) {
  TelemetryQuery query;
  query.to = parse_time(q, "to", service.now());
  query.from = parse_time(q, "from", query.to - 60);
  if (q.count("axes")) {
    const std::string& s = q.at("axes");
    for (std::size_t p = 0; p <= s.size();) {
      const std::size_t c = std::min(s.find(',', p), s.size());
      if (c > p) query.axes.push_back(s.substr(p, c - p));
      p = c + 1;
    }
  }
  if (q.count("interval_s")) {
    std::size_t used = 0;
    const std::string& v = q.at("interval_s");
    try {
      query.interval = std::stod(v, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used == 0 || used != v.size())
      return error(400, "argument", fmt::format("interval_s = '{}' is not a number", v));
  }
  query.limit = static_cast<int>(
      count_param(q, "limit", TelemetryQuery::kMaxRows, 1, static_cast<std::uint64_t>(TelemetryQuery::kMaxRows)));
  if (q.count("after")) query.after = q.at("after");
  ApiReply out;
  service.in_background([&] {
  TelemetryPage page = service.telemetry(query);
  // The next page (RFC 8288, as the JSON's `next`): absent when this page ends the range.
  if (!page.next.empty()) out.link = fmt::format("<{}>; rel=\"next\"", next_target(target, page.next));
  if (q.count("format") && q.at("format") == "csv") {
    out.content_type = "text/csv";
    out.body = telemetry_csv_header();
    for (const json& r : page.rows) out.body += telemetry_csv_row(r);
    return;
  }
  out.body =
      json_text(json{{"rows", std::move(page.rows)}, {"next", page.next.empty() ? json(nullptr) : json(page.next)}}) +
      "\n";
  });
  return out;
}

ApiReply read_view(Service& service, std::string_view path, std::string_view target,
                   const std::map<std::string, std::string>& q) {
  if (path == "/api/v1/status") return reply(200, service.status());
  if (path == "/api/v1/axes") return reply(200, service.axes());
  if (path == "/api/v1/config") return reply(200, service.config());
  if (path == "/api/v1/loop") return loop_view(service);
  if (path == "/api/v1/sky") {
    const json sky = service.sky();
    if (sky.is_null()) return error(404, "not_found", "this positioner is not an XY mount: it has no sky map");
    return reply(200, sky);
  }
  if (path == "/api/v1/position_at") {
    if (!q.count("time"))
      return error(400, "argument", "position_at needs ?time= (ISO 8601 UTC or seconds since 1970)");
    const json r = service.position_at(parse_time(q, "time", 0.0));
    if (r.is_null())
      return error(404, "not_found", fmt::format("the record holds no samples around {}", q.at("time")));
    return reply(200, r);
  }
  if (path == "/api/v1/events") {
    ApiReply out;
    if (q.count("last")) {
      const int n = static_cast<int>(count_param(q, "last", 0, 1, 10000));
      service.in_background([&] { out = reply(200, service.last_events(n)); });
      return out;
    }
    const std::uint64_t since = count_param(q, "since", 0, 0, std::numeric_limits<std::int64_t>::max());
    const int limit = static_cast<int>(count_param(q, "limit", 1000, 1, 10000));
    service.in_background([&] { out = reply(200, service.events(since, limit)); });
    return out;
  }
  if (path.starts_with("/api/v1/commands/")) {
    const std::string id(path.substr(17));
    const json c =
        service.command(count_param({{"id", id}}, "id", 0, 1, std::numeric_limits<std::int64_t>::max()));
    if (c.is_null()) return error(404, "not_found", fmt::format("no command {}", id));
    return reply(200, c);
  }
  if (path == "/api/v1/telemetry") return telemetry_view(service, target, q);
  return error(404, "not_found",
               fmt::format("no such resource {} (see / for the operator's page, /api/v1/status, /api/v1/axes, "
                           "/api/v1/config, /api/v1/sky, /api/v1/events, /api/v1/telemetry, /api/v1/commands, "
                           "/api/v1/stream)",
                           path));
}

}  // namespace

ApiReply route(Service& service, const ApiRequest& req) {
  const std::string_view path = req.target.substr(0, req.target.find('?'));
  try {
    if (!req.reads_open && !req.authorised) return error(401, "token", "a valid bearer token is needed");
    if (req.method == "POST" && path == "/api/v1/commands") {
      if (!req.authorised)
        return error(401, "token",
                     "commands need 'Authorization: Bearer TOKEN' (the token is in the state directory)");
      const json body = json::parse(req.body, nullptr, false);
      if (body.is_discarded()) return error(400, "argument", "the body is not valid JSON");
      int status = 200;
      const json answer = service.submit(body, "http", req.who, status);
      return reply(status, answer);
    }
    if (req.method != "GET" && req.method != "HEAD")
      return error(405, "method", fmt::format("{} {} is not an API call", req.method, path));
    return read_view(service, path, req.target, parse_query(req.target));
  } catch (const StoreError& e) {
    return error(503, "store", e.what());  // the record cannot be read now (docs/service.md, "Record")
  } catch (const Error& e) {
    return error(400, "argument", e.what());
  } catch (const std::exception& e) {
    return error(500, "internal", e.what());
  }
}

}  // namespace dishmotion::service
