#pragma once
/// @file
/// Time-domain simulation of one actuator with its drive model (spec operations.md, Motion; drives.md §3):
/// a motion profile becomes motor speed, torque, current and winding temperature over time; and the stop
/// from the pre-limit switch (reaction time at speed, then braking at full current, no ramp), shown to end
/// before the final limit.
///
/// Torque at the motor shaft, signed (positive drives a positive stroke):
///   τ = J·α + sign(ω)·T_v(|ω|) + τ_load,
/// J the motor's inertia plus the reflected one (check 2), T_v the viscous friction at the oil (ambient)
/// temperature (check 3), and τ_load from the load's force f(E) at the elevation E (positive opposing a
/// positive stroke): the motor supplies F = f at the nut; when F·v ≥ 0 it drives the load, τ_load =
/// F·k/(η_screw·η_reducer); when the load drives, τ_load = F·k·η_screw·η_reverse (η_reverse ≤ 0 for a
/// self-locking gear, which the motor must then drive through). At rest the motor holds F·k·η_s·η_r, nothing
/// with a self-locking gear. Winding temperature: the first-order model of thermal.hpp driven by the
/// instantaneous τ², exact over each step.

#include <vector>

#include "dishmotion/drives/drivetrain.hpp"
#include "dishmotion/motion/profile.hpp"

namespace dishmotion::drives {

struct SimulationSample {
  double time = 0.0;          ///< [s]
  double position = 0.0;      ///< actuator stroke [m]
  double velocity = 0.0;      ///< [m/s]
  double acceleration = 0.0;  ///< [m/s²]
  double motor_speed = 0.0;   ///< [rad/s]
  double torque = 0.0;        ///< [N·m]
  double current = 0.0;       ///< [A]
  double temperature = 0.0;   ///< winding [K]
};

struct Simulation {
  std::vector<SimulationSample> samples;
  double peak_torque = 0.0;       ///< largest |τ| [N·m]
  double rms_torque = 0.0;        ///< over the run [N·m]
  double peak_current = 0.0;      ///< [A]
  double current_limit = 0.0;     ///< min(drive, motor) peak current [A]
  double peak_motor_speed = 0.0;  ///< [rad/s]
  double max_temperature = 0.0;   ///< [K]
  bool within_limits = false;  ///< peak current ≤ limit, speed ≤ motor maximum, temperature ≤ its maximum
};

/// One actuator following `profile` (a rest-to-rest move of profile.distance()) from `start` [m] in the
/// direction `direction` (+1 or −1), at elevation `elevation` [rad] and ambient [K], sampled every `step` [s]
/// and held at rest for `hold` [s] after it; the winding starts at `initial_temperature` [K] (the ambient if
/// not finite). Throws InputError for an invalid actuator, step ≤ 0 or hold < 0.
Simulation simulate(const Actuator& a, const motion::ScalarProfile& profile, double start, int direction,
                    double elevation, double ambient, double step, double hold = 0.0,
                    double initial_temperature = -1.0);

/// The stop from the pre-limit switch at stroke speed `speed` [m/s]: the drive reacts after
/// limits.reaction_time, then brakes at full current (min of the drive's and the motor's peak torque), the
/// friction helping and the load at its worst (overhauling, the reverse efficiency applying; helping with a
/// self-locking gear). Integrated in time (RK4, `step` [s]).
struct PreLimitStop {
  double speed = 0.0;              ///< at the switch [m/s]
  double reaction_distance = 0.0;  ///< [m]
  double braking_distance = 0.0;   ///< [m]
  double distance = 0.0;           ///< total from the switch [m]
  double time = 0.0;               ///< to standstill [s]
  double braking_torque = 0.0;     ///< [N·m]
  double gap = 0.0;                ///< pre-limit to final limit [m]
  bool stops_before_final_limit = false;
  std::vector<SimulationSample> samples;  ///< from the switch (t = 0) to standstill
};
PreLimitStop prelimit_stop(const Actuator& a, double speed, double ambient, double step = 1e-4);

}  // namespace dishmotion::drives
