#include "dishmotion/subreflector/linear_model.hpp"

#include <fmt/format.h>

#include <cmath>

#include "dishmotion/core/error.hpp"
#include "dishmotion/core/units.hpp"

namespace dishmotion::subreflector {

LinearModel::LinearModel(const LinearModelParameters& p)
    : r_(p.triangle_height), l_(2.0 * p.triangle_height / std::sqrt(3.0)), delta_(p.y_inclination) {
  if (!(std::isfinite(r_) && r_ > 0.0))
    throw InputError(fmt::format("triangle height r = {} mm: must be a positive number", units::m_to_mm(r_)));
  if (!(std::isfinite(delta_) && std::abs(delta_) < units::kPi / 2))
    throw InputError(
        fmt::format("AY inclination δ = {} deg: must lie in (-90, 90) deg", units::rad_to_deg(delta_)));
  const double f = r_ / 3.0, c = std::cos(delta_), s = std::sin(delta_), t = std::tan(delta_);
  // §3.2, columns ΔAX, ΔAY, ΔAZ1, ΔAZ2, ΔAZ3; rows x, y, z, θx, θy.
  direct_ << 1, 0, 0, 0, 0,                                     //
      0, c, 0, 0, 0,                                            //
      0, -s, f / r_, (r_ - f) / (2 * r_), (r_ - f) / (2 * r_),  //
      0, 0, 1 / r_, -1 / (2 * r_), -1 / (2 * r_),               //
      0, 0, 0, 1 / l_, -1 / l_;
  // §3.3, columns x, y, z, θx, θy; rows ΔAX … ΔAZ3.
  inverse_ << 1, 0, 0, 0, 0,  //
      0, 1 / c, 0, 0, 0,      //
      0, t, 1, r_ - f, 0,     //
      0, t, 1, -f, l_ / 2,    //
      0, t, 1, -f, -l_ / 2;
}

ActuatorVector LinearModel::strokes(const Pose& pose) const {
  Eigen::Matrix<double, 5, 1> p;
  p << pose.x, pose.y, pose.z, pose.theta_x, pose.theta_y;
  return inverse_ * p;
}

Pose LinearModel::pose(const ActuatorVector& strokes) const {
  if (strokes.size() != 5)
    throw InputError(
        fmt::format("the linear model takes 5 strokes (AX, AY, AZ1, AZ2, AZ3), not {}", strokes.size()));
  const Eigen::Matrix<double, 5, 1> p = direct_ * strokes.head<5>();
  return Pose{p[0], p[1], p[2], p[3], p[4], 0.0};
}

}  // namespace dishmotion::subreflector
