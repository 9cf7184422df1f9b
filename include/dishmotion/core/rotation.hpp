#pragma once
/// @file
/// Rotation matrices of the mirror in the project's convention R = Rx(θx)·Ry(θy)·Rz(θz) (spec subreflector.md
/// §4): a vector fixed in the mirror, v_mirror, is v = R·v_mirror in the alignment frame. Each factor is a
/// right-hand rotation about the fixed axis (+θx turns +y towards +z).

#include <Eigen/Core>

namespace dishmotion {

/// R = Rx(θx)·Ry(θy)·Rz(θz) and its three partial derivatives, from angles in [rad].
struct RotationXYZ {
  Eigen::Matrix3d R;
  Eigen::Matrix3d dR_dx, dR_dy, dR_dz;  ///< ∂R/∂θx, ∂R/∂θy, ∂R/∂θz
};

/// R = Rx(θx)·Ry(θy)·Rz(θz) from angles in [rad].
Eigen::Matrix3d rotation_xyz(double theta_x, double theta_y, double theta_z);

/// R and its partial derivatives from angles in [rad].
RotationXYZ rotation_xyz_with_derivatives(double theta_x, double theta_y, double theta_z);

}  // namespace dishmotion
