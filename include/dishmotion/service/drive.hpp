#pragma once
/// @file
/// The drive interface of the service (spec service.md §1): enable, disable, reset, a set point, and the
/// readings (position, speed, current, torque, winding temperature, limit switches, status); and the embedded
/// simulated drive, built on the library's drive model (drives/drivetrain.hpp): the motor with its torque
/// limit, the reducer and screw, viscous friction at the oil temperature, the load's force at the
/// elevation, the first-order thermal model, and the pre-limit and final limit switches with the braking of
/// drives/simulation.hpp's pre-limit stop.
///
/// The simulated axis is a rigid body at the motor shaft (inertia J = motor + reflected), driven by a
/// position loop with velocity and acceleration feed-forward: demanded torque
///   τ = J·(a_d + k_v·(v_d − v) + k_p·(x_d − x))/k + friction + load,
/// limited to ±τ_max = K_t·min(drive, motor peak current), so that the following error, the current and the
/// winding temperature are those of the real drivetrain, not zero. Integrated in sub-steps of ≤ 2.5 ms
/// (semi-implicit Euler; the position loop's 5 Hz bandwidth is far below the 400 Hz sub-step rate).
///
/// No call allocates: the control loop calls every function here at each period.
#include <cstdint>
#include <string_view>

#include "dishmotion/drives/drive_set.hpp"
#include "dishmotion/operations/positioner.hpp"

namespace dishmotion::service {

enum class DriveStatus : std::uint8_t { kDisabled, kEnabled, kFault, kLinkLost };
std::string_view to_string(DriveStatus s);

/// The faults a simulated drive can be given (simulate_fault).
enum class FaultKind : std::uint8_t {
  kDriveFault,
  kEncoderFreeze,
  kOvertemperature,
  kStuck,
  kPrelimit,
  kEmergencyStop,
  kLinkLoss,
};
inline constexpr int kFaultKinds = 7;
std::string_view to_string(FaultKind k);
/// The kind named `name` ("drive_fault", …); false when there is none.
bool parse_fault_kind(std::string_view name, FaultKind& out);

struct LimitSwitches {
  bool prelimit_negative = false, prelimit_positive = false;
  bool final_negative = false, final_positive = false;
  bool any() const { return prelimit_negative || prelimit_positive || final_negative || final_positive; }
};

struct DriveReading {
  double position = 0.0;     ///< encoder [m]
  double speed = 0.0;        ///< [m/s]
  double current = 0.0;      ///< motor [A]
  double torque = 0.0;       ///< at the motor shaft [N·m]
  double temperature = 0.0;  ///< winding [K]
  LimitSwitches limits;
  DriveStatus status = DriveStatus::kDisabled;
};

/// Where an axis's limit switches are, in its position [m]: the pre-limits (the drive brakes to rest) and the
/// final limits (power cut, fault latched), below and above the software stroke.
struct SwitchPositions {
  double prelimit_lower = 0.0, prelimit_upper = 0.0;
  double final_lower = 0.0, final_upper = 0.0;
};

/// Where an axis's switches are mounted: the pre-limits kPrelimitMargin beyond the software stroke, the final
/// limits the actuator's gap beyond them. ASSUMPTION (the report places the switches but gives no offsets).
/// The simulated drives have them there, and the simulated HAL plant (packaging/hal/).
inline constexpr double kPrelimitMargin = 2e-3;  ///< [m]
SwitchPositions switch_positions(const operations::Axis& axis, const drives::Actuator& actuator);

/// One axis's drive (the simulated one below). The control loop does not call it: it drives a set of axes
/// through hardware.hpp's Hardware, whose simulated back-end holds one SimulatedDrive per axis.
class Drive {
 public:
  virtual ~Drive() = default;
  virtual void enable() = 0;
  virtual void disable() = 0;  ///< power off, brake applied
  virtual void reset() = 0;    ///< clears a latched drive fault whose cause is gone
  /// The position loop's set point at this period: position [m], velocity [m/s], acceleration [m/s²].
  virtual void set_point(double position, double velocity, double acceleration) = 0;
  /// Advances to time `now` [s] (the simulation integrates; a real drive does nothing).
  virtual void advance(double now) = 0;
  virtual DriveReading read() const = 0;
  /// Where its switches are (a real drive: from its configuration, as mounted). Constant.
  virtual SwitchPositions switches() const = 0;
};

/// A simulated axis (see the file comment).
class SimulatedDrive final : public Drive {
 public:
  /// `axis` and its drive from the positioner; starts at `position` [m] at rest, winding at the ambient [K];
  /// the elevation [rad] sets the load's force and may be changed.
  SimulatedDrive(const operations::Axis& axis, const drives::Actuator& actuator, double position,
                 double ambient, double now);
  void enable() override;
  void disable() override;
  void reset() override;
  void set_point(double position, double velocity, double acceleration) override;
  void advance(double now) override;
  DriveReading read() const override;
  SwitchPositions switches() const override;

  void set_elevation(double e);
  /// The position advance() would reach in `dt` [s], changing nothing: a waiting control loop runs it to
  /// have the simulation's code and data in the cache when its period starts.
  double rehearse(double dt) const;
  /// Sets or clears a simulated fault (emergency stop is the service's, not a drive's).
  void simulate(FaultKind kind, bool on);
  bool fault_active(FaultKind kind) const { return (faults_ >> static_cast<int>(kind)) & 1U; }

 private:
  struct Motion {  // what a sub-step changes
    double x, v, torque, rise;
    bool latched;
  };
  void integrate(Motion& s, double dt, double decay) const;
  operations::Axis axis_;
  drives::Actuator a_;
  SwitchPositions sw_;  ///< where the switches are (constant: from the stroke, kPrelimitMargin and the gap)
  double k_ = 0.0, inertia_ = 0.0, tau_max_ = 0.0, eta_f_ = 1.0, eta_r_ = 1.0;
  drives::ViscousFriction friction_;
  double ambient_ = 0.0, force_ = 0.0, now_ = 0.0;
  double x_ = 0.0, v_ = 0.0, torque_ = 0.0, rise_ = 0.0, frozen_ = 0.0;
  double xd_ = 0.0, vd_ = 0.0, ad_ = 0.0;
  bool enabled_ = false, latched_ = false;
  std::uint32_t faults_ = 0;
};

}  // namespace dishmotion::service
