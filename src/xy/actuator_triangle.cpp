#include "dishmotion/xy/actuator_triangle.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "dishmotion/core/error.hpp"
#include "dishmotion/core/units.hpp"

namespace dishmotion::xy {

ActuatorTriangle::ActuatorTriangle(const TriangleParameters& p, std::string name)
    : p_(p), name_(std::move(name)) {
  if (!(std::isfinite(p.a) && p.a > 0 && std::isfinite(p.b) && p.b > 0 && std::isfinite(p.m) && p.m >= 0 &&
        std::isfinite(p.C)))
    throw InputError(
        fmt::format("actuator triangle '{}': needs a > 0, b > 0, m >= 0 and a finite C "
                    "(a = {} m, b = {} m, C = {} rad, m = {} m)",
                    name_, p.a, p.b, p.C, p.m));
  cos_C_ = std::cos(p.C);
  sin_C_ = std::sin(p.C);
  sum_sq_ = p.a * p.a + p.b * p.b - p.m * p.m;
  two_ab_ = 2.0 * p.a * p.b;
  // θ = angle + C ∈ [θ_min, π]; c = m at cos θ_min = (a² + b² − m²)/(2ab).
  const double cos_min = sum_sq_ / two_ab_;
  if (cos_min <= -1.0)
    throw InputError(
        fmt::format("actuator triangle '{}': m = {} m exceeds a + b: no real actuator length", name_, p.m));
  const double theta_min = cos_min >= 1.0 ? 0.0 : std::acos(cos_min);
  angle_range_ = Range{theta_min - p.C, units::kPi - p.C};
  length_range_ =
      Range{std::sqrt(std::max(0.0, sum_sq_ - two_ab_ * std::cos(theta_min))), std::sqrt(sum_sq_ + two_ab_)};
}

double ActuatorTriangle::length(double angle) const {
  require_within(fmt::format("{} axis angle", name_), angle, angle_range_, units::Quantity::kAngle,
                 "triangle's range");
  return std::sqrt(std::max(0.0, sum_sq_ - two_ab_ * std::cos(angle + p_.C)));
}

double ActuatorTriangle::angle(double length) const {
  require_within(fmt::format("{} actuator length", name_), length, length_range_,
                 units::Quantity::kLengthInch, "triangle's range");
  const double cos_t = std::clamp((sum_sq_ - length * length) / two_ab_, -1.0, 1.0);  // rounding only
  return std::acos(cos_t) - p_.C;
}

double ActuatorTriangle::rate(double angle) const {
  const double x = length(angle);
  return 0.5 * two_ab_ * std::sin(angle + p_.C) / x;
}

}  // namespace dishmotion::xy
