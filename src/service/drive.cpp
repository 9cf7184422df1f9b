#include "dishmotion/service/drive.hpp"

#include <algorithm>
#include <array>
#include <cmath>

#include "dishmotion/drives/simulation.hpp"

namespace dishmotion::service {
namespace {
constexpr std::array<std::string_view, kFaultKinds> kFaultNames = {
    "drive_fault", "encoder_freeze", "overtemperature", "stuck", "prelimit", "emergency_stop", "link_loss"};
constexpr double kBandwidth = 2 * units::kPi * 5.0;  // position loop [rad/s]
constexpr double kMaxSubstep =
    2.5e-3;  // [s]: ω·h = 0.08 for the 5 Hz loop, well inside semi-implicit Euler's stability
}  // namespace

std::string_view to_string(DriveStatus s) {
  switch (s) {
    case DriveStatus::kDisabled:
      return "disabled";
    case DriveStatus::kEnabled:
      return "enabled";
    case DriveStatus::kFault:
      return "fault";
    case DriveStatus::kLinkLost:
      return "link_lost";
  }
  return "?";
}

std::string_view to_string(FaultKind k) { return kFaultNames[static_cast<std::size_t>(k)]; }

bool parse_fault_kind(std::string_view name, FaultKind& out) {
  for (std::size_t i = 0; i < kFaultNames.size(); ++i)
    if (kFaultNames[i] == name) {
      out = static_cast<FaultKind>(i);
      return true;
    }
  return false;
}

SimulatedDrive::SimulatedDrive(const operations::Axis& axis, const drives::Actuator& actuator,
                               double position, double ambient, double now)
    : axis_(axis), a_(actuator), ambient_(ambient), now_(now), x_(position), xd_(position) {
  drives::validate(a_);
  drives::check_ambient(ambient);
  k_ = drives::transmission(a_);
  inertia_ = a_.motor.rotor_inertia + drives::reflected_inertia(a_);
  tau_max_ = drives::braking_torque(a_, a_.motor);
  eta_f_ = a_.screw.efficiency * a_.reducer.efficiency;
  eta_r_ = a_.screw.efficiency * a_.reducer.reverse_efficiency;
  friction_ = drives::at_temperature(a_.friction, a_.friction_model, ambient);
  set_elevation(units::kReferenceElevation);
  sw_ = switch_positions(axis_, a_);
}

SwitchPositions switch_positions(const operations::Axis& axis, const drives::Actuator& actuator) {
  const double pre = kPrelimitMargin, fin = pre + actuator.limits.gap;
  return {axis.stroke.lower - pre, axis.stroke.upper + pre, axis.stroke.lower - fin, axis.stroke.upper + fin};
}

void SimulatedDrive::set_elevation(double e) { force_ = drives::load_force(a_.load, e); }

void SimulatedDrive::enable() {
  if (!latched_ && !fault_active(FaultKind::kLinkLoss)) {
    enabled_ = true;
    xd_ = x_;
    vd_ = ad_ = 0.0;
  }
}
void SimulatedDrive::disable() { enabled_ = false; }
void SimulatedDrive::reset() {
  if (!fault_active(FaultKind::kDriveFault) && !fault_active(FaultKind::kOvertemperature)) latched_ = false;
}

void SimulatedDrive::set_point(double position, double velocity, double acceleration) {
  if (fault_active(FaultKind::kLinkLoss)) return;  // the command never arrives
  xd_ = position;
  vd_ = velocity;
  ad_ = acceleration;
}

void SimulatedDrive::simulate(FaultKind kind, bool on) {
  const std::uint32_t bit = 1U << static_cast<int>(kind);
  if (on && kind == FaultKind::kEncoderFreeze && !fault_active(kind)) frozen_ = x_;
  faults_ = on ? (faults_ | bit) : (faults_ & ~bit);
  if (on && (kind == FaultKind::kDriveFault || kind == FaultKind::kOvertemperature)) latched_ = true;
}

void SimulatedDrive::integrate(Motion& s, double dt, double decay) const {
  const drives::Motor& m = a_.motor;
  const bool powered = enabled_ && !s.latched;
  const bool stuck = fault_active(FaultKind::kStuck);
  const double w = s.v / k_;  // motor speed [rad/s]
  // Load torque at the shaft (drives/simulation.hpp's convention): the motor supplies +force at the nut.
  double load;
  if (s.v == 0.0)
    load = a_.reducer.self_locking ? 0.0 : force_ * k_ * eta_r_;
  else if (force_ * s.v >= 0)
    load = force_ * k_ / eta_f_;
  else
    load = force_ * k_ * eta_r_;
  const double fr = s.v != 0.0 ? std::copysign(friction_.torque(w), s.v) : 0.0;
  double tau = 0.0;
  if (powered) {
    const double a_cmd = ad_ + 2 * kBandwidth * (vd_ - s.v) + kBandwidth * kBandwidth * (xd_ - s.x);
    tau = std::clamp(inertia_ * a_cmd / k_ + fr + load, -tau_max_, tau_max_);
  }
  if (stuck || (!powered && (a_.reducer.self_locking || s.v == 0.0))) {
    // Held: a jammed screw, or the brake (self-locking gear) with the power off: at rest at once.
    s.torque = powered ? tau : 0.0;
    s.v = 0.0;
  } else if (!powered) {
    // Brake: the drive's braking torque against the motion until rest (pre-limit stop, check 9).
    const double brake = drives::braking_torque(a_, m) + std::abs(fr);
    const double dv = brake / inertia_ * k_ * dt;
    s.v = std::abs(s.v) <= dv ? 0.0 : s.v - std::copysign(dv, s.v);
    s.torque = 0.0;
  } else {
    const double acc = (tau - fr - load) * k_ / inertia_;
    const double v_new = s.v + acc * dt;
    // Friction cannot reverse the motion within a step: stop at zero when the drive holds.
    s.v = (s.v != 0.0 && v_new * s.v < 0 && std::abs(tau - load) < std::abs(fr)) ? 0.0 : v_new;
    s.torque = tau;
  }
  s.x += s.v * dt;
  // Winding: first-order, exact over the step for a constant τ² (thermal.hpp).
  const double steady =
      m.rated_temperature_rise * s.torque * s.torque / (m.continuous_torque * m.continuous_torque);
  s.rise = steady + (s.rise - steady) * decay;  // decay = exp(−dt/τ), the same for every sub-step
  // The final limit switches cut the power and latch a fault.
  if (s.x <= sw_.final_lower || s.x >= sw_.final_upper) s.latched = true;
}

void SimulatedDrive::advance(double now) {
  double dt = now - now_;
  if (!(dt > 0)) return;
  now_ = now;
  const int n = std::max(1, static_cast<int>(std::ceil(dt / kMaxSubstep)));
  const double h = dt / n, decay = std::exp(-h / a_.motor.thermal_time_constant);
  Motion m{x_, v_, torque_, rise_, latched_};
  for (int i = 0; i < n && i < 100000; ++i) integrate(m, h, decay);
  x_ = m.x, v_ = m.v, torque_ = m.torque, rise_ = m.rise, latched_ = m.latched;
}

double SimulatedDrive::rehearse(double dt) const {
  if (!(dt > 0)) return x_;
  const int n = std::max(1, static_cast<int>(std::ceil(dt / kMaxSubstep)));
  const double h = dt / n, decay = std::exp(-h / a_.motor.thermal_time_constant);
  Motion m{x_, v_, torque_, rise_, latched_};
  for (int i = 0; i < n && i < 100000; ++i) integrate(m, h, decay);
  return m.x;
}

SwitchPositions SimulatedDrive::switches() const { return sw_; }

DriveReading SimulatedDrive::read() const {
  DriveReading r;
  const bool link = !fault_active(FaultKind::kLinkLoss);
  r.position = fault_active(FaultKind::kEncoderFreeze) ? frozen_ : x_;
  r.speed = fault_active(FaultKind::kEncoderFreeze) ? 0.0 : v_;
  r.torque = torque_;
  r.current = torque_ / a_.motor.torque_constant;
  r.temperature = ambient_ + rise_;
  if (fault_active(FaultKind::kOvertemperature)) r.temperature = a_.motor.max_winding_temperature + 5.0;
  r.limits.prelimit_negative = x_ <= sw_.prelimit_lower;
  r.limits.prelimit_positive = x_ >= sw_.prelimit_upper || fault_active(FaultKind::kPrelimit);
  r.limits.final_negative = x_ <= sw_.final_lower;
  r.limits.final_positive = x_ >= sw_.final_upper;
  r.status = !link      ? DriveStatus::kLinkLost
             : latched_ ? DriveStatus::kFault
             : enabled_ ? DriveStatus::kEnabled
                        : DriveStatus::kDisabled;
  return r;
}

}  // namespace dishmotion::service
