#pragma once
// The controller's own definitions, shared by its three files (not installed): controller.cpp (names,
// construction, the loop side), controller_commands.cpp (the command side), controller_plans.cpp (one
// planner per family of motion).

// GCC 12 reports a false -Wrestrict inside std::string's inlined copies here (GCC bug 105329).
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wrestrict"
#endif

#include <fmt/format.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <string>
#include <string_view>

#include "dishmotion/core/error.hpp"
#include "dishmotion/core/overloaded.hpp"
#include "dishmotion/service/controller.hpp"
#include "dishmotion/xy/track.hpp"

namespace dishmotion::service {

// ---- what the loop is given ------------------------------------------------------------------------------

namespace detail {
constexpr int kTableSteps = 900;  // elevation table: 0° to 90° every 0.1°
constexpr double kTableStep = units::kPi / 2 / kTableSteps;

struct Waypoint {
  std::array<double, kMaxAxes> target{};
  std::uint32_t mask = 0;                   ///< axes that move in this step (the others hold at `target`)
  double hold = 0.0;                        ///< after arrival [s]
  bool trapezoid = false;                   ///< infinite jerk (beam switching: what its S5 checks assume)
  std::array<double, kMaxAxes> velocity{};  ///< per-axis velocity limit for this move (0: the axis's)
};

inline void copy_text(char* dst, std::size_t n, std::string_view s) {
  const std::size_t k = std::min(n - 1, s.size());
  std::memcpy(dst, s.data(), k);
  dst[k] = '\0';
}
}  // namespace detail
using detail::copy_text;
using detail::kTableStep;
using detail::kTableSteps;
using detail::Waypoint;

struct Motion {
  std::uint64_t id = 0;
  MotionState state = MotionState::kStarting, end_state = MotionState::kReady;
  std::string receiver;  ///< set on completion (empty: unchanged)
  double start_time = 0.0;
  std::vector<Waypoint> waypoints;
  bool stop = false;          ///< brake to rest (stop)
  std::vector<double> table;  ///< elevation tracking: (kTableSteps + 1) × axes, NaN where unreachable
  bool clear_table = false;   ///< the motion ends tracking (park, focus change to primary)
  bool program = false;       ///< a program track: the goal follows the queued points
  /// A move: its states are taken from the loop's state when it starts (not from the command side's view,
  /// which may not have seen the commands queued before it): the positioner stays UNCONFIGURED if it is,
  /// or if the motion it supersedes was to leave it so; otherwise it ends READY.
  bool states_from_loop = false;
};

struct Controller::Message {
  enum class Type : std::uint8_t {
    kEnable,
    kDisable,
    kStandby,
    kReset,
    kMotion,
    kOffsets,
    kTracking,
    kFault,
    kConfigure
  };
  Type type = Type::kEnable;
  std::uint64_t id = 0;
  Motion* motion = nullptr;
  int axis = -1;
  FaultKind fault = FaultKind::kDriveFault;
  bool on = false;
  std::array<double, kMaxAxes> user{}, system{};
  std::array<double, kVirtualAxes> virtual_user{}, virtual_system{};
  std::array<motion::Limits, kMaxAxes> limits{};
};

// ---- the command side's helpers -------------------------------------------------------------------------

namespace detail {
inline std::string mm(double m) { return fmt::format("{:.3f} mm", units::m_to_mm(m)); }
// What a library error thrown while planning means for the command: an axis's stroke (a LimitError on an
// axis's name), another limit or a keyhole (the mechanism cannot reach it), else its arguments.
inline Refusal refusal_of(const Error& e, const operations::Positioner& p) {
  if (const auto* l = dynamic_cast<const LimitError*>(&e)) {
    for (const operations::Axis& a : p.axes())
      if (l->quantity() == a.name) return Refusal::kStroke;
    return Refusal::kReach;
  }
  return e.kind() == ErrorKind::kSingularity ? Refusal::kReach : Refusal::kArgument;
}
inline Refusal refusal_of(const operations::SafetyVerdict& v) {
  return v.rule == operations::SafetyRule::kStroke  ? Refusal::kStroke
         : v.rule == operations::SafetyRule::kSpeed ? Refusal::kSpeed
                                                    : Refusal::kInterlock;
}
// The mirror's pose where the axes are demanded without their offsets (the forward model; virtual-axis
// offsets and scans start from it).
inline subreflector::ForwardSolution demanded_pose(const operations::Positioner& p, const Status& s) {
  const subreflector::Subreflector& sr = p.subreflector();
  subreflector::ActuatorVector b(sr.axis_count());
  for (int k = 0; k < sr.axis_count(); ++k) {
    const auto I = static_cast<std::size_t>(p.subreflector_axis(k));
    b[k] = s.axis[I].demand - s.axis[I].user_offset - s.axis[I].system_offset;
  }
  return sr.forward(b);
}
}  // namespace detail
using detail::demanded_pose;
using detail::mm;
using detail::refusal_of;

}  // namespace dishmotion::service
