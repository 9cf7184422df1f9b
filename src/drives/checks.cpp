#include "dishmotion/drives/checks.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "dishmotion/drives/thermal.hpp"

namespace dishmotion::drives {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

Check make(std::string_view name, double value, double limit, std::string_view unit,
           std::string_view compares) {
  Check c{name, value, limit, unit, 0.0, false, compares};
  c.margin = std::isfinite(value) ? (limit - value) / limit : -kInf;
  c.pass = c.margin >= 0.0;
  return c;
}

// What every check reads: the drivetrain reduced to the motor shaft for this motor, cycle and ambient.
struct AtTheShaft {
  const Actuator& a;
  const Motor& m;
  const MotionCycle& c;
  MoveTiming mt;
  double ambient;
  double k;            // transmission [m/rad of motor]
  double t_res;        // load opposing the motion [N·m]
  double t_asst;       // load driving it: < 0 overhauling, ≥ 0 with a self-locking gear [N·m]
  double t_hold;       // holding the load at rest [N·m]
  double j_total;      // rotor + reflected inertia [kg·m²]
  double w_pk;         // motor speed at the peak linear speed [rad/s]
  double t_acc;        // J·dω/dt [N·m]
  ViscousFriction fr;  // at the oil (ambient) temperature
};

AtTheShaft at_the_shaft(const Actuator& a, const Motor& m, const MotionCycle& c, double ambient,
                        ActuatorReport& r) {
  AtTheShaft s{a,
               m,
               c,
               timing(c),
               ambient,
               transmission(a),
               0,
               0,
               0,
               0,
               0,
               0,
               at_temperature(a.friction, a.friction_model, ambient)};
  const double force = worst_load_force(a.load);
  const double eta_f = a.screw.efficiency * a.reducer.efficiency;
  const double eta_r = a.screw.efficiency * a.reducer.reverse_efficiency;  // ≤ 0 when self-locking
  s.t_res = force * s.k / eta_f;
  s.t_asst = -force * s.k * eta_r;
  s.t_hold = a.reducer.self_locking ? 0.0 : force * s.k * std::max(0.0, eta_r);
  r.reflected_inertia = reflected_inertia(a);
  s.j_total = m.rotor_inertia + r.reflected_inertia;
  s.w_pk = s.mt.peak_speed / s.k;
  s.t_acc = s.j_total * c.acceleration / s.k;
  r.load_torque_resisting = s.t_res;
  r.load_torque_assisting = s.t_asst;
  return s;
}

// 1. External load at the motor, both directions, worst elevation.
Check load_torque(const AtTheShaft& s) {
  return make("load_torque", std::max(s.t_res, std::abs(s.t_asst)), s.m.continuous_torque, "N·m",
              "external load at the motor, worst direction and elevation, against the continuous torque");
}

// 2. Acceleration: J = J_motor + J_reducer + J_screw/i² + m·k².
Check acceleration_torque(const AtTheShaft& s) {
  return make("acceleration_torque", s.t_acc, s.m.peak_torque, "N·m",
              "(J_motor + J_reflected)·dω/dt against the peak torque");
}

// 3. Viscous friction at the oil (ambient) temperature, at peak speed.
Check viscous_friction_torque(const AtTheShaft& s) {
  return make("viscous_friction_torque", s.fr.torque(s.w_pk), s.m.continuous_torque, "N·m",
              "c0 + c1·ω + c2·ω² at peak speed and ambient oil temperature against the continuous torque");
}

// The torque of every segment, for a move against the load (out) and with it (back), and the sums the peak,
// rms and power checks need. The friction along a ramp is averaged for the rms as its value at half speed.
struct SegmentTorques {
  double peak = 0.0, sum_sq_cycle = 0.0, rms_move_worst = 0.0, run_worst = 0.0, peak_power = 0.0;
};
SegmentTorques segment_torques(const AtTheShaft& s, ActuatorReport& r) {
  SegmentTorques out;
  const double tv_pk = s.fr.torque(s.w_pk), tv_mid = s.fr.torque(0.5 * s.w_pk), tv_0 = s.fr.c0;
  const MoveTiming& mt = s.mt;
  r.segments.reserve(8);
  for (int dir = 0; dir < 2; ++dir) {
    const double tl = dir == 0 ? s.t_res : s.t_asst;
    const double acc_pk = s.t_acc + tv_pk + tl;
    const double dec_pk = std::max(std::abs(-s.t_acc + tv_0 + tl), std::abs(-s.t_acc + tv_pk + tl));
    const double run = tv_pk + tl;
    out.peak = std::max({out.peak, std::abs(acc_pk), dec_pk, std::abs(run), s.t_hold});
    out.peak_power = std::max(out.peak_power, std::max(std::abs(acc_pk), std::abs(run)) * s.w_pk);
    const double acc_rms = s.t_acc + tv_mid + tl, dec_rms = -s.t_acc + tv_mid + tl;
    const double sq = (acc_rms * acc_rms + dec_rms * dec_rms) * mt.accel_time + run * run * mt.run_time;
    out.rms_move_worst = std::max(out.rms_move_worst, std::sqrt(sq / mt.move_time));
    out.run_worst = std::max(out.run_worst, std::abs(run));
    out.sum_sq_cycle += sq + s.t_hold * s.t_hold * s.c.dwell;
    if (s.c.duty == DutyType::kS5 || dir == 0) {
      r.segments.push_back({dir == 0 ? "accelerate against the load" : "accelerate with the load",
                            mt.accel_time, acc_pk, s.w_pk});
      if (mt.run_time > 0)
        r.segments.push_back(
            {dir == 0 ? "run against the load" : "run with the load", mt.run_time, run, s.w_pk});
      r.segments.push_back({dir == 0 ? "decelerate against the load" : "decelerate with the load",
                            mt.accel_time, dec_pk, 0.0});
      if (s.c.dwell > 0) r.segments.push_back({"rest", s.c.dwell, s.t_hold, 0.0});
    }
  }
  r.peak_power = out.peak_power;
  return out;
}

// 4. The largest total torque of any segment.
Check peak_torque(const AtTheShaft& s, const SegmentTorques& t) {
  return make("peak_torque", t.peak, s.m.peak_torque, "N·m",
              "largest total torque of any segment against the peak torque");
}

// 5. Motor speed at the peak linear speed.
Check motor_speed(const AtTheShaft& s) {
  return make("motor_speed", s.w_pk, s.m.max_speed, "rad/s",
              "motor speed at the peak linear speed against the maximum");
}

// 6. Reflected load inertia over the rotor's.
Check inertia_ratio(const AtTheShaft& s, const ActuatorReport& r) {
  return make("inertia_ratio", r.reflected_inertia / s.m.rotor_inertia, s.a.max_inertia_ratio, "1",
              "reflected load inertia over rotor inertia against the configured limit");
}

// 7. rms torque: S5 over the cycle (out and back), S2 over the move against the torque that reaches the rated
// rise in one move from cold (capped by the peak torque), S1 running.
Check rms_torque(const AtTheShaft& s, const SegmentTorques& t, ActuatorReport& r) {
  const Motor& m = s.m;
  double rms = 0.0, limit = m.continuous_torque;
  switch (s.c.duty) {
    case DutyType::kS5:
      rms = std::sqrt(t.sum_sq_cycle / s.mt.cycle_time);
      break;
    case DutyType::kS2:
      rms = t.rms_move_worst;
      limit = std::min(m.peak_torque, m.continuous_torque /
                                          std::sqrt(-std::expm1(-s.mt.move_time / m.thermal_time_constant)));
      break;
    case DutyType::kS1:
      rms = t.run_worst;
      break;
  }
  r.rms_torque = rms;
  return make("rms_torque", rms, limit, "N·m",
              s.c.duty == DutyType::kS2
                  ? "rms over the move against the torque that reaches the rated rise in one move"
              : s.c.duty == DutyType::kS5 ? "rms over the cycle against the continuous torque"
                                          : "running torque against the continuous torque");
}

// 8. Peak current: the peak torque over K_t against the smaller of the drive's and the motor's peak.
Check peak_current(const AtTheShaft& s, const SegmentTorques& t) {
  return make("peak_current", t.peak / s.m.torque_constant,
              std::min(s.a.drive.peak_current, s.m.peak_current), "A",
              "peak torque over K_t against the smaller of drive and motor peak");
}

// 9. Braking from the pre-limit at full current (no ramp), friction helping, an overhauling load not:
// d = v·t_r + k·J·∫₀^ω ω/T_b(ω) dω with T_b = T_brake + T_v(ω) + T_assisting (Simpson, 32 intervals); and the
// supply voltage K_e·ω + R·I at peak speed and current against the bus. The margin is the smaller of the two.
Check braking_distance(const AtTheShaft& s, const SegmentTorques& t, ActuatorReport& r) {
  const double t_brake = braking_torque(s.a, s.m);
  double rot = 0.0;
  constexpr int n = 32;  // even
  const double h = s.w_pk / n;
  bool stops = true;
  for (int i = 0; i <= n && stops; ++i) {
    const double w = i * h, tb = t_brake + s.fr.torque(w) + s.t_asst;
    if (!(tb > 0))
      stops = false;
    else
      rot += (i == 0 || i == n ? 1.0 : (i % 2 ? 4.0 : 2.0)) * w / tb;
  }
  rot = stops ? rot * h / 3.0 * s.j_total : kInf;
  r.braking_distance = s.mt.peak_speed * s.a.limits.reaction_time + s.k * rot;
  r.supply_voltage = s.m.back_emf_constant * s.w_pk + s.m.resistance * t.peak / s.m.torque_constant;
  r.bus_voltage = s.a.drive.bus_voltage;
  Check ch = make("braking_distance", r.braking_distance, s.a.limits.gap, "m",
                  "distance from the pre-limit, braking at full current, against the gap to the final limit; "
                  "and K_e·ω + R·I against the bus voltage");
  ch.margin = std::min(ch.margin, (r.bus_voltage - r.supply_voltage) / r.bus_voltage);
  ch.pass = ch.margin >= 0;
  return ch;
}

// 10. Winding temperature: ambient + ΔT_nom·(T_rms/T_cont)² (S2: reached in one move). Its margin is of the
// rise that is left: (T_limit − T)/(T_limit − ambient).
Check max_temperature(const AtTheShaft& s, ActuatorReport& r) {
  const Motor& m = s.m;
  const double steady = steady_rise(r.rms_torque, m.continuous_torque, m.rated_temperature_rise);
  const double rise =
      s.c.duty == DutyType::kS2 ? rise_after(steady, s.mt.move_time, m.thermal_time_constant) : steady;
  r.max_temperature = s.ambient + rise;
  r.overload_time = overload_time(r.rms_torque / m.continuous_torque, m.thermal_time_constant);
  Check ch = make("max_temperature", r.max_temperature, m.max_winding_temperature, "K",
                  "ambient + ΔT_nom·(T_rms/T_cont)² (S2: reached in one move) against the winding limit");
  ch.margin = (m.max_winding_temperature - r.max_temperature) / (m.max_winding_temperature - s.ambient);
  ch.pass = ch.margin >= 0;
  return ch;
}

}  // namespace

