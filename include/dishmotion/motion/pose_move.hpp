#pragma once
/// @file
/// A subreflector move along the straight line in pose space (spec operations.md, Motion): the mirror's
/// position and angles go from `from` to `to` as from + (to − from)·s(t), s a time-optimal profile from 0 to
/// 1, and the actuators follow through the inverse model. (SynchronizedMove is the other mode: a straight
/// line in actuator space, which in pose space is a slightly curved path.)
///
/// The limits of s come from the actuators' along the path: with q_i(s) the readings, q̇ = q'·ṡ and
/// q̈ = q'·s̈ + q''·ṡ², so ṡ ≤ V_i/max|q'_i| and s̈ ≤ (A_i − max|q''_i|·ṡ²)/max|q'_i|. q' and q'' are taken by
/// differences over kPathSamples points of the path (every point also checked against the limits before
/// anything moves) and inflated by 1 % to cover the path between them. The jerk limit of s is
/// min J_i/max|q'_i| less the cross term 3·|q''|·ṡ·s̈; the q'''·ṡ³ term (below 1e-6 of the others for the
/// Medicina mechanism) is neglected.

#include "dishmotion/motion/profile.hpp"
#include "dishmotion/subreflector/subreflector.hpp"

namespace dishmotion::motion {

class PoseLineMove {
 public:
  static constexpr int kPathSamples = 64;

  /// Throws as Subreflector::inverse for a pose or a reading on the path outside its limits (the value and
  /// the limit), InputError for bad limits. `limits` has one entry per actuator, in the mechanism's order.
  PoseLineMove(const subreflector::Subreflector& s, subreflector::Model model, const subreflector::Pose& from,
               const subreflector::Pose& to, const Limits* limits);

  double duration() const { return s_.duration(); }
  const ScalarProfile& normalized() const { return s_; }
  /// The pose at time t (exactly `to` from duration() on).
  subreflector::Pose pose_at(double t) const;
  /// The actuator readings at time t through the (checked) inverse model.
  subreflector::ActuatorVector readings_at(double t) const;

 private:
  const subreflector::Subreflector* sub_ = nullptr;
  subreflector::Model model_ = subreflector::Model::kExact;
  subreflector::Pose from_, to_;
  ScalarProfile s_;
};

}  // namespace dishmotion::motion
