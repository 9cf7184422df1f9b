#include "dishmotion/subreflector/arc.hpp"

#include <fmt/format.h>

#include <cmath>

#include "dishmotion/core/error.hpp"
#include "dishmotion/core/units.hpp"
#include "dishmotion/subreflector/pivot.hpp"

namespace dishmotion::subreflector {

Pose arc_z1_alone(double triangle_height, double stroke) {
  const double r = triangle_height;
  if (!std::isfinite(stroke) || std::abs(stroke) > 2.0 * r)
    throw InputError(
        fmt::format("AZ1 stroke {} mm: a chord of the arc of radius r = {} mm must not exceed 2r",
                    units::m_to_mm(stroke), units::m_to_mm(r)));
  const double theta = 2.0 * std::asin(stroke / (2.0 * r));
  // The Z2–Z3 line is y = −f, z = 0 (f = r/3); rotate about its point (0, −f, 0).
  return rotate_about(Pose{0, 0, 0, theta, 0, 0}, Eigen::Vector3d(0.0, -r / 3.0, 0.0));
}

}  // namespace dishmotion::subreflector
