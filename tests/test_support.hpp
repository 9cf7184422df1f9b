#pragma once
// Shared helpers of the tests: seeded random poses across the virtual-axis ranges.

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

}  // namespace dishmotion::test
