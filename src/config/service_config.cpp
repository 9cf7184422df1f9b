#include "dishmotion/config/service_config.hpp"

#include <algorithm>
#include <cctype>
#include <arpa/inet.h>

#include <cmath>

#include "../core/text_file.hpp"
#include "toml_reader.hpp"

namespace dishmotion::config {

using detail::TableReader;

namespace {

// Each key beside the field it fills (one list: a key cannot be read into another's field).
struct StringKey {
  std::string_view key;
  std::optional<std::string> ServiceFile::*field;
};
constexpr StringKey kStrings[] = {{"preset", &ServiceFile::preset},
                                  {"positioner_file", &ServiceFile::positioner_file},
                                  {"subreflector_file", &ServiceFile::subreflector_file},
                                  {"receivers_file", &ServiceFile::receivers_file},
                                  {"drives_file", &ServiceFile::drives_file},
                                  {"drives", &ServiceFile::drives},
                                  {"hal_component", &ServiceFile::hal_component},
                                  {"listen", &ServiceFile::listen},
                                  {"state_dir", &ServiceFile::state_dir},
                                  {"token_file", &ServiceFile::token_file},
                                  {"site", &ServiceFile::site},
                                  {"rotctld", &ServiceFile::rotctld},
                                  {"modbus", &ServiceFile::modbus}};
struct NumberKey {
  std::string_view key;
  std::optional<double> ServiceFile::*field;
  double lower, upper;  // in the key's unit
};
constexpr NumberKey kNumbers[] = {{"loop_rate_hz", &ServiceFile::loop_rate_hz, 10, 1000},
                                  {"telemetry_rate_hz", &ServiceFile::telemetry_rate_hz, 0.1, 100},
                                  {"retention_days", &ServiceFile::retention_days, 0.001, 3650},
                                  {"elevation_stale_s", &ServiceFile::elevation_stale_s, 0.1, 3600},
                                  {"following_error_mm", &ServiceFile::following_error_mm, 0.01, 100},
                                  {"time_scale", &ServiceFile::time_scale, 1, 1000},
                                  {"hal_heartbeat_periods", &ServiceFile::hal_heartbeat_periods, 0, 10000}};
constexpr std::string_view kBackends[] = {"simulated", "hal"};

bool ip_address(const std::string& a) {
  unsigned char buf[16];
  return inet_pton(AF_INET, a.c_str(), buf) == 1 || inet_pton(AF_INET6, a.c_str(), buf) == 1;
}

}  // namespace

ServiceFile parse_service_config(std::string_view text, std::string_view source) {
  const std::string src(source);
  const toml::table root = detail::parse_or_throw(text, source);
  TableReader top(root, "", src);
  ServiceFile f;
  f.source = src;
  std::vector<std::string_view> expected;
  auto line_of = [&](std::string_view k) {
    const toml::node* n = root.get(k);
    return n ? detail::line_of(*n) : 0;
  };
  for (const StringKey& k : kStrings) {
    expected.push_back(k.key);
    if (auto v = top.optional_string(k.key)) {
      f.*k.field = *v;
      f.line[std::string(k.key)] = line_of(k.key);
    }
  }
  for (const NumberKey& k : kNumbers) {
    expected.push_back(k.key);
    if (auto v = top.optional_number(k.key)) {
      if (!(*v >= k.lower && *v <= k.upper))
        top.fail(line_of(k.key), fmt::format("{} = {} is outside [{}, {}]", k.key, *v, k.lower, k.upper));
      f.*k.field = *v;
      f.line[std::string(k.key)] = line_of(k.key);
    }
  }
  expected.push_back("require_token");
  if (auto v = top.optional_bool("require_token")) {
    f.require_token = *v;
    f.line["require_token"] = line_of("require_token");
  }
  expected.push_back("allowed_clients");
  if (top.has("allowed_clients")) {
    const int line = line_of("allowed_clients");
    f.allowed_clients = top.strings("allowed_clients");
    f.line["allowed_clients"] = line;
    for (const std::string& a : *f.allowed_clients)
      if (!ip_address(a))
        top.fail(line, fmt::format("allowed client '{}' is not an IP address (IPv4 or IPv6)", a));
  }
  expected.push_back("host_names");
  if (top.has("host_names")) {
    const int line = line_of("host_names");
    f.host_names = top.strings("host_names");
    f.line["host_names"] = line;
    for (const std::string& n : *f.host_names) {
      const bool name = !n.empty() && n.size() <= 253 &&
                        std::all_of(n.begin(), n.end(), [](char ch) {
                          return std::isalnum(static_cast<unsigned char>(ch)) || ch == '-' || ch == '.';
                        });
      if (!name) top.fail(line, fmt::format("host name '{}' is not a DNS name (letters, digits, '-', '.')", n));
    }
  }
  if (f.drives) {
    bool known = false;
    for (std::string_view b : kBackends) known = known || *f.drives == b;
    if (!known)
      top.fail(line_of("drives"), fmt::format("drives = '{}': the drives are simulated or hal", *f.drives));
  }
  if (f.hal_heartbeat_periods && *f.hal_heartbeat_periods != std::floor(*f.hal_heartbeat_periods))
    top.fail(line_of("hal_heartbeat_periods"),
             fmt::format("hal_heartbeat_periods = {} must be a whole number", *f.hal_heartbeat_periods));
  if (f.preset && *f.preset != "medicina" && *f.preset != "rpa")
    top.fail(line_of("preset"), fmt::format("preset = '{}': the presets are medicina and rpa", *f.preset));
  top.finish(expected);
  return f;
}

ServiceFile load_service_config_file(const std::string& path) {
  return parse_service_config(dishmotion::detail::read_text_file(path, "service configuration"), path);
}

}  // namespace dishmotion::config
