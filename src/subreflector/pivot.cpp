#include "dishmotion/subreflector/pivot.hpp"

#include <cmath>

#include "dishmotion/core/rotation.hpp"

namespace dishmotion::subreflector {

Pose rotate_about(const Pose& offset, const Eigen::Vector3d& pivot) {
  const Eigen::Matrix3d R = rotation_xyz(offset.theta_x, offset.theta_y, offset.theta_z);
  const Eigen::Vector3d t = offset.position() + pivot - R * pivot;
  return Pose{t.x(), t.y(), t.z(), offset.theta_x, offset.theta_y, offset.theta_z};
}

Pose report_rotate_about_focus(const Pose& offset, double focus_distance) {
  Pose p = offset;
  p.x -= focus_distance * std::tan(offset.theta_y);
  p.y += focus_distance * std::tan(offset.theta_x);
  return p;
}

Pose rotate_pose_about(const Pose& pose, const Eigen::Matrix3d& rotation, const Eigen::Vector3d& pivot) {
  const Eigen::Vector3d t = pivot + rotation * (pose.position() - pivot);
  const Eigen::Vector3d a = angles_xyz(rotation * rotation_xyz(pose.theta_x, pose.theta_y, pose.theta_z));
  return Pose{t.x(), t.y(), t.z(), a.x(), a.y(), a.z()};
}

}  // namespace dishmotion::subreflector
