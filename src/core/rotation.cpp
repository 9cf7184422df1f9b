#include "dishmotion/core/rotation.hpp"

#include <algorithm>
#include <cmath>

namespace dishmotion {
namespace {

// Elementary right-hand rotations about the fixed axes, from (sin, cos).
Eigen::Matrix3d rx(double s, double c) {
  return (Eigen::Matrix3d() << 1, 0, 0, 0, c, -s, 0, s, c).finished();
}
Eigen::Matrix3d ry(double s, double c) {
  return (Eigen::Matrix3d() << c, 0, s, 0, 1, 0, -s, 0, c).finished();
}
Eigen::Matrix3d rz(double s, double c) {
  return (Eigen::Matrix3d() << c, -s, 0, s, c, 0, 0, 0, 1).finished();
}

}  // namespace

Eigen::Matrix3d rotation_xyz(double theta_x, double theta_y, double theta_z) {
  const double sx = std::sin(theta_x), cx = std::cos(theta_x);
  const double sy = std::sin(theta_y), cy = std::cos(theta_y);
  if (theta_z == 0.0) return rx(sx, cx) * ry(sy, cy);
  const double sz = std::sin(theta_z), cz = std::cos(theta_z);
  return rx(sx, cx) * ry(sy, cy) * rz(sz, cz);
}

Eigen::Vector3d angles_xyz(const Eigen::Matrix3d& R) {
  // R = Rx·Ry·Rz: R(0,2) = sin θy; R(1,2) = −sin θx·cos θy, R(2,2) = cos θx·cos θy; R(0,1) = −cos θy·sin θz,
  // R(0,0) = cos θy·cos θz.
  const double ty = std::asin(std::clamp(R(0, 2), -1.0, 1.0));
  const bool gimbal = std::abs(R(0, 2)) > 1.0 - 1e-15;
  const double tx = gimbal ? std::atan2(R(2, 1), R(1, 1)) : std::atan2(-R(1, 2), R(2, 2));
  const double tz = gimbal ? 0.0 : std::atan2(-R(0, 1), R(0, 0));
  return {tx, ty, tz};
}

}  // namespace dishmotion
