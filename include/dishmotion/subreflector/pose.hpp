#pragma once
/// @file
/// The pose of the mirror and the vector of actuator strokes, the two sides of the subreflector's kinematics.
///
/// Frame (spec subreflector.md §1): origin O at the centre of the triangle of the Z ball joints in the
/// alignment position (antenna at 45° elevation, all strokes zero); with the antenna in stow, +x East (along
/// AX), +y South (along the horizontal projection of AY), +z towards the primary mirror; right-handed.

#include <Eigen/Core>
#include <array>
#include <string_view>

namespace dishmotion::subreflector {

/// Most actuators (and pose degrees of freedom) a mechanism can have: six, a hexapod.
inline constexpr int kMaxActuators = 6;

/// Actuator strokes [m] in the mechanism's actuator order; at most six, stored inline (no heap).
using ActuatorVector = Eigen::Matrix<double, Eigen::Dynamic, 1, Eigen::ColMajor, kMaxActuators, 1>;
/// The free pose coordinates [m, rad] in the mechanism's degree-of-freedom order; stored inline.
using PoseVector = Eigen::Matrix<double, Eigen::Dynamic, 1, Eigen::ColMajor, kMaxActuators, 1>;
/// ∂(actuator strokes)/∂(pose coordinates): rows actuators, columns degrees of freedom; stored inline.
using Jacobian =
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor, kMaxActuators, kMaxActuators>;

/// A pose coordinate ("virtual axis").
enum class Dof : int { kX = 0, kY = 1, kZ = 2, kThetaX = 3, kThetaY = 4, kThetaZ = 5 };

/// Name of a pose coordinate as used in keys and messages: "x", "y", "z", "theta_x", "theta_y", "theta_z".
inline std::string_view dof_name(Dof d) {
  constexpr std::string_view names[6] = {"x", "y", "z", "theta_x", "theta_y", "theta_z"};
  const auto i = static_cast<int>(d);
  return i >= 0 && i < 6 ? names[i] : std::string_view("?");
}
/// True for θx, θy, θz.
constexpr bool is_angle(Dof d) { return static_cast<int>(d) >= 3; }

/// Pose of the mirror frame in the alignment frame.
///
/// A point fixed in the mirror at p_mirror is at position() + rotation()·p_mirror, with
/// R = Rx(θx)·Ry(θy)·Rz(θz) (right-hand rotations about the fixed axes). The alignment position is the
/// zero pose.
struct Pose {
  double x = 0.0;        ///< position of O along +x (East) [m]
  double y = 0.0;        ///< position of O along +y (South) [m]
  double z = 0.0;        ///< position of O along +z (towards the primary) [m]
  double theta_x = 0.0;  ///< right-hand rotation about +x [rad]
  double theta_y = 0.0;  ///< right-hand rotation about +y [rad]
  double theta_z = 0.0;  ///< right-hand rotation about +z [rad] (zero for a five-axis mechanism)

  Eigen::Vector3d position() const { return {x, y, z}; }
  double& operator[](Dof d) {
    switch (d) {
      case Dof::kX:
        return x;
      case Dof::kY:
        return y;
      case Dof::kZ:
        return z;
      case Dof::kThetaX:
        return theta_x;
      case Dof::kThetaY:
        return theta_y;
      case Dof::kThetaZ:
        break;
    }
    return theta_z;
  }
  double operator[](Dof d) const { return const_cast<Pose&>(*this)[d]; }
};

}  // namespace dishmotion::subreflector
