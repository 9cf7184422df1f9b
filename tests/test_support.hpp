#pragma once
// Shared helpers of the tests: seeded random poses across the virtual-axis ranges.

#include <cmath>
#include <random>

#include "dishmotion/subreflector/subreflector.hpp"

namespace dishmotion::test {

/// Random cases per seeded test (DISHMOTION_RANDOM_CASES at configure time).
inline constexpr int kRandomCases = DISHMOTION_RANDOM_CASES;

/// Uniform random pose within the free virtual-axis ranges of `s` (the others zero).
inline subreflector::Pose random_pose(const subreflector::Subreflector& s, std::mt19937_64& rng) {
  subreflector::Pose p;
  for (subreflector::Dof d : s.dofs()) {
    const Range& r = s.description().pose_limits[static_cast<int>(d)];
    p[d] = std::uniform_real_distribution<double>(r.lower, r.upper)(rng);
  }
  return p;
}

/// Uniform random readings within the stroke limits of `s`.
inline subreflector::ActuatorVector random_readings(const subreflector::Subreflector& s,
                                                    std::mt19937_64& rng) {
  subreflector::ActuatorVector a(s.axis_count());
  for (int i = 0; i < a.size(); ++i) {
    const Range& r = s.description().actuators[i].stroke;
    a[i] = std::uniform_real_distribution<double>(r.lower, r.upper)(rng);
  }
  return a;
}

/// Angle between two directions given as (azimuth, elevation) [rad], accurate at all separations.
inline double angular_separation(double a1, double e1, double a2, double e2) {
  const double x1 = std::cos(e1) * std::sin(a1), y1 = std::cos(e1) * std::cos(a1), z1 = std::sin(e1);
  const double x2 = std::cos(e2) * std::sin(a2), y2 = std::cos(e2) * std::cos(a2), z2 = std::sin(e2);
  const double cx = y1 * z2 - z1 * y2, cy = z1 * x2 - x1 * z2, cz = x1 * y2 - y1 * x2;
  return std::atan2(std::sqrt(cx * cx + cy * cy + cz * cz), x1 * x2 + y1 * y2 + z1 * z2);
}

}  // namespace dishmotion::test
