#pragma once
/// @file
/// The positioner as the operations see it (spec operations.md; subreflector.md §7): every axis with its
/// stroke, speeds, acceleration and jerk, and the drive that moves it; and the mechanism the axes move.
/// Two kinds: a subreflector positioner (the subreflector's kinematics, the receivers and where each needs
/// the axes, the rules of the focus change: presets/medicina-positioner.toml) or an XY mount (the mount's
/// two actuators X and Y: presets/rpa-positioner.toml, spec xy-mount.md). Built by presets.hpp from the
/// configuration files (config/positioner_config.hpp). SI units.

#include <string>
#include <vector>

#include <optional>

#include "dishmotion/core/error.hpp"
#include "dishmotion/core/range.hpp"
#include "dishmotion/drives/drive_set.hpp"
#include "dishmotion/motion/profile.hpp"
#include "dishmotion/subreflector/elevation_tracking.hpp"
#include "dishmotion/subreflector/subreflector.hpp"
#include "dishmotion/xy/xy_mount.hpp"

namespace dishmotion::operations {

/// One linear axis: a subreflector actuator (AX, AY, AZ1-3) or a primary-focus receiver axis (YP, ZP).
struct Axis {
  std::string name;
  std::string drive;       ///< its actuator in the drives configuration ("Z1", …)
  Range stroke;            ///< admissible positions [m] (the software limits, inside the pre-limit switches)
  double min_speed = 0.0;  ///< slowest continuous speed the drive holds [m/s]; slower moves go in steps
  motion::Limits limits;   ///< [m/s, m/s², m/s³]
};

/// The focus change (spec subreflector.md §7). Positions are per axis name [m].
struct FocusChangeRules {
  std::vector<std::pair<std::string, double>>
      subreflector_park;                                      ///< the mirror while the primary focus is used
  std::vector<std::pair<std::string, double>> receiver_park;  ///< YP, ZP while the Cassegrain focus is used
  double zp_retracted = 0.0;  ///< ZP at or above: the receivers clear the subreflector; YP may move [m]
  double ay_clear = 0.0;      ///< AY at or above: the subreflector clears the receivers' descent [m]
  /// How far the actual positions may lag the demands at the two heights above [m]: the demands keep to
  /// the heights themselves; the actual positions are a fault only inside the zone less this tolerance
  /// (ZP below zp_retracted − tolerance with AY below ay_clear − tolerance). The mechanism must clear
  /// there (the preset states the two together).
  double interlock_tolerance = 0.0;
};

struct PositionerDescription {
  std::string name;
  std::string source;
  std::vector<Axis> axes;
  double position_tolerance = 0.0;  ///< [m]
  double settle_time = 0.0;         ///< after each move, before the axis is "on position" [s]
  double control_period = 0.0;      ///< of the axis controllers [s]
  double track_interval = 0.0;      ///< between program-track points [s]
  FocusChangeRules focus_change;
  bool has_focus_change = false;  ///< the file has a [focus_change] (a subreflector positioner needs one)
  Origin origin;                  ///< file and lines of the parts ("axis:AX", "focus_change"), for errors
};

/// Where every axis is, by the positioner's axis order.
using AxisPositions = std::vector<double>;

class Positioner {
 public:
  /// A subreflector positioner. Throws ConfigError (at the positioner file's line of the part) when the parts
  /// disagree: a subreflector
  /// actuator without an axis, an axis whose drive the drives configuration lacks, a park position outside
  /// its stroke, a receiver with an unknown axis.
  Positioner(PositionerDescription d, subreflector::Subreflector s,
             std::vector<subreflector::ReceiverTrack> r, drives::DriveSet drives);
  /// An XY mount: the axes must be X (the lower actuator, α) and Y (the upper one, β), each stroke within the
  /// mount's and each speed at most the mount's (ConfigError at the axis's line otherwise).
  Positioner(PositionerDescription d, xy::XyMount mount, drives::DriveSet drives);

  const PositionerDescription& description() const { return d_; }
  /// True for a subreflector positioner, false for an XY mount.
  bool has_subreflector() const { return s_.has_value(); }
  /// The subreflector; InputError for an XY mount.
  const subreflector::Subreflector& subreflector() const;
  /// The XY mount, or nullptr for a subreflector positioner.
  const xy::XyMount* xy_mount() const { return xy_ ? &*xy_ : nullptr; }
  const std::vector<subreflector::ReceiverTrack>& receivers() const { return r_; }
  const drives::DriveSet& drives() const { return drives_; }
  const std::vector<Axis>& axes() const { return d_.axes; }

  /// Index of an axis by name; InputError naming the known ones.
  int axis_index(const std::string& name) const;
  /// The same, −1 when there is none.
  int find_axis(const std::string& name) const;
  const Axis& axis(const std::string& name) const {
    return d_.axes[static_cast<std::size_t>(axis_index(name))];
  }
  /// Positioner index of the subreflector's i-th actuator.
  int subreflector_axis(int i) const { return sub_axes_[static_cast<std::size_t>(i)]; }
  const subreflector::ReceiverTrack& receiver(const std::string& code) const;
  const drives::DriveActuator& drive_of(const Axis& a) const;  ///< ConfigError when there is none

  /// Throws LimitError "<axis> = v mm is outside its stroke limit [lo, hi] mm" unless every position is
  /// within its axis's stroke (InputError for a NaN or the wrong count).
  void check(const AxisPositions& p) const;

  /// The rest state at the secondary focus: the mirror at its alignment readings, the receivers parked. For
  /// an XY mount: the stow position, pointing at the zenith.
  AxisPositions rest_at_secondary() const;
  /// Every axis where `receiver` needs it at elevation `el` [rad]: a Cassegrain feed's readings with the
  /// receivers parked, or a primary-focus receiver's YP, ZP with the mirror parked. Checked.
  AxisPositions positions_for(const subreflector::ReceiverTrack& receiver, double el) const;
  /// True when the receivers are lowered below the retracted height (the primary focus is in use); false for
  /// a positioner without receivers.
  bool at_primary(const AxisPositions& p) const;

 private:
  PositionerDescription d_;
  std::optional<subreflector::Subreflector> s_;
  std::optional<xy::XyMount> xy_;
  std::vector<subreflector::ReceiverTrack> r_;
  drives::DriveSet drives_;
  std::vector<int> sub_axes_;
  int yp_ = -1, zp_ = -1, ay_ = -1;
};

}  // namespace dishmotion::operations
