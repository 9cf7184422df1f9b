#include "dishmotion/drives/drivetrain.hpp"
#include "dishmotion/core/units.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "dishmotion/core/error.hpp"
#include "dishmotion/core/range.hpp"

namespace dishmotion::drives {
namespace {

// The messages are built only when a check fails: validation runs once per motor in a selection.
void finite(std::string_view who, const char* field, double v) {
  if (!std::isfinite(v)) throw InputError(fmt::format("{}: {} = {}: not a finite number", who, field, v));
}
void positive(std::string_view who, const char* field, double v) {
  finite(who, field, v);
  if (!(v > 0)) throw InputError(fmt::format("{}: {} = {}: must be > 0", who, field, v));
}
void non_negative(std::string_view who, const char* field, double v) {
  finite(who, field, v);
  if (v < 0) throw InputError(fmt::format("{}: {} = {}: must not be negative", who, field, v));
}
void efficiency(std::string_view who, const char* field, double v) {
  finite(who, field, v);
  if (!(v > 0 && v <= 1))
    throw InputError(fmt::format("{}: {} = {}: an efficiency lies in (0, 1]", who, field, v));
}

}  // namespace

double load_force(const Load& l, double e) {
  constexpr double kG = 9.80665;  // standard gravity [m/s²]
  return l.external_force + l.mass * kG * (l.gravity_sin * std::sin(e) + l.gravity_cos * std::cos(e));
}

double worst_load_force(const Load& l) {
  double worst = std::max(std::abs(load_force(l, l.elevation_min)), std::abs(load_force(l, l.elevation_max)));
  const double e_star = std::atan2(l.gravity_sin, l.gravity_cos);  // extremum of s·sin E + c·cos E
  for (double e : {e_star, e_star + units::kPi, e_star - units::kPi})
    if (e > l.elevation_min && e < l.elevation_max) worst = std::max(worst, std::abs(load_force(l, e)));
  return worst;
}

void check_ambient(double ambient) {
  constexpr double kLowest = units::celsius_to_kelvin(-100.0), kHighest = units::celsius_to_kelvin(150.0);
  if (!(ambient >= kLowest && ambient <= kHighest))
    throw InputError(
        fmt::format("ambient = {} °C: must lie in [-100, 150] °C", units::kelvin_to_celsius(ambient)));
}

double transmission(const Actuator& a) { return a.screw.lead / (2.0 * units::kPi * a.reducer.ratio); }

double reflected_inertia(const Actuator& a) {
  const double i = a.reducer.ratio, k = transmission(a);
  return a.reducer.inertia + a.screw.inertia / (i * i) + a.load.mass * k * k;
}

double braking_torque(const Actuator& a, const Motor& m) {
  return std::min(m.torque_constant * std::min(a.drive.peak_current, m.peak_current), m.peak_torque);
}

void validate(const Motor& m) {
  const std::string who = "motor '" + m.name + "'";
  positive(who, "torque constant", m.torque_constant);
  positive(who, "back-EMF constant", m.back_emf_constant);
  positive(who, "resistance", m.resistance);
  non_negative(who, "inductance", m.inductance);
  positive(who, "rotor inertia", m.rotor_inertia);
  positive(who, "continuous torque", m.continuous_torque);
  positive(who, "peak torque", m.peak_torque);
  positive(who, "continuous current", m.continuous_current);
  positive(who, "peak current", m.peak_current);
  positive(who, "maximum speed", m.max_speed);
  positive(who, "rated temperature rise", m.rated_temperature_rise);
  positive(who, "rated ambient", m.rated_ambient);
  positive(who, "thermal time constant", m.thermal_time_constant);
  positive(who, "maximum winding temperature", m.max_winding_temperature);
  if (m.peak_torque < m.continuous_torque)
    throw InputError(fmt::format("{}: peak torque {} N·m is below the continuous torque {} N·m", who,
                                 m.peak_torque, m.continuous_torque));
}

void validate(const Actuator& a) {
  validate(a.motor);
  const std::string who = "actuator '" + a.name + "'";
  positive(who, "reducer ratio", a.reducer.ratio);
  efficiency(who, "reducer efficiency", a.reducer.efficiency);
  finite(who, "reducer reverse efficiency", a.reducer.reverse_efficiency);
  if (a.reducer.reverse_efficiency > 1)
    throw InputError(
        fmt::format("{}: reducer reverse efficiency = {}: above one", who, a.reducer.reverse_efficiency));
  if (a.reducer.self_locking != (a.reducer.reverse_efficiency <= 0))
    throw InputError(
        fmt::format("{}: self_locking = {} contradicts the reverse efficiency {} (a self-locking gear "
                    "has a reverse efficiency <= 0)",
                    who, a.reducer.self_locking, a.reducer.reverse_efficiency));
  non_negative(who, "reducer inertia", a.reducer.inertia);
  positive(who, "screw lead", a.screw.lead);
  efficiency(who, "screw efficiency", a.screw.efficiency);
  non_negative(who, "screw inertia", a.screw.inertia);
  non_negative(who, "moving mass", a.load.mass);
  finite(who, "external force", a.load.external_force);
  finite(who, "gravity_sin", a.load.gravity_sin);
  finite(who, "gravity_cos", a.load.gravity_cos);
  positive(who, "drive peak current", a.drive.peak_current);
  positive(who, "drive bus voltage", a.drive.bus_voltage);
  non_negative(who, "limit switch gap", a.limits.gap);
  non_negative(who, "reaction time", a.limits.reaction_time);
  non_negative(who, "friction c0", a.friction.c0);
  non_negative(who, "friction c1", a.friction.c1);
  non_negative(who, "friction c2", a.friction.c2);
  positive(who, "friction reference temperature", a.friction.reference_temperature);
  non_negative(who, "viscosity exponent", a.friction_model.viscosity_exponent);
  non_negative(who, "encoder counts", a.encoder_counts);
  positive(who, "maximum inertia ratio", a.max_inertia_ratio);
}

}  // namespace dishmotion::drives
