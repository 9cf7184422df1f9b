#include "dishmotion/drives/checks.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "dishmotion/drives/thermal.hpp"

namespace dishmotion::drives {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// The largest |F(E)| of F(E) = F_ext + m·g·(s·sin E + c·cos E) over [E_min, E_max].
Check make(std::string_view name, double value, double limit, std::string_view unit,
           std::string_view compares) {
  Check c{name, value, limit, unit, 0.0, false, compares};
  c.margin = std::isfinite(value) ? (limit - value) / limit : -kInf;
  c.pass = c.margin >= 0.0;
  return c;
}

}  // namespace

ActuatorReport verify(const Actuator& a, const MotionCycle& c, double ambient) {
  validate(a);
  return verify_with_motor(a, a.motor, c, ambient);
}

ActuatorReport verify_with_motor(const Actuator& a, const Motor& m, const MotionCycle& c, double ambient) {
  check_ambient(ambient);
  const MoveTiming mt = timing(c);
  ActuatorReport r;
  r.actuator = a.name;
  r.motor = m.name;
  r.duty = c.duty;
  r.ambient = ambient;
  r.move_time = mt.move_time;
  r.cycle_time = mt.cycle_time;

  const double i = a.reducer.ratio;
  const double k = transmission(a);  // [m/rad] of motor
  // 1. External load at the motor, both directions, worst elevation.
  const double force = worst_load_force(a.load);
  const double eta_f = a.screw.efficiency * a.reducer.efficiency;
  const double eta_r = a.screw.efficiency * a.reducer.reverse_efficiency;  // ≤ 0 when self-locking
  const double t_res = force * k / eta_f;                                  // load opposing the motion
  const double t_asst =
      -force * k * eta_r;  // load driving it: < 0 (overhauling), ≥ 0 with a self-locking gear
  const double t_hold = a.reducer.self_locking ? 0.0 : force * k * std::max(0.0, eta_r);
  r.load_torque_resisting = t_res;
  r.load_torque_assisting = t_asst;

  // 2. Acceleration: J = J_motor + J_reducer + J_screw/i² + m·k².
  r.reflected_inertia = reflected_inertia(a);
  const double j_total = m.rotor_inertia + r.reflected_inertia;
  const double w_pk = mt.peak_speed / k, w_dot = c.acceleration / k;
  const double t_acc = j_total * w_dot;

  // 3. Viscous friction at the oil (ambient) temperature.
  const ViscousFriction fr = at_temperature(a.friction, a.friction_model, ambient);
  const double tv_pk = fr.torque(w_pk), tv_mid = fr.torque(0.5 * w_pk), tv_0 = fr.c0;

  // 4. Torque per segment, for a move against the load (out) and with it (back).
  double peak = 0.0, sum_sq_cycle = 0.0, rms_move_worst = 0.0, run_worst = 0.0, peak_power = 0.0;
  r.segments.reserve(8);
  for (int dir = 0; dir < 2; ++dir) {
    const double tl = dir == 0 ? t_res : t_asst;
    const double acc_pk = t_acc + tv_pk + tl;
    const double dec_pk = std::max(std::abs(-t_acc + tv_0 + tl), std::abs(-t_acc + tv_pk + tl));
    const double run = tv_pk + tl;
    peak = std::max({peak, std::abs(acc_pk), dec_pk, std::abs(run), t_hold});
    peak_power = std::max(peak_power, std::max(std::abs(acc_pk), std::abs(run)) * w_pk);
    // rms: the friction along a ramp averaged as its value at half speed.
    const double acc_rms = t_acc + tv_mid + tl, dec_rms = -t_acc + tv_mid + tl;
    const double sq = (acc_rms * acc_rms + dec_rms * dec_rms) * mt.accel_time + run * run * mt.run_time;
    rms_move_worst = std::max(rms_move_worst, std::sqrt(sq / mt.move_time));
    run_worst = std::max(run_worst, std::abs(run));
    sum_sq_cycle += sq + t_hold * t_hold * c.dwell;
    if (c.duty == DutyType::kS5 || dir == 0) {
      r.segments.push_back({dir == 0 ? "accelerate against the load" : "accelerate with the load",
                            mt.accel_time, acc_pk, w_pk});
      if (mt.run_time > 0)
        r.segments.push_back(
            {dir == 0 ? "run against the load" : "run with the load", mt.run_time, run, w_pk});
      r.segments.push_back({dir == 0 ? "decelerate against the load" : "decelerate with the load",
                            mt.accel_time, dec_pk, 0.0});
      if (c.dwell > 0) r.segments.push_back({"rest", c.dwell, t_hold, 0.0});
    }
  }

  // 7. rms torque: S5 over the cycle (out and back), S2 over the move, S1 running.
  double rms = 0.0, rms_limit = m.continuous_torque;
  switch (c.duty) {
    case DutyType::kS5:
      rms = std::sqrt(sum_sq_cycle / mt.cycle_time);
      break;
    case DutyType::kS2:
      rms = rms_move_worst;
      // The torque that reaches the rated rise in one move from cold, capped by the peak torque.
      rms_limit =
          std::min(m.peak_torque,
                   m.continuous_torque / std::sqrt(-std::expm1(-mt.move_time / m.thermal_time_constant)));
      break;
    case DutyType::kS1:
      rms = run_worst;
      break;
  }
  r.rms_torque = rms;

  // 8. Current.
  const double i_pk = peak / m.torque_constant;
  const double i_limit = std::min(a.drive.peak_current, m.peak_current);
  r.peak_power = peak_power;

  // 9. Braking from the pre-limit at full current (no ramp), friction helping, an overhauling load not:
  // d = v·t_r + k·J·∫₀^ω ω/T_b(ω) dω with T_b = T_brake + T_v(ω) + T_assisting.
  const double t_brake = braking_torque(a, m);
  double rot = 0.0;
  {
    constexpr int n = 32;  // Simpson, even
    const double h = w_pk / n;
    bool stops = true;
    for (int s = 0; s <= n && stops; ++s) {
      const double w = s * h, tb = t_brake + fr.torque(w) + t_asst;
      if (!(tb > 0))
        stops = false;
      else
        rot += (s == 0 || s == n ? 1.0 : (s % 2 ? 4.0 : 2.0)) * w / tb;
    }
    rot = stops ? rot * h / 3.0 * j_total : kInf;
  }
  r.braking_distance = mt.peak_speed * a.limits.reaction_time + k * rot;
  r.supply_voltage = m.back_emf_constant * w_pk + m.resistance * i_pk;
  r.bus_voltage = a.drive.bus_voltage;

  // 10. Temperature.
  const double steady = steady_rise(rms, m.continuous_torque, m.rated_temperature_rise);
  const double rise =
      c.duty == DutyType::kS2 ? rise_after(steady, mt.move_time, m.thermal_time_constant) : steady;
  r.max_temperature = ambient + rise;
  r.overload_time = overload_time(rms / m.continuous_torque, m.thermal_time_constant);
  r.linear_resolution = a.encoder_counts > 0 ? a.screw.lead / (i * a.encoder_counts) : 0.0;

  auto& ch = r.checks;
  ch[0] = make("load_torque", std::max(t_res, std::abs(t_asst)), m.continuous_torque, "N·m",
               "external load at the motor, worst direction and elevation, against the continuous torque");
  ch[1] = make("acceleration_torque", t_acc, m.peak_torque, "N·m",
               "(J_motor + J_reflected)·dω/dt against the peak torque");
  ch[2] = make("viscous_friction_torque", tv_pk, m.continuous_torque, "N·m",
               "c0 + c1·ω + c2·ω² at peak speed and ambient oil temperature against the continuous torque");
  ch[3] = make("peak_torque", peak, m.peak_torque, "N·m",
               "largest total torque of any segment against the peak torque");
  ch[4] = make("motor_speed", w_pk, m.max_speed, "rad/s",
               "motor speed at the peak linear speed against the maximum");
  ch[5] = make("inertia_ratio", r.reflected_inertia / m.rotor_inertia, a.max_inertia_ratio, "1",
               "reflected load inertia over rotor inertia against the configured limit");
  ch[6] = make("rms_torque", rms, rms_limit, "N·m",
               c.duty == DutyType::kS2
                   ? "rms over the move against the torque that reaches the rated rise in one move"
               : c.duty == DutyType::kS5 ? "rms over the cycle against the continuous torque"
                                         : "running torque against the continuous torque");
  ch[7] = make("peak_current", i_pk, i_limit, "A",
               "peak torque over K_t against the smaller of drive and motor peak");
  ch[8] = make("braking_distance", r.braking_distance, a.limits.gap, "m",
               "distance from the pre-limit, braking at full current, against the gap to the final limit; "
               "and K_e·ω + R·I against the bus voltage");
  {
    const double v_margin = (a.drive.bus_voltage - r.supply_voltage) / a.drive.bus_voltage;
    ch[8].margin = std::min(ch[8].margin, v_margin);
    ch[8].pass = ch[8].margin >= 0;
  }
  ch[9] = make("max_temperature", r.max_temperature, m.max_winding_temperature, "K",
               "ambient + ΔT_nom·(T_rms/T_cont)² (S2: reached in one move) against the winding limit");
  // The margin of a temperature is of the rise that is left: (T_limit − T)/(T_limit − ambient).
  ch[9].margin = (m.max_winding_temperature - r.max_temperature) / (m.max_winding_temperature - ambient);
  ch[9].pass = ch[9].margin >= 0;
  r.pass = true;
  for (const Check& x : ch)
    if (!x.pass) {
      r.pass = false;
      r.first_failure = x.name;
      break;
    }
  return r;
}

}  // namespace dishmotion::drives
