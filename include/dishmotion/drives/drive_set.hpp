#pragma once
/// @file
/// A set of actuators with their drivetrains and motion cycles: what a drives configuration describes
/// (presets/medicina-drives.toml; read by config/drives_config.hpp). A domain type: the parsers build it, the
/// operations use it.

#include <string>
#include <string_view>
#include <vector>

#include "dishmotion/drives/checks.hpp"

namespace dishmotion::drives {

/// One actuator of the set, with the motion cycle it is sized for.
struct DriveActuator {
  Actuator actuator;
  MotionCycle cycle;
  std::string description;
};

struct DriveSet {
  std::string name;
  std::string source;  ///< where the numbers come from (a citation, not a file)
  std::vector<DriveActuator> actuators;

  /// The actuator named `name`; InputError naming the actuators the set has when there is none.
  const DriveActuator& find(std::string_view actuator_name) const;
  /// The same, nullptr when there is none.
  const DriveActuator* find_if_any(std::string_view actuator_name) const;
  /// The actuators' names, comma-separated ("none" when empty), for messages.
  std::string names() const;
};

}  // namespace dishmotion::drives
