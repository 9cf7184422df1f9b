#pragma once
/// @file
/// The rotation matrix of the mirror in the project's convention R = Rx(θx)·Ry(θy)·Rz(θz) (spec
/// subreflector.md §4): a vector fixed in the mirror, v_mirror, is v = R·v_mirror in the alignment frame.
/// Each factor is a right-hand rotation about the fixed axis (+θx turns +y towards +z). The kinematic kernels
/// (mechanism.cpp) expand the same product and its derivatives inline, for speed.

#include <Eigen/Core>

namespace dishmotion {

/// R = Rx(θx)·Ry(θy)·Rz(θz) from angles in [rad].
Eigen::Matrix3d rotation_xyz(double theta_x, double theta_y, double theta_z);

/// The angles (θx, θy, θz) [rad] of a rotation matrix in the same convention, θy in [−π/2, π/2]: the inverse
/// of rotation_xyz away from θy = ±90° (where θx and θz are not separate; θz is then returned as 0).
Eigen::Vector3d angles_xyz(const Eigen::Matrix3d& R);

}  // namespace dishmotion
