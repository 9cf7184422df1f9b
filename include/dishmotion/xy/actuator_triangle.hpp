#pragma once
/// @file
/// One actuator axis of a jack-screw mechanism (spec xy-mount.md §1; D. Bock 2000, eqs. 1-2): a triangle in a
/// vertical plane with side a fixed to the ground, side b fixed to the moving part, and side c of variable
/// length opposite the angle angle + C (C: that angle when the axis angle is zero). The actuator is one leg
/// of a right triangle whose hypotenuse is c and whose other, fixed, leg is m:
///
///     c² = a² + b² − 2·a·b·cos(angle + C),    x = √(c² − m²),    dx/d(angle) = a·b·sin(angle + C)/x.
///
/// The inverse is unique while angle + C stays in [θ_min, π], θ_min ≥ 0 being where c = m (0 when |a − b| >
/// m). The same concept describes any linear-actuator axis (an XY mount's two axes, a jack-screw elevation
/// drive).

#include <cmath>
#include <string>

#include "dishmotion/core/range.hpp"

namespace dishmotion::xy {

/// The triangle's dimensions: lengths in [m], C in [rad].
struct TriangleParameters {
  double a = 0.0;  ///< side fixed to the ground [m]
  double b = 0.0;  ///< side fixed to the moving part [m]
  double C = 0.0;  ///< angle opposite c when the axis angle is zero [rad]
  double m = 0.0;  ///< fixed leg of the right triangle with hypotenuse c [m]
};

class ActuatorTriangle {
 public:
  /// Throws InputError unless a, b > 0, m ≥ 0, C finite, and some angle gives a real actuator length.
  /// `name` is used in messages ("x", "y").
  ActuatorTriangle(const TriangleParameters& p, std::string name);

  const TriangleParameters& parameters() const { return p_; }
  const std::string& name() const { return name_; }

  /// Axis angles for which the length is defined and the inverse unique [rad].
  const Range& angle_range() const { return angle_range_; }
  /// Actuator lengths over angle_range() [m].
  const Range& length_range() const { return length_range_; }

  /// Actuator length x [m] at axis angle [rad]. Throws LimitError outside angle_range().
  double length(double angle) const;
  /// Axis angle [rad] at actuator length x [m]. Throws LimitError outside length_range().
  double angle(double length) const;
  /// dx/d(angle) [m/rad]. Throws LimitError outside angle_range().
  double rate(double angle) const;

  /// The unchecked kernel: x and dx/d(angle) from cos(angle) and sin(angle), with no trigonometric call.
  /// Returns false (and leaves the outputs alone) outside angle_range().
  bool length_and_rate(double cos_angle, double sin_angle, double& x, double& dx_dangle) const {
    const double cos_t = cos_angle * cos_C_ - sin_angle * sin_C_;  // cos(angle + C)
    const double sin_t = sin_angle * cos_C_ + cos_angle * sin_C_;  // sin(angle + C)
    const double x2 = sum_sq_ - two_ab_ * cos_t;
    if (!(x2 > 0.0) || sin_t < 0.0) return false;  // no real length, or angle + C outside [θ_min, π]
    x = std::sqrt(x2);
    dx_dangle = 0.5 * two_ab_ * sin_t / x;
    return true;
  }

 private:
  TriangleParameters p_;
  std::string name_;
  double cos_C_, sin_C_, sum_sq_ /* a² + b² − m² */, two_ab_;
  Range angle_range_, length_range_;
};

}  // namespace dishmotion::xy
