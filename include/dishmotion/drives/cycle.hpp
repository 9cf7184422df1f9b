#pragma once
/// @file
/// A motion cycle of one actuator and its duty type (IEC 60034-1; spec drives.md §2): a rest-to-rest move of
/// `stroke` at up to `speed` with `acceleration` (trapezoidal, triangular when short), then `dwell` at rest.
/// S1: continuous running; S2: one move, then rest long enough to cool; S5: the cycle repeated (move out,
/// dwell, move back, dwell), shorter than the thermal time constant.

#include <array>
#include <string_view>

#include "dishmotion/motion/profile.hpp"

namespace dishmotion::drives {

enum class DutyType { kS1, kS2, kS5 };
std::string_view duty_name(DutyType d);  ///< "S1", "S2", "S5"

struct MotionCycle {
  DutyType duty = DutyType::kS5;
  double stroke = 0.0;        ///< [m], > 0
  double speed = 0.0;         ///< the commanded maximum [m/s], > 0
  double acceleration = 0.0;  ///< [m/s²], > 0
  double dwell = 0.0;         ///< at rest after each move [s], ≥ 0
};

/// The move's timing (the same for the way out and back).
struct MoveTiming {
  double accel_time = 0.0;  ///< [s]
  double run_time = 0.0;    ///< at constant speed [s]
  double peak_speed = 0.0;  ///< reached [m/s] (below `speed` when triangular)
  double move_time = 0.0;   ///< accelerate + run + decelerate [s]
  double cycle_time = 0.0;  ///< S5: 2·(move + dwell); S2, S1: move + dwell [s]
  bool triangular = false;
};

/// Throws InputError unless stroke, speed, acceleration > 0 and dwell ≥ 0, all finite.
MoveTiming timing(const MotionCycle& c);
/// The move itself: motion::ScalarProfile's trapezoid over the stroke within speed and acceleration (no
/// validation of the dwell: call timing() for that).
motion::ScalarProfile trapezoid(const MotionCycle& c);

}  // namespace dishmotion::drives
