#pragma once
/// @file
/// The positioner's safety rules on set points (spec service.md §4, subreflector.md §7), written once, as pure
/// functions over a set point and a step between two: every command's check and the service's control loop
/// (its last guard) call these, and nothing else states them.
///
/// - **Strokes**: every axis within its stroke, exactly (no truncation, no clamping).
/// - **Interlock zone**: ZP below its retracted height only with AY at or above its clearance (the receivers'
///   descent clears the subreflector).
/// - **Interlock move**: while the receivers are down (ZP below the retracted height at either end of a step),
///   the subreflector's actuators and YP do not move (by more than `kStill`).
///
/// Together they make a step safe whatever path the axes take between its ends, as long as the axes that do
/// not move hold still: in a step that has ZP down at one end AY holds, so AY is clear all along it. Positions
/// are the ones the drives are given, the offsets included [m].
///
/// **From an unsafe state** (after a fault, or axes taken over from the drives where they are): a step is
/// allowed when it goes no deeper, so that the way out is itself checked: an axis beyond its stroke moves
/// only back towards it, and from inside the interlock zone only ZP moves, up (the receivers up, then the
/// mirror: `park` or a focus change to the secondary focus plan exactly that).
///
/// **Actual positions** are watched against the interlock zone less the preset's `interlock_tolerance`
/// (the drives' following error): the demands keep to the heights, the actual positions may lag them by the
/// tolerance. No call allocates: the loop calls them every period; describe() into a buffer formats a
/// verdict without allocating.
#include <cstddef>
#include <cstdint>
#include <string>

#include "dishmotion/operations/positioner.hpp"

namespace dishmotion::operations {

/// "Does not move" [m], the plans' threshold.
inline constexpr double kStill = 1e-9;

enum class SafetyRule : std::uint8_t { kNone, kStroke, kInterlockZone, kInterlockMove, kInterlockActual, kSpeed };

/// What broke a rule: the axis, its value and the limit [m] (for a move: its position before and after).
struct [[nodiscard]] SafetyVerdict {
  SafetyRule rule = SafetyRule::kNone;
  int axis = -1;
  double value = 0.0, limit = 0.0;
  bool ok() const { return rule == SafetyRule::kNone; }
};

/// The rules on one positioner, its indices found once.
class SafetyRules {
 public:
  explicit SafetyRules(const Positioner& p);
  /// Set point `x` (every axis, in the positioner's order): the strokes, then the interlock zone.
  SafetyVerdict set_point(const double* x) const;
  /// The step from set point `from` to `to`: `to` as set_point() (or, from an unsafe `from`, no deeper
  /// into what it breaks), then the interlock on moving while the receivers are down.
  SafetyVerdict step(const double* from, const double* to) const;
  /// Actual positions `x`: inside the interlock zone less its tolerance (kInterlockActual, the axis ZP or
  /// AY that is deepest in, with its value and the limit).
  SafetyVerdict actual(const double* x) const;
  /// The speed rules of a motion at constant speed on axis `axis`: `distance` [m] in `duration` [s] against
  /// the axis's speed limit `limit` [m/s]. cruise(): the axis moves at that speed (a scan), so it may be the
  /// limit itself; follow(): the axis follows a target moving at it (a program track's segment), which needs
  /// speed to spare to catch up, so it must be below the limit. kSpeed with the speed and the limit.
  static SafetyVerdict cruise(int axis, double distance, double duration, double limit);
  static SafetyVerdict follow(int axis, double distance, double duration, double limit);
  /// The verdict in words, with the axis's name and mm ("AZ1 = 12.000 mm is outside its stroke …").
  std::string describe(const SafetyVerdict& v) const;
  /// The same into `out` (n bytes, NUL-terminated, truncated if longer), without allocating.
  void describe(const SafetyVerdict& v, char* out, std::size_t n) const;

 private:
  const Positioner* p_;
  int n_ = 0, zp_ = -1, ay_ = -1, yp_ = -1;
  std::uint32_t still_when_down_ = 0;  ///< the subreflector's actuators and YP
};

}  // namespace dishmotion::operations
