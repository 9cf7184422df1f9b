#pragma once
/// @file
/// Reading a positioner configuration (presets/medicina-positioner.toml): the axes with their strokes,
/// speeds, accelerations and drives, the timing of the controllers, and the focus-change rules. Strict, with
/// the line of any error, as for the other configurations. Format: docs/operations.md.

#include <string>
#include <string_view>

#include "dishmotion/operations/positioner.hpp"

namespace dishmotion::config {

operations::PositionerDescription parse_positioner(std::string_view toml_text, std::string_view source);
operations::PositionerDescription load_positioner_file(const std::string& path);

}  // namespace dishmotion::config
