#pragma once
/// @file
/// The time history of one actuator over its motion cycle (for plots and for the operations layer): motor
/// torque, speed and current through one cycle, and the winding temperature over many cycles from the
/// first-order thermal model (report paragraph 10).

#include <vector>

#include "dishmotion/drives/checks.hpp"

namespace dishmotion::drives {

struct CycleSample {
  double time = 0.0;         ///< [s]
  double position = 0.0;     ///< stroke from the start [m]
  double motor_speed = 0.0;  ///< [rad/s], signed
  double torque = 0.0;       ///< [N·m], signed (positive drives a positive stroke)
  double current = 0.0;      ///< [A]
};

struct ThermalSample {
  double time = 0.0;         ///< [s]
  double temperature = 0.0;  ///< winding [K]
};

struct CycleProfile {
  std::vector<CycleSample> cycle;      ///< one cycle (S5: out and back), every `step`
  std::vector<ThermalSample> thermal;  ///< from cold (ambient) over `thermal_duration`, once per cycle
};

/// Throws InputError for an invalid actuator or cycle, or step ≤ 0. The load is taken resisting the way out
/// (and assisting the way back), at its worst elevation, as in the checks.
CycleProfile cycle_profile(const Actuator& a, const MotionCycle& c, double ambient, double step,
                           double thermal_duration);

}  // namespace dishmotion::drives
