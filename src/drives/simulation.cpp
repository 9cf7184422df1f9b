#include "dishmotion/drives/simulation.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "dishmotion/core/error.hpp"
#include "dishmotion/core/range.hpp"

namespace dishmotion::drives {
Simulation simulate(const Actuator& a, const motion::ScalarProfile& profile, double start, int direction,
                    double elevation, double ambient, double step, double hold, double initial_temperature) {
  validate(a);
  if (direction != 1 && direction != -1)
    throw InputError(fmt::format("direction = {}: must be +1 or -1", direction));
  if (!(step > 0) || !std::isfinite(step) || !(hold >= 0) || !std::isfinite(hold))
    throw InputError(fmt::format("simulation: step {} s must be > 0 and hold {} s >= 0", step, hold));
  require_finite("start", start);
  require_within("elevation", elevation, Range{0.0, units::kPi / 2}, units::Quantity::kAngle, "range");
  check_ambient(ambient);
  const Motor& m = a.motor;
  const double k = transmission(a), j = m.rotor_inertia + reflected_inertia(a);
  const double eta_f = a.screw.efficiency * a.reducer.efficiency;
  const double eta_r = a.screw.efficiency * a.reducer.reverse_efficiency;
  const ViscousFriction fr = at_temperature(a.friction, a.friction_model, ambient);
  const double force = load_force(a.load, elevation);  // the motor supplies +force at the nut
  const double temp0 =
      std::isfinite(initial_temperature) && initial_temperature > 0 ? initial_temperature : ambient;

  Simulation out;
  out.current_limit = std::min(a.drive.peak_current, m.peak_current);
  const double end = profile.duration() + hold;
  const std::size_t n = checked_count("simulation samples", std::ceil(end / step) + 1, 10'000'000,
                                      "the duration over the step, plus one") -
                        1;
  out.samples.reserve(n + 1);
  double rise = temp0 - ambient, sum_sq = 0.0;
  for (std::size_t s = 0; s <= n; ++s) {
    const double t = std::min(static_cast<double>(s) * step, end);
    const motion::State st = profile.at(t);
    SimulationSample q;
    q.time = t;
    q.position = start + direction * st.position;
    q.velocity = direction * st.velocity;
    q.acceleration = direction * st.acceleration;
    q.motor_speed = q.velocity / k;
    const bool moving = q.velocity != 0.0;
    double load;
    if (!moving)
      load = a.reducer.self_locking ? 0.0 : force * k * eta_r;
    else if (force * q.velocity >= 0)
      load = force * k / eta_f;  // the motor drives the load
    else
      load = force * k * eta_r;  // the load drives (η_r ≤ 0: the motor drives through the locked gear)
    q.torque =
        j * q.acceleration / k + (moving ? std::copysign(fr.torque(q.motor_speed), q.velocity) : 0.0) + load;
    q.current = q.torque / m.torque_constant;
    if (s > 0) {
      const double dt = t - out.samples.back().time;
      const double tau2 = 0.5 * (q.torque * q.torque + out.samples.back().torque * out.samples.back().torque);
      sum_sq += tau2 * dt;
      const double steady = m.rated_temperature_rise * tau2 / (m.continuous_torque * m.continuous_torque);
      rise = steady + (rise - steady) * std::exp(-dt / m.thermal_time_constant);
    }
    q.temperature = ambient + rise;
    out.peak_torque = std::max(out.peak_torque, std::abs(q.torque));
    out.peak_current = std::max(out.peak_current, std::abs(q.current));
    out.peak_motor_speed = std::max(out.peak_motor_speed, std::abs(q.motor_speed));
    out.max_temperature = std::max(out.max_temperature, q.temperature);
    out.samples.push_back(q);
  }
  out.rms_torque = end > 0 ? std::sqrt(sum_sq / end) : out.peak_torque;
  out.within_limits = out.peak_current <= out.current_limit && out.peak_motor_speed <= m.max_speed &&
                      out.max_temperature <= m.max_winding_temperature;
  return out;
}

PreLimitStop prelimit_stop(const Actuator& a, double speed, double ambient, double step) {
  validate(a);
  if (!(speed > 0) || !std::isfinite(speed) || !(step > 0))
    throw InputError(fmt::format("pre-limit stop: speed {} m/s and step {} s must be > 0", speed, step));
  check_ambient(ambient);
  const Motor& m = a.motor;
  const double k = transmission(a), j = m.rotor_inertia + reflected_inertia(a);
  const ViscousFriction fr = at_temperature(a.friction, a.friction_model, ambient);
  const double force = worst_load_force(a.load);
  const double assist = -force * k * a.screw.efficiency * a.reducer.reverse_efficiency;  // < 0 overhauling
  PreLimitStop out;
  out.speed = speed;
  out.gap = a.limits.gap;
  out.braking_torque = braking_torque(a, m);
  out.reaction_distance = speed * a.limits.reaction_time;
  // Deceleration of the motor [rad/s²] at speed ω ≥ 0.
  auto decel = [&](double w) { return (out.braking_torque + fr.torque(w) + assist) / j; };
  if (!(decel(0.0) > 0) || !(decel(speed / k) > 0)) {
    out.braking_distance = out.distance = out.time = std::numeric_limits<double>::infinity();
    return out;  // the load overpowers the brake: it never stops
  }
  auto push = [&](double t, double x, double w, double alpha, double torque) {
    SimulationSample q;
    q.time = t;
    q.position = x;
    q.velocity = w * k;
    q.acceleration = alpha * k;
    q.motor_speed = w;
    q.torque = torque;
    q.current = torque / m.torque_constant;
    q.temperature = ambient;
    out.samples.push_back(q);
  };
  // Reaction: at speed, under the drive's last command (friction and load balanced: no acceleration).
  const double w0 = speed / k;
  push(0.0, 0.0, w0, 0.0, fr.torque(w0) - assist);
  double t = a.limits.reaction_time, x = out.reaction_distance, w = w0;
  push(t, x, w, 0.0, fr.torque(w0) - assist);
  // Braking, RK4 on (x, ω); the last step is cut where ω reaches zero.
  while (w > 0) {
    const double k1w = -decel(w), k1x = w;
    const double w2 = std::max(0.0, w + 0.5 * step * k1w);
    const double k2w = -decel(w2), k2x = w2;
    const double w3 = std::max(0.0, w + 0.5 * step * k2w);
    const double k3w = -decel(w3), k3x = w3;
    const double w4 = std::max(0.0, w + step * k3w);
    const double k4w = -decel(w4), k4x = w4;
    double dw = step / 6 * (k1w + 2 * k2w + 2 * k3w + k4w), dx = step / 6 * (k1x + 2 * k2x + 2 * k3x + k4x);
    double h = step;
    if (w + dw <= 0) {
      // Final fraction of a step: constant deceleration over the small remainder.
      const double d = decel(w);
      h = w / d;
      dw = -w;
      dx = 0.5 * w * h;
    }
    t += h;
    x += dx * k;
    w += dw;
    push(t, x, w, -decel(w), -out.braking_torque);
  }
  out.time = t;
  out.distance = x;
  out.braking_distance = x - out.reaction_distance;
  out.stops_before_final_limit = out.distance < out.gap;
  return out;
}

}  // namespace dishmotion::drives
