#include "dishmotion/drives/drive_set.hpp"

#include <fmt/format.h>

#include "dishmotion/core/error.hpp"

namespace dishmotion::drives {

const DriveActuator* DriveSet::find_if_any(std::string_view actuator_name) const {
  for (const DriveActuator& a : actuators)
    if (a.actuator.name == actuator_name) return &a;
  return nullptr;
}

std::string DriveSet::names() const {
  std::string out;
  for (const DriveActuator& a : actuators) out += (out.empty() ? "" : ", ") + a.actuator.name;
  return out.empty() ? "none" : out;
}

const DriveActuator& DriveSet::find(std::string_view actuator_name) const {
  if (const DriveActuator* a = find_if_any(actuator_name)) return *a;
  throw InputError(
      fmt::format("no actuator '{}' in the drives '{}' (it has {})", actuator_name, name, names()));
}

}  // namespace dishmotion::drives