ActuatorReport verify(const Actuator& a, const MotionCycle& c, double ambient) {
  validate(a);
  return verify_with_motor(a, a.motor, c, ambient);
}

ActuatorReport verify_with_motor(const Actuator& a, const Motor& m, const MotionCycle& c, double ambient) {
  check_ambient(ambient);
  ActuatorReport r;
  r.actuator = a.name;
  r.motor = m.name;
  r.duty = c.duty;
  r.ambient = ambient;
  const AtTheShaft s = at_the_shaft(a, m, c, ambient, r);
  r.move_time = s.mt.move_time;
  r.cycle_time = s.mt.cycle_time;
  r.linear_resolution = a.encoder_counts > 0 ? a.screw.lead / (a.reducer.ratio * a.encoder_counts) : 0.0;
  const SegmentTorques t = segment_torques(s, r);
  // The ten checks in the report's order (§2.3; spec drives.md §3).
  r.checks = {load_torque(s),       acceleration_torque(s), viscous_friction_torque(s),
              peak_torque(s, t),    motor_speed(s),         inertia_ratio(s, r),
              rms_torque(s, t, r),  peak_current(s, t),     braking_distance(s, t, r),
              max_temperature(s, r)};
  r.pass = true;
  for (const Check& x : r.checks)
    if (!x.pass) {
      r.pass = false;
      r.first_failure = x.name;
      break;
    }
  return r;
}

}  // namespace dishmotion::drives
