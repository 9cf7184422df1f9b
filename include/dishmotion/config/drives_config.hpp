#pragma once
/// @file
/// Reading drive configurations (TOML, unit-named keys), strictly, as for the other configurations: the
/// actuators with their motion cycles (presets/medicina-drives.toml) and motor catalogues
/// (presets/motor-catalog.toml). Format: docs/drives.md.

#include <string>
#include <string_view>
#include <vector>

#include "dishmotion/drives/drive_set.hpp"

namespace dishmotion::config {

drives::DriveSet parse_drives(std::string_view toml_text, std::string_view source);
drives::DriveSet load_drives_file(const std::string& path);

std::vector<drives::Motor> parse_motor_catalog(std::string_view toml_text, std::string_view source);
std::vector<drives::Motor> load_motor_catalog_file(const std::string& path);

}  // namespace dishmotion::config
