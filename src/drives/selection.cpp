#include "dishmotion/drives/selection.hpp"

#include <algorithm>
#include <numeric>

namespace dishmotion::drives {

Selection select_motors(const Actuator& a, const MotionCycle& c, double ambient,
                        const std::vector<Motor>& catalog) {
  validate(a);
  (void)timing(c);
  Selection s;
  for (std::size_t k = 0; k < catalog.size(); ++k) {
    validate(catalog[k]);
    const ActuatorReport r = verify_with_motor(a, catalog[k], c, ambient);
    const int idx = static_cast<int>(k);
    if (r.pass) {
      s.passing.push_back({idx, catalog[k].continuous_torque, r.checks[6].margin, r.max_temperature});
    } else {
      double margin = 0;
      for (const Check& ch : r.checks)
        if (ch.name == r.first_failure) margin = ch.margin;
      s.failing.push_back({idx, r.first_failure, margin});
    }
  }
  std::sort(s.passing.begin(), s.passing.end(), [&](const Candidate& x, const Candidate& y) {
    if (x.continuous_torque != y.continuous_torque) return x.continuous_torque < y.continuous_torque;
    return catalog[static_cast<std::size_t>(x.index)].rotor_inertia <
           catalog[static_cast<std::size_t>(y.index)].rotor_inertia;
  });
  return s;
}

std::vector<SizingStep> iterate_motor_choice(const Actuator& a, const MotionCycle& c, double ambient,
                                             const std::vector<Motor>& catalog) {
  validate(a);
  std::vector<int> order(catalog.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](int x, int y) {
    return catalog[static_cast<std::size_t>(x)].continuous_torque <
           catalog[static_cast<std::size_t>(y)].continuous_torque;
  });
  // First requirement: the checks with a motor of no inertia and unlimited ratings.
  Motor ideal = a.motor;
  ideal.name = "(no inertia)";
  ideal.rotor_inertia = 1e-30;
  ActuatorReport r = verify_with_motor(a, ideal, c, ambient);
  double need_peak = r.checks[3].value, need_rms = r.rms_torque;
  std::vector<SizingStep> steps;
  std::size_t next = 0;
  for (std::size_t guard = 0; guard <= catalog.size(); ++guard) {
    while (next < order.size() &&
           (catalog[static_cast<std::size_t>(order[next])].peak_torque < need_peak ||
            catalog[static_cast<std::size_t>(order[next])].continuous_torque < need_rms))
      ++next;
    SizingStep st{next < order.size() ? order[next] : -1, need_peak, need_rms, false};
    if (st.motor < 0) {
      steps.push_back(st);
      break;
    }
    const Motor& m = catalog[static_cast<std::size_t>(st.motor)];
    validate(m);
    r = verify_with_motor(a, m, c, ambient);
    st.pass = r.pass;
    steps.push_back(st);
    if (r.pass) break;
    need_peak = std::max(need_peak, r.checks[3].value);  // now with this motor's inertia
    need_rms = std::max(need_rms, r.rms_torque);
    ++next;
  }
  return steps;
}

}  // namespace dishmotion::drives
