#pragma once
/// @file
/// The drivetrain of a linear actuator as its user describes it (spec drives.md §3): brushless motor →
/// reducer (worm gear, epicyclic or spur) → screw → load, driven by a servo drive, with pre-limit and
/// final-limit switches. SI units throughout: N·m, A, V, Ω, H, kg·m², rad/s, m, kg, N, K, s.
///
/// Constant convention (stated once, used everywhere): K_t [N·m/A] and K_e [V·s/rad] refer to the same
/// equivalent DC circuit, so that electrical power K_e·ω·I equals mechanical power T·ω and K_t = K_e; R [Ω]
/// and L [H] are those of that circuit (for a sinusoidal motor: line-to-line values with currents in A rms
/// scaled accordingly). The catalogue in presets/ follows it.

#include <string>

#include "dishmotion/core/units.hpp"
#include "dishmotion/drives/friction.hpp"

namespace dishmotion::drives {

struct Motor {
  std::string name;
  double torque_constant = 0.0;                    ///< K_t [N·m/A]
  double back_emf_constant = 0.0;                  ///< K_e [V·s/rad]
  double resistance = 0.0;                         ///< R [Ω]
  double inductance = 0.0;                         ///< L [H]
  double rotor_inertia = 0.0;                      ///< [kg·m²]
  double continuous_torque = 0.0;                  ///< at the rated temperature rise [N·m]
  double peak_torque = 0.0;                        ///< [N·m]
  double continuous_current = 0.0;                 ///< [A]
  double peak_current = 0.0;                       ///< [A]
  double max_speed = 0.0;                          ///< [rad/s]
  double rated_temperature_rise = 105.0;           ///< ΔT_nom at continuous torque [K]
  double rated_ambient = units::kStandardAmbient;  ///< ambient of the rating [K]
  double thermal_time_constant = 1800.0;           ///< τ [s]
  double max_winding_temperature = 393.15;         ///< what the user accepts [K]
};

enum class ReducerKind { kWormGear, kEpicyclic, kSpur };

struct Reducer {
  ReducerKind kind = ReducerKind::kWormGear;
  double ratio = 1.0;               ///< i = motor speed / screw speed
  double efficiency = 1.0;          ///< forward, motor driving (0, 1]
  double reverse_efficiency = 1.0;  ///< load driving the motor; ≤ 0 for a self-locking gear
  double inertia = 0.0;             ///< at the motor shaft [kg·m²]
  bool self_locking = false;        ///< a load cannot drive the motor (requires reverse_efficiency ≤ 0)
};

struct Screw {
  double lead = 0.005;      ///< travel per screw turn [m]
  double efficiency = 0.9;  ///< (0, 1]
  double inertia = 0.0;     ///< [kg·m²]
};

/// What the actuator moves. Gravity's component along the axis changes as the antenna tilts:
/// F_g(E) = m·g·(gravity_sin·sin E + gravity_cos·cos E) for elevations E in [elevation_min, elevation_max];
/// the checks take the worst. Positive forces oppose positive strokes.
struct Load {
  double mass = 0.0;            ///< [kg]
  double external_force = 0.0;  ///< constant force opposing positive strokes [N]
  double gravity_sin = 0.0;
  double gravity_cos = 0.0;
  double elevation_min = 0.0;                 ///< [rad]
  double elevation_max = 1.5707963267948966;  ///< [rad]
};

struct Drive {
  double peak_current = 0.0;  ///< [A]
  double bus_voltage = 0.0;   ///< [V]
};

struct LimitSwitches {
  double gap = 0.0;            ///< from the pre-limit to the final limit [m]
  double reaction_time = 0.0;  ///< before the drive brakes [s]
};

/// One actuator: its drivetrain, friction, and the limits its checks use.
struct Actuator {
  std::string name;
  Motor motor;
  Reducer reducer;
  Screw screw;
  Load load;
  Drive drive;
  LimitSwitches limits;
  ViscousFriction friction;  ///< at friction.reference_temperature
  FrictionTemperatureModel friction_model;
  double encoder_counts = 0.0;      ///< per motor turn (for the linear resolution)
  double max_inertia_ratio = 10.0;  ///< reflected load inertia / motor inertia
};

/// The load's force along the axis at elevation `e` [rad], positive opposing a positive stroke [N].
double load_force(const Load& l, double e);
/// Its largest magnitude over the load's elevation range [N] (what the checks take).
double worst_load_force(const Load& l);

/// [m] of stroke per [rad] of motor: p/(2π·i).
double transmission(const Actuator& a);
/// The load's inertia at the motor shaft (check 2): J_reducer + J_screw/i² + m·k² [kg·m²].
double reflected_inertia(const Actuator& a);
/// The torque the drive brakes with from the pre-limit switch (check 9): K_t times the smaller of the drive's
/// and the motor's peak current, at most the motor's peak torque [N·m].
double braking_torque(const Actuator& a, const Motor& m);

/// Throws InputError naming the field for a negative inertia, an efficiency outside (0, 1], a non-finite
/// value, a self-locking flag that contradicts the reverse efficiency, or a missing (zero) constant.
void validate(const Actuator& a);
/// The ambient (and oil) temperature a drive can work in: InputError unless within [−100, 150] °C (a NaN, or
/// a temperature below absolute zero, among them), naming the value in °C.
void check_ambient(double ambient);
void validate(const Motor& m);

}  // namespace dishmotion::drives
