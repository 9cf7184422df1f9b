#include "dishmotion/drives/profile.hpp"

#include <fmt/format.h>

#include <cmath>

#include "dishmotion/core/error.hpp"
#include "dishmotion/core/range.hpp"
#include "dishmotion/drives/thermal.hpp"

namespace dishmotion::drives {

CycleProfile cycle_profile(const Actuator& a, const MotionCycle& c, double ambient, double step,
                           double thermal_duration) {
  validate(a);
  const MoveTiming mt = timing(c);
  if (!(step > 0) || !(thermal_duration >= 0))
    throw InputError(
        fmt::format("profile: step {} s must be > 0 and duration {} s >= 0", step, thermal_duration));
  const ActuatorReport rep = verify(a, c, ambient);
  const double k = transmission(a);
  const Motor& m = a.motor;
  const double j_total = m.rotor_inertia + rep.reflected_inertia;
  const ViscousFriction fr = at_temperature(a.friction, a.friction_model, ambient);
  const double t_res = rep.load_torque_resisting, t_asst = rep.load_torque_assisting;
  const double hold = a.reducer.self_locking ? 0.0 : std::max(0.0, -t_asst);
  CycleProfile p;
  // Kinematics of one move from rest, as a function of time since its start: the motion layer's trapezoid.
  const motion::ScalarProfile prof = trapezoid(c);
  auto move = [&](double t, double& x, double& v, double& acc) {
    const motion::State st = prof.at(t);
    x = st.position, v = st.velocity, acc = st.acceleration;
  };
  const int legs = c.duty == DutyType::kS5 ? 2 : 1;
  const double leg_time = mt.move_time + c.dwell;
  double mean_sq = 0.0;
  const auto n =
      static_cast<int>(checked_count("cycle profile samples", std::ceil(legs * leg_time / step) + 1,
                                     10'000'000, "the cycle time over the step, plus one") -
                       1);
  for (int s = 0; s <= n; ++s) {
    const double t = std::min(s * step, legs * leg_time);
    const int leg = std::min(legs - 1, static_cast<int>(t / leg_time));
    const double sign = leg == 0 ? 1.0 : -1.0;
    double x, v, acc;
    move(t - leg * leg_time, x, v, acc);
    CycleSample q;
    q.time = t;
    q.position = leg == 0 ? x : c.stroke - x;
    q.motor_speed = sign * v / k;
    const double w = v / k;
    double torque;
    if (v == 0 && acc == 0)
      torque = hold;  // at rest, holding (nothing with a self-locking gear)
    else
      torque = j_total * acc / k + fr.torque(w) + (leg == 0 ? t_res : t_asst);
    q.torque = sign * torque;
    q.current = q.torque / m.torque_constant;
    if (s > 0) mean_sq += q.torque * q.torque * (t - p.cycle.back().time);
    p.cycle.push_back(q);
  }
  const double cycle_time = legs * leg_time;
  const double steady =
      m.rated_temperature_rise * (mean_sq / cycle_time) / (m.continuous_torque * m.continuous_torque);
  // S5 repeats the cycle; S2 makes one move and then rests.
  double rise = 0.0;
  const std::size_t cycles =
      checked_count("thermal samples", std::floor(thermal_duration / cycle_time + 1e-9) + 1, 1'000'000,
                    "the thermal duration over the cycle time, plus one");
  for (std::size_t i = 0; i < cycles; ++i) {
    const double t = static_cast<double>(i) * cycle_time;
    p.thermal.push_back({t, ambient + rise});
    const double target = (c.duty == DutyType::kS2 && t > 0) ? 0.0 : steady;
    rise = target + (rise - target) * std::exp(-cycle_time / m.thermal_time_constant);
  }
  return p;
}

}  // namespace dishmotion::drives
