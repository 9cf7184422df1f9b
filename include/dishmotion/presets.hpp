#pragma once
/// @file
/// The configurations that are built into the library (from presets/), so that the tool works from any
/// folder.

#include <string>
#include <string_view>
#include <vector>

#include "dishmotion/drives/drive_set.hpp"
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
/// The Medicina drives and the motor catalogue, parsed from the built-in presets.
drives::DriveSet medicina_drives();
std::vector<drives::Motor> motor_catalog();

/// Text of presets/medicina-receivers.toml (measured laser-tracker polynomials, source named in the file).
std::string_view medicina_receivers_toml();
/// The Medicina receivers, parsed from the built-in preset.
std::vector<subreflector::ReceiverTrack> medicina_receivers();

/// Text of presets/medicina-positioner.toml (axes, timing, focus-change rules).
std::string_view medicina_positioner_toml();
/// The Medicina positioner: that file with the subreflector, receivers and drives presets.
operations::Positioner medicina_positioner();

/// The files a positioner is built from; an empty path takes the built-in Medicina preset for that part.
struct PositionerFiles {
  std::string positioner;    ///< axes, timing, focus-change rules (docs/operations.md)
  std::string subreflector;  ///< mechanism and limits (docs/configuration.md)
  std::string receivers;     ///< receivers and their polynomials (docs/elevation-tracking.md)
  std::string drives;        ///< drivetrains (docs/drives.md)
};
/// The one way a front builds a positioner: each part from its file or the preset, then checked together
/// (ConfigError naming the positioner file and line when the parts disagree).
operations::Positioner positioner(const PositionerFiles& files);

/// The drives from a file, or the built-in Medicina drives for an empty path; likewise the motor catalogue.
drives::DriveSet drives_or_preset(const std::string& path);
std::vector<drives::Motor> motor_catalog_or_preset(const std::string& path);

/// Text of presets/rpa-positioner.toml and presets/rpa-drives.toml (both illustrative beyond the memo).
std::string_view rpa_positioner_toml();
std::string_view rpa_drives_toml();
/// The RPA XY mount as the service moves it: those files with presets/rpa-xy-mount.toml.
operations::Positioner rpa_positioner();

/// The RPA XY mount, parsed from the built-in preset.
xy::XyMount rpa_xy_mount();
/// A built-in site by name ("hcro", "medicina"); throws InputError naming the known ones.
sky::Site site(std::string_view name);

/// The Medicina 32 m subreflector, parsed from the built-in preset.
subreflector::Subreflector medicina_subreflector();
/// The example hexapod, parsed from the built-in preset.
subreflector::Subreflector hexapod_example();

}  // namespace dishmotion::presets
