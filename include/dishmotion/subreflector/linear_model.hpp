#pragma once
/// @file
/// The report's linear model of the Medicina subreflector (IRA 260/98 vol. 4 §3.2–3.3; spec subreflector.md
/// §3).
///
/// Assumptions (the report's): superposition of single-actuator effects; tan θ = sin θ = θ; the Z actuators
/// move parallel to z; AY carries the Z assembly, inclined by δ from y in the y–z plane. The coefficients are
/// computed with exact trigonometry from r and δ, never from the report's rounded constants (with those a
/// round trip drifts by more than 10 µm; see figures.hpp).
///
/// Actuator order: AX, AY, AZ1, AZ2, AZ3. Pose order: x, y, z, θx, θy. Strokes are measured from the
/// alignment position (ΔA = A − A0). θz is not a coordinate of this model and is ignored.

#include <Eigen/Core>

#include "dishmotion/subreflector/pose.hpp"

namespace dishmotion::subreflector {

/// The two numbers the report's linear model is built from.
struct LinearModelParameters {
  double triangle_height = 1.791;  ///< r: height of the triangle of Z ball joints [m]
  double y_inclination = 0.0;      ///< δ: inclination of AY from the y axis, in the y–z plane [rad]
};

class LinearModel {
 public:
  /// Throws InputError unless r > 0 and |δ| < 90°.
  explicit LinearModel(const LinearModelParameters& p);

  double r() const { return r_; }          ///< triangle height [m]
  double f() const { return r_ / 3.0; }    ///< distance from O to the side Z2–Z3 [m]
  double l() const { return l_; }          ///< side of the triangle, 2r/√3 [m]
  double delta() const { return delta_; }  ///< inclination of AY [rad]

  /// Inverse (§3.3): pose (x, y, z [m], θx, θy [rad]) to strokes ΔAX … ΔAZ3 [m].
  ActuatorVector strokes(const Pose& pose) const;
  /// Direct (§3.2): strokes ΔAX … ΔAZ3 [m] (five) to pose; θz = 0.
  Pose pose(const ActuatorVector& strokes) const;

  /// pose = M·strokes, with M written from the report's §3.2 equations. Units: [m/m] and [rad/m].
  const Eigen::Matrix<double, 5, 5>& direct_matrix() const { return direct_; }
  /// strokes = M⁻¹·pose, written from the report's §3.3 equations (not a numeric inverse).
  const Eigen::Matrix<double, 5, 5>& inverse_matrix() const { return inverse_; }

 private:
  double r_, l_, delta_;
  Eigen::Matrix<double, 5, 5> direct_, inverse_;
};

}  // namespace dishmotion::subreflector
