#pragma once
/// @file
/// Reading an XY mount configuration (TOML; `_in`, `_deg`, `_rad`, `_in_s` keys) and the sites file,
/// strictly, as for the subreflector (errors "<source>:<line>: …"). Formats: presets/rpa-xy-mount.toml,
/// presets/sites.toml.

#include <string>
#include <string_view>
#include <vector>

#include "dishmotion/sky/observer.hpp"
#include "dishmotion/xy/xy_mount.hpp"

namespace dishmotion::config {

xy::XyMountDescription parse_xy_mount(std::string_view toml_text, std::string_view source);
xy::XyMountDescription load_xy_mount_file(const std::string& path);

std::vector<sky::Site> parse_sites(std::string_view toml_text, std::string_view source);

}  // namespace dishmotion::config
