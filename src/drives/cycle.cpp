#include "dishmotion/drives/cycle.hpp"

#include <fmt/format.h>

#include <cmath>

#include "dishmotion/core/error.hpp"
#include "dishmotion/core/range.hpp"

namespace dishmotion::drives {

std::string_view duty_name(DutyType d) {
  return d == DutyType::kS1 ? "S1" : d == DutyType::kS2 ? "S2" : "S5";
}

MoveTiming timing(const MotionCycle& c) {
  for (double v : {c.stroke, c.speed, c.acceleration, c.dwell}) require_finite("motion cycle", v);
  if (!(c.stroke > 0 && c.speed > 0 && c.acceleration > 0) || c.dwell < 0)
    throw InputError(
        fmt::format("motion cycle: stroke {} m, speed {} m/s, acceleration {} m/s² must be > 0 and "
                    "dwell {} s >= 0",
                    c.stroke, c.speed, c.acceleration, c.dwell));
  MoveTiming t;
  if (c.stroke < c.speed * c.speed / c.acceleration) {  // never reaches the speed: triangular
    t.triangular = true;
    t.peak_speed = std::sqrt(c.stroke * c.acceleration);
    t.accel_time = t.peak_speed / c.acceleration;
    t.run_time = 0.0;
  } else {
    t.peak_speed = c.speed;
    t.accel_time = c.speed / c.acceleration;
    t.run_time = (c.stroke - c.speed * t.accel_time) / c.speed;
  }
  t.move_time = 2.0 * t.accel_time + t.run_time;
  t.cycle_time = (c.duty == DutyType::kS5 ? 2.0 : 1.0) * (t.move_time + c.dwell);
  return t;
}

}  // namespace dishmotion::drives
