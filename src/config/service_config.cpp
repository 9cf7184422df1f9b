#include "dishmotion/config/service_config.hpp"

#include <arpa/inet.h>

#include "../core/text_file.hpp"
#include "toml_reader.hpp"

namespace dishmotion::config {

using detail::TableReader;

namespace {

constexpr std::string_view kStrings[] = {"preset",    "positioner_file", "subreflector_file", "receivers_file",
                                         "drives_file", "drive_backend", "listen",            "state_dir",
                                         "token_file",  "site",          "rotctld",           "modbus"};
struct NumberKey {
  std::string_view key;
  double lower, upper;
};
constexpr NumberKey kNumbers[] = {{"loop_rate_hz", 10, 1000},         {"telemetry_rate_hz", 0.1, 100},
                                  {"retention_days", 0.001, 3650},    {"elevation_stale_s", 0.1, 3600},
                                  {"following_error_mm", 0.01, 100},  {"time_scale", 1, 1000}};
constexpr std::string_view kBackends[] = {"simulated"};

std::optional<std::string>* string_field(ServiceFile& f, std::string_view k) {
  if (k == "preset") return &f.preset;
  if (k == "positioner_file") return &f.positioner_file;
  if (k == "subreflector_file") return &f.subreflector_file;
  if (k == "receivers_file") return &f.receivers_file;
  if (k == "drives_file") return &f.drives_file;
  if (k == "drive_backend") return &f.drive_backend;
  if (k == "listen") return &f.listen;
  if (k == "state_dir") return &f.state_dir;
  if (k == "token_file") return &f.token_file;
  if (k == "site") return &f.site;
  if (k == "rotctld") return &f.rotctld;
  return &f.modbus;
}
std::optional<double>* number_field(ServiceFile& f, std::string_view k) {
  if (k == "loop_rate_hz") return &f.loop_rate_hz;
  if (k == "telemetry_rate_hz") return &f.telemetry_rate_hz;
  if (k == "retention_days") return &f.retention_days;
  if (k == "elevation_stale_s") return &f.elevation_stale_s;
  if (k == "following_error_mm") return &f.following_error_mm;
  return &f.time_scale;
}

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
  for (std::string_view k : kStrings) {
    expected.push_back(k);
    if (auto v = top.optional_string(k)) {
      *string_field(f, k) = *v;
      f.line[std::string(k)] = line_of(k);
    }
  }
  for (const NumberKey& k : kNumbers) {
    expected.push_back(k.key);
    if (auto v = top.optional_number(k.key)) {
      if (!(*v >= k.lower && *v <= k.upper))
        top.fail(line_of(k.key), fmt::format("{} = {} is outside [{}, {}]", k.key, *v, k.lower, k.upper));
      *number_field(f, k.key) = *v;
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
  if (f.drive_backend) {
    bool known = false;
    for (std::string_view b : kBackends) known = known || *f.drive_backend == b;
    if (!known)
      top.fail(line_of("drive_backend"),
               fmt::format("drive_backend = '{}': this build has the simulated drives only", *f.drive_backend));
  }
  if (f.preset && *f.preset != "medicina" && *f.preset != "rpa")
    top.fail(line_of("preset"), fmt::format("preset = '{}': the presets are medicina and rpa", *f.preset));
  top.finish(expected);
  return f;
}

ServiceFile load_service_config_file(const std::string& path) {
  return parse_service_config(dishmotion::detail::read_text_file(path, "service configuration"), path);
}

}  // namespace dishmotion::config
