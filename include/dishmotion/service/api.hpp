#pragma once
/// @file
/// The service's HTTP API as a plain function of the request (docs/service.md "Commands", "Queries",
/// "Errors"): the router, the query strings, and the one shape of every error. The daemon's sockets (Beast)
/// call it for each request; tests and the fuzzer call it directly.
///
/// Every error response is `{"code": CODE, "reason": TEXT}` (a command's refusal adds `"answer": "rejected"`
/// and, once recorded, its `"id"`): CODE is a refusal code (service/commands.hpp: `argument` for a malformed
/// request) or one of the HTTP API's own: `token` (401), `origin` (403), `not_found` (404), `method` (405),
/// `too_large` (413), `bad_request` (a request HTTP cannot parse), `internal` (500).
#include <cstdint>
#include <map>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

namespace dishmotion::service {

class Service;

/// The body of every error response.
nlohmann::json error_json(std::string_view code, std::string_view reason);

struct ApiRequest {
  std::string_view method;  ///< "GET", "HEAD", "POST", …
  std::string_view target;  ///< path and query: "/api/v1/events?since=3"
  std::string_view body;
  bool authorised = false;  ///< the request carried the service's token
  bool reads_open = true;   ///< reads need no token (loopback, without --require-token)
  std::string who;          ///< the client's address (recorded with its commands)
};

struct ApiReply {
  int status = 200;
  std::string content_type = "application/json";
  std::string body;
  std::string link;  ///< a `Link` header's value (the next page of a telemetry read), empty for none
};

/// One API request (paths under /api/v1/; the page's files and the stream are the daemon's).
ApiReply route(Service& service, const ApiRequest& request);

/// The query string of `target` decoded (%XY, '+'), each key once (the last wins).
std::map<std::string, std::string> parse_query(std::string_view target);
/// A whole-number query parameter `name` within [lo, hi] (`fallback` when absent). InputError naming the
/// parameter, its value and the range: never a bare "stoi", never clamped.
std::uint64_t count_param(const std::map<std::string, std::string>& q, const char* name, std::uint64_t fallback,
                          std::uint64_t lo, std::uint64_t hi);

}  // namespace dishmotion::service
