#pragma once
/// @file
/// Reading a receivers file (presets/medicina-receivers.toml): Cassegrain feeds with one polynomial per
/// subreflector actuator (`[receiver.polynomials_mm]`, coefficients of El in degrees, ascending, mm), and
/// primary-focus receivers with fixed receiver-axis positions (`[receiver.positions_mm]`).

#include <string>
#include <string_view>
#include <vector>

#include "dishmotion/subreflector/elevation_tracking.hpp"

namespace dishmotion::config {

std::vector<subreflector::ReceiverTrack> parse_receivers(std::string_view toml_text, std::string_view source);
std::vector<subreflector::ReceiverTrack> load_receivers_file(const std::string& path);

}  // namespace dishmotion::config
