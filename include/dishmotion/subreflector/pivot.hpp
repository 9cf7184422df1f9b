#pragma once
/// @file
/// Rotating the mirror about a pivot other than O (report §3.5; spec subreflector.md §5). Off-axis feeds in
/// the vertex room are pointed by rotating the subreflector about the primary focus F = (0, 0, D).

#include <Eigen/Core>

#include "dishmotion/subreflector/pose.hpp"

namespace dishmotion::subreflector {

/// Exact: the pose of the mirror after the rigid rotation R = Rx(θx)·Ry(θy)·Rz(θz) about `pivot` [m,
/// alignment frame], followed by the translation `offset`'s position (its angles are the rotation):
/// position = offset.position() + pivot − R·pivot. With pivot F = (0, 0, D) and no offset this moves O to
/// (−D·sin θy, D·sin θx·cos θy, D·(1 − cos θx·cos θy)).
Pose rotate_about(const Pose& offset, const Eigen::Vector3d& pivot);

/// The report's §3.5 formula, as corrected in the spec: rotating (θx, θy) about the focus at distance D [m]
/// is the pose (x − D·tan θy, y + D·tan θx, z, θx, θy) about O, to be put into the linear model's inverse. It
/// neglects the z displacement D·(1 − cos θx·cos θy) and uses tan θ where the exact rotation has sin θ.
Pose report_rotate_about_focus(const Pose& offset, double focus_distance);

/// The mirror at `pose` turned as a rigid body by the further rotation `rotation` about `pivot` [m, alignment
/// frame]: position pivot + R·(p − pivot), orientation R·R(pose). The pivot stays where it was. Beam
/// switching about the focus uses it. The result's θz is whatever the rotation gives: a five-axis mechanism
/// has none, and the caller decides (about x it is zero; about y it is of order θx·angle).
Pose rotate_pose_about(const Pose& pose, const Eigen::Matrix3d& rotation, const Eigen::Vector3d& pivot);

}  // namespace dishmotion::subreflector
