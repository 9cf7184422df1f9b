#pragma once
/// @file
/// The operations of the positioner (spec operations.md): setting up for a receiver, changing focus,
/// beam switching by moving the mirror, and tracking elevation, each planned as ordered, timed moves before
/// anything moves. Every target is checked against its limits first; a target outside them is a LimitError
/// naming the value and the limit, never clamped.
///
/// Timing. A step moves several axes at once: the subreflector's axes as one synchronised move (all start
/// and arrive together: motion/profile.hpp), the receiver axes each on its own time-optimal profile; the
/// step lasts as long as its slowest axis, plus the settling time. Profiles are jerk-limited with the axes'
/// limits, except for beam switching, which uses trapezoids so that the S5 drive checks (drives/checks.hpp,
/// which assume trapezoids) see exactly the cycle that is planned.

#include <optional>
#include <string>
#include <vector>

#include "dishmotion/core/units.hpp"
#include "dishmotion/drives/checks.hpp"
#include "dishmotion/motion/track_follower.hpp"
#include "dishmotion/operations/positioner.hpp"

namespace dishmotion::operations {

/// One axis's part in a step.
struct AxisMove {
  std::string axis;
  double from = 0.0, to = 0.0;  ///< [m]
  double duration = 0.0;        ///< of its profile [s]
  double peak_speed = 0.0;      ///< [m/s]
};

/// A set of moves made together, and why they come in this order.
struct Step {
  std::string what;
  std::string why;
  std::vector<AxisMove> moves;
  double start = 0.0;     ///< from the start of the plan [s]
  double duration = 0.0;  ///< the slowest move, plus settling [s]
};

struct MovePlan {
  std::string state;        ///< "setup", "transfer to primary", "transfer to secondary"
  std::string receiver;     ///< the receiver's code
  double elevation = 0.0;   ///< [rad]
  AxisPositions from, to;   ///< every axis [m]
  std::vector<Step> steps;  ///< in order; empty when already there
  double total_time = 0.0;  ///< [s]
};

/// Every axis to where `receiver` needs it at elevation `el` [rad], from `from`. A Cassegrain feed from the
/// primary focus, or a primary-focus receiver from the secondary, is a focus change (the same ordered steps
/// as plan_focus_change).
MovePlan plan_setup(const Positioner& p, const AxisPositions& from, const std::string& receiver, double el);

enum class Focus { kPrimary, kSecondary };
/// The focus change to `to`, ending on `receiver` (default: XXP for the primary, KQW for the secondary) at
/// `el`. The order: receivers up (ZP to its park, above the retracted height) before anything else moves;
/// then the subreflector and YP together, which cannot meet while the receivers are up; then, for the
/// primary focus, ZP down into the focus, only once AY is past its clearance.
MovePlan plan_focus_change(const Positioner& p, const AxisPositions& from, Focus to, double el,
                           const std::string& receiver = "");
/// The same order to positions given for the focus's own axes (the primary's YP and ZP, or the secondary's
/// mirror axes), every other axis to its park for that focus: what the Medicina MSCU does with a set position
/// in the other focus's mode (DISCOS gives the actuators' positions; no elevation is needed). Throws
/// InputError for an axis not of that focus, a missing one, a value outside a stroke, or positions not at
/// that focus.
MovePlan plan_focus_change_to(const Positioner& p, const AxisPositions& from, Focus to,
                              const std::vector<std::pair<std::string, double>>& target);
/// The receiver a focus change to `f` ends on by default: XXP for the primary, KQW for the secondary.
std::string default_receiver(Focus f);
/// Where the axes are before a focus change to `to` by default: on the other focus's default receiver at
/// `el`.
AxisPositions default_focus_change_start(const Positioner& p, Focus to, double el);

/// Beam switching by rotating the mirror about the primary focus between +throw and −throw. An outcome the
/// caller must look at: `converged` false when the forward model found no pose for the receiver's readings
/// (nothing else is set then), `sustainable` false when a Z motor fails its checks.
struct [[nodiscard]] BeamSwitchPlan {
  bool converged = true;
  std::string receiver;
  double elevation = 0.0, throw_angle = 0.0;  ///< [rad]
  char about = 'x';                           ///< rotation axis, 'x' or 'y'
  double dwell = 0.0;                         ///< on source at each end [s]
  int cycles = 1;
  AxisPositions plus, minus;                     ///< every axis at +throw and −throw [m]
  double move_time = 0.0;                        ///< one move between them [s]
  double settle_time = 0.0;                      ///< after it [s]
  double cycle_time = 0.0;                       ///< 2·(move + settle + dwell) [s]
  double on_source_fraction = 0.0;               ///< 2·dwell / cycle
  double total_time = 0.0;                       ///< cycles · cycle [s]
  std::vector<drives::ActuatorReport> z_checks;  ///< the S5 checks of the Z motors for this cycle
  bool sustainable = false;                      ///< every Z motor passes every check
  /// When not sustainable: the shortest dwell, and so the fastest cycle, at which every Z motor passes (the
  /// same move); absent when no dwell is enough (a check that resting does not help, such as peak torque).
  std::optional<double> min_dwell, fastest_cycle;
  std::string limiting;  ///< "Z2 rms_torque": what sets the limit, when not sustainable
};

/// `throw_angle` > 0, `dwell` ≥ 0, `cycles` ≥ 1; `ambient` [K] for the drive checks.
BeamSwitchPlan plan_beam_switch(const Positioner& p, const std::string& receiver, double el,
                                double throw_angle, double dwell, int cycles, char about = 'x',
                                double ambient = units::kStandardAmbient);

/// Tracking elevation with a Cassegrain receiver: the axes over time from `el_from` to `el_to` at `rate`
/// [rad/s], followed by the controllers from program-track points every track_interval.
struct TrackPlanSample {
  double time = 0.0;                    ///< [s]
  double elevation = 0.0;               ///< [rad]
  std::vector<double> position, speed;  ///< per subreflector axis [m, m/s]
};
struct TrackPlan {
  std::string receiver;
  double duration = 0.0;                 ///< [s]
  std::vector<std::string> axes;         ///< the subreflector's axes
  std::vector<TrackPlanSample> samples;  ///< every `step`
  std::vector<double> peak_speed;        ///< per axis [m/s]
  std::vector<std::string> flags;        ///< "AZ1 above its maximum speed …", "AX below its minimum …"
  std::vector<motion::AxisLag> lag;      ///< of the followed program track, per axis
  bool within_tolerance = true;          ///< the followed axes stayed within the position tolerance
};
TrackPlan plan_track(const Positioner& p, const std::string& receiver, double el_from, double el_to,
                     double rate, double step = 1.0);

}  // namespace dishmotion::operations
