#pragma once
/// @file
/// The configurations that are built into the library (from presets/), so that the tool works from any
/// folder.

#include <string_view>
#include <vector>

#include "dishmotion/operations/positioner.hpp"
#include "dishmotion/sky/observer.hpp"
#include "dishmotion/subreflector/elevation_tracking.hpp"
#include "dishmotion/subreflector/subreflector.hpp"
#include "dishmotion/xy/xy_mount.hpp"

namespace dishmotion::presets {

/// Text of presets/medicina-subreflector.toml.
std::string_view medicina_subreflector_toml();
/// Text of presets/examples/hexapod.toml.
std::string_view hexapod_example_toml();

/// Text of presets/rpa-xy-mount.toml and presets/sites.toml.
std::string_view rpa_xy_mount_toml();
std::string_view sites_toml();

/// Text of presets/medicina-drives.toml and presets/motor-catalog.toml (both illustrative).
std::string_view medicina_drives_toml();
std::string_view motor_catalog_toml();

/// Text of presets/medicina-receivers.toml (measured laser-tracker polynomials, source named in the file).
std::string_view medicina_receivers_toml();
/// The Medicina receivers, parsed from the built-in preset.
std::vector<subreflector::ReceiverTrack> medicina_receivers();

/// Text of presets/medicina-positioner.toml (axes, timing, focus-change rules).
std::string_view medicina_positioner_toml();
/// The Medicina positioner: that file with the subreflector, receivers and drives presets.
operations::Positioner medicina_positioner();

/// The RPA XY mount, parsed from the built-in preset.
xy::XyMount rpa_xy_mount();
/// A built-in site by name ("hcro", "medicina"); throws InputError naming the known ones.
sky::Site site(std::string_view name);

/// The Medicina 32 m subreflector, parsed from the built-in preset.
subreflector::Subreflector medicina_subreflector();
/// The example hexapod, parsed from the built-in preset.
subreflector::Subreflector hexapod_example();

}  // namespace dishmotion::presets
