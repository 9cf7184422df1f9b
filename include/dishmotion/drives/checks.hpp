#pragma once
/// @file
/// The ten checks of the report (§2.3; spec drives.md §3) for one actuator and one motion cycle at one
/// ambient temperature: each a value, a limit, a margin and a pass/fail.
///
/// Conventions. Torques at the motor shaft. The load is taken in both directions of travel and at the worst
/// elevation; "resisting" means the load opposes the motion, "assisting" that it drives it (an overhauling
/// load), in which case the reverse efficiencies apply and a self-locking reducer leaves the motor to drive
/// (its torque is then at least zero). The oil is at the ambient temperature. margin = (limit − value)/limit
/// for checks of the form value ≤ limit (for the temperature, (limit − value)/(limit − ambient): the share of
/// the allowed rise left); pass = margin ≥ 0.

#include <array>
#include <string>
#include <string_view>
#include <vector>

#include "dishmotion/core/units.hpp"
#include "dishmotion/drives/cycle.hpp"
#include "dishmotion/drives/drivetrain.hpp"

namespace dishmotion::drives {

/// One check. Names and units are static strings (no allocation per check).
struct Check {
  std::string_view name;  ///< e.g. "rms_torque"
  double value = 0.0;
  double limit = 0.0;
  std::string_view unit;  ///< of value and limit, SI: "N·m", "A", "m", "V", "K", "rad/s", "1"
  double margin = 0.0;
  bool pass = false;
  std::string_view compares;  ///< what against what, in words
};

/// Per segment of the cycle: the motor torque and speed.
struct Segment {
  std::string_view name;  ///< "accelerate against the load", …, "rest" (static strings)
  double duration = 0.0;  ///< [s]
  double torque = 0.0;    ///< [N·m], largest magnitude over the segment
  double speed = 0.0;     ///< motor speed at its end, or the constant one [rad/s]
};

struct ActuatorReport {
  std::string actuator;
  std::string motor;
  DutyType duty = DutyType::kS5;
  double ambient = units::kStandardAmbient;  ///< [K]
  std::array<Check, 10> checks;              ///< in the report's order
  std::vector<Segment> segments;
  double rms_torque = 0.0;             ///< [N·m]
  double max_temperature = 0.0;        ///< [K]
  double overload_time = 0.0;          ///< allowed from cold at the rms/continuous ratio [s] (∞ when ≤ 1)
  double linear_resolution = 0.0;      ///< [m] per encoder count
  double move_time = 0.0;              ///< [s]
  double cycle_time = 0.0;             ///< [s]
  double load_torque_resisting = 0.0;  ///< check 1, load opposing the motion [N·m]
  double load_torque_assisting =
      0.0;                      ///< check 1, load driving the motion (≥ 0 with a self-locking gear) [N·m]
  double supply_voltage = 0.0;  ///< check 9: K_e·ω + R·I at peak speed and current [V]
  double bus_voltage = 0.0;     ///< [V]
  double braking_distance = 0.0;   ///< check 9: from the pre-limit switch [m]
  double peak_power = 0.0;         ///< check 8: largest T·ω [W]
  double reflected_inertia = 0.0;  ///< check 6: load inertia at the motor shaft [kg·m²]
  bool pass = false;               ///< all ten
  std::string_view first_failure;  ///< name of the first failing check, empty when all pass
};

/// Runs the ten checks. Throws InputError for an invalid actuator or cycle.
ActuatorReport verify(const Actuator& a, const MotionCycle& c, double ambient);

/// The same with the motor replaced (selection), without re-validating the rest.
ActuatorReport verify_with_motor(const Actuator& a, const Motor& m, const MotionCycle& c, double ambient);

}  // namespace dishmotion::drives
