#pragma once
/// @file
/// The configurations that are built into the library (from presets/), so that the tool works from any
/// folder.

#include <string_view>

#include "dishmotion/subreflector/subreflector.hpp"

namespace dishmotion::presets {

/// Text of presets/medicina-subreflector.toml.
std::string_view medicina_subreflector_toml();
/// Text of presets/examples/hexapod.toml.
std::string_view hexapod_example_toml();

/// The Medicina 32 m subreflector, parsed from the built-in preset.
subreflector::Subreflector medicina_subreflector();
/// The example hexapod, parsed from the built-in preset.
subreflector::Subreflector hexapod_example();

}  // namespace dishmotion::presets
