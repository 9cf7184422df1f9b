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

}  // namespace dishmotion
