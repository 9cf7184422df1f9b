#include "dishmotion/drives/cycle.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "dishmotion/core/error.hpp"
#include "dishmotion/core/range.hpp"

namespace dishmotion::drives {

std::string_view duty_name(DutyType d) {
  return d == DutyType::kS1 ? "S1" : d == DutyType::kS2 ? "S2" : "S5";
}

motion::ScalarProfile trapezoid(const MotionCycle& c) {
  return motion::ScalarProfile(
      c.stroke, motion::Limits{c.speed, c.acceleration, std::numeric_limits<double>::infinity()});
}

MoveTiming timing(const MotionCycle& c) {
  for (double v : {c.stroke, c.speed, c.acceleration, c.dwell}) require_finite("motion cycle", v);
  if (!(c.stroke > 0 && c.speed > 0 && c.acceleration > 0) || c.dwell < 0)
    throw InputError(
        fmt::format("motion cycle: stroke {} m, speed {} m/s, acceleration {} m/s² must be > 0 and "
                    "dwell {} s >= 0",
                    c.stroke, c.speed, c.acceleration, c.dwell));
  // The move is the motion layer's time-optimal trapezoid (no jerk limit), the one the positioner runs.
  const motion::ScalarProfile move = trapezoid(c);
  MoveTiming t;
  t.peak_speed = move.peak_velocity();
  t.triangular = t.peak_speed < c.speed;
  t.accel_time = t.peak_speed / c.acceleration;
  t.move_time = move.duration();
  t.run_time = std::max(0.0, t.move_time - 2.0 * t.accel_time);
  t.cycle_time = (c.duty == DutyType::kS5 ? 2.0 : 1.0) * (t.move_time + c.dwell);
  return t;
}

}  // namespace dishmotion::drives
