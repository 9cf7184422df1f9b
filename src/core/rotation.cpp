#include "dishmotion/core/rotation.hpp"

#include <cmath>

namespace dishmotion {
namespace {

// Elementary right-hand rotations about the fixed axes and their derivatives, from (sin, cos).
Eigen::Matrix3d rx(double s, double c) {
  return (Eigen::Matrix3d() << 1, 0, 0, 0, c, -s, 0, s, c).finished();
}
Eigen::Matrix3d ry(double s, double c) {
  return (Eigen::Matrix3d() << c, 0, s, 0, 1, 0, -s, 0, c).finished();
}
Eigen::Matrix3d rz(double s, double c) {
  return (Eigen::Matrix3d() << c, -s, 0, s, c, 0, 0, 0, 1).finished();
}
Eigen::Matrix3d drx(double s, double c) {
  return (Eigen::Matrix3d() << 0, 0, 0, 0, -s, -c, 0, c, -s).finished();
}
Eigen::Matrix3d dry(double s, double c) {
  return (Eigen::Matrix3d() << -s, 0, c, 0, 0, 0, -c, 0, -s).finished();
}
Eigen::Matrix3d drz(double s, double c) {
  return (Eigen::Matrix3d() << -s, -c, 0, c, -s, 0, 0, 0, 0).finished();
}

}  // namespace

Eigen::Matrix3d rotation_xyz(double theta_x, double theta_y, double theta_z) {
  const double sx = std::sin(theta_x), cx = std::cos(theta_x);
  const double sy = std::sin(theta_y), cy = std::cos(theta_y);
  if (theta_z == 0.0) return rx(sx, cx) * ry(sy, cy);
  const double sz = std::sin(theta_z), cz = std::cos(theta_z);
  return rx(sx, cx) * ry(sy, cy) * rz(sz, cz);
}

RotationXYZ rotation_xyz_with_derivatives(double theta_x, double theta_y, double theta_z) {
  const double sx = std::sin(theta_x), cx = std::cos(theta_x);
  const double sy = std::sin(theta_y), cy = std::cos(theta_y);
  const double sz = std::sin(theta_z), cz = std::cos(theta_z);
  const Eigen::Matrix3d X = rx(sx, cx), Y = ry(sy, cy), Z = rz(sz, cz);
  const Eigen::Matrix3d XY = X * Y;
  RotationXYZ out;
  out.R = XY * Z;
  out.dR_dx = drx(sx, cx) * Y * Z;
  out.dR_dy = X * dry(sy, cy) * Z;
  out.dR_dz = XY * drz(sz, cz);
  return out;
}

}  // namespace dishmotion
