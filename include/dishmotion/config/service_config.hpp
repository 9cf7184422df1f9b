#pragma once
/// @file
/// Reading the positioner service's configuration file (TOML; docs/service.md "Configuration"), strictly,
/// as the library's other configurations: every key known, every value checked against its range, errors
/// "<file>:<line>: …". Units are in the keys (`following_error_mm`, `loop_rate_hz`); the reader keeps them,
/// the service converts to SI where it takes them. A key absent from the file is absent here (nullopt), so
/// that a command line's flags and the service's defaults fill what the file does not say.

#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace dishmotion::config {

struct ServiceFile {
  std::optional<std::string> preset;  ///< "medicina" or "rpa"
  std::optional<std::string> positioner_file, subreflector_file, receivers_file, drives_file;
  std::optional<std::string> drives;         ///< the drives' back-end: "simulated" or "hal"
  std::optional<std::string> hal_component;  ///< the HAL component's name (drives = "hal")
  std::optional<double> hal_heartbeat_periods;  ///< [0, 10000]: HAL's heartbeat unchanged so long: link_loss
  std::optional<double> loop_rate_hz;        ///< [10, 1000]
  std::optional<double> telemetry_rate_hz;   ///< [0.1, 100]
  std::optional<std::string> listen, state_dir, token_file;
  std::optional<double> retention_days;      ///< [0.001, 3650]
  std::optional<double> elevation_stale_s;   ///< [0.1, 3600]
  std::optional<double> following_error_mm;  ///< [0.01, 100]
  std::optional<double> time_scale;          ///< [1, 1000]
  std::optional<std::string> site;           ///< a preset site's name (checked by the caller: presets)
  std::optional<std::string> rotctld, modbus;  ///< the protocol fronts' ADDRESS:PORT
  std::optional<std::vector<std::string>> allowed_clients;  ///< IP addresses (v4 or v6)
  std::optional<std::vector<std::string>> host_names;  ///< the names the API is reached by (the Host header)
  std::optional<bool> require_token;
  std::string source;              ///< the file's name, for the caller's own errors
  std::map<std::string, int> line;  ///< the line of each key read (for the caller's own errors)
};

ServiceFile parse_service_config(std::string_view toml_text, std::string_view source);
ServiceFile load_service_config_file(const std::string& path);

}  // namespace dishmotion::config
