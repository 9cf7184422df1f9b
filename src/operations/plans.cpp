#include "dishmotion/operations/plans.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <cmath>

#include "dishmotion/core/error.hpp"
#include "dishmotion/core/rotation.hpp"
#include "dishmotion/subreflector/pivot.hpp"

namespace dishmotion::operations {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kStill = 1e-9;  // [m]: an axis closer than this to its target does not move

std::string mm(double m) { return fmt::format("{:.2f} mm", units::m_to_mm(m)); }

motion::Limits trapezoid(const motion::Limits& l) { return {l.velocity, l.acceleration, kInf}; }

// A step moving the axes in `moving` from `cur` to `to`: the subreflector's together, the others each on its
// own profile. Updates `cur`. Returns the step (not added when nothing moves).
std::optional<Step> make_step(const Positioner& p, AxisPositions& cur, const AxisPositions& to,
                              const std::vector<int>& moving, std::string what, std::string why, bool jerk) {
  Step st;
  st.what = std::move(what);
  st.why = std::move(why);
  const int ns = p.subreflector().axis_count();
  std::vector<int> sub, other;
  for (int i : moving) {
    if (std::abs(to[static_cast<std::size_t>(i)] - cur[static_cast<std::size_t>(i)]) <= kStill) continue;
    bool is_sub = false;
    for (int k = 0; k < ns; ++k) is_sub |= p.subreflector_axis(k) == i;
    (is_sub ? sub : other).push_back(i);
  }
  if (sub.empty() && other.empty()) return std::nullopt;
  double longest = 0.0;
  if (!sub.empty()) {
    std::array<double, motion::kMaxAxes> a{}, b{};
    std::array<motion::Limits, motion::kMaxAxes> l{};
    for (int k = 0; k < ns; ++k) {
      const auto I = static_cast<std::size_t>(p.subreflector_axis(k));
      a[static_cast<std::size_t>(k)] = cur[I];
      // Only the axes of this step move; the others hold.
      b[static_cast<std::size_t>(k)] =
          std::find(sub.begin(), sub.end(), static_cast<int>(I)) != sub.end() ? to[I] : cur[I];
      l[static_cast<std::size_t>(k)] = jerk ? p.axes()[I].limits : trapezoid(p.axes()[I].limits);
    }
    const motion::SynchronizedMove m(ns, a.data(), b.data(), l.data());
    for (int k = 0; k < ns; ++k) {
      const auto K = static_cast<std::size_t>(k);
      const auto I = static_cast<std::size_t>(p.subreflector_axis(k));
      if (a[K] == b[K]) continue;
      st.moves.push_back({p.axes()[I].name, a[K], b[K], m.duration(),
                          std::abs(b[K] - a[K]) * m.normalized().peak_velocity()});
      cur[I] = b[K];
    }
    longest = m.duration();
  }
  for (int i : other) {
    const auto I = static_cast<std::size_t>(i);
    const Axis& ax = p.axes()[I];
    const motion::ScalarProfile prof(std::abs(to[I] - cur[I]), jerk ? ax.limits : trapezoid(ax.limits));
    st.moves.push_back({ax.name, cur[I], to[I], prof.duration(), prof.peak_velocity()});
    cur[I] = to[I];
    longest = std::max(longest, prof.duration());
  }
  st.duration = longest + p.description().settle_time;
  return st;
}

// Every axis from `from` to `to` in the safe order; `target` names the destination in the steps' labels.
MovePlan plan_moves_to(const Positioner& p, const AxisPositions& from, const AxisPositions& to,
                       bool to_primary, const std::string& destination) {
  p.check(from);
  MovePlan plan;
  plan.from = from;
  plan.to = to;
  const bool was_primary = p.at_primary(from);
  plan.state = to_primary && !was_primary   ? "transfer to primary"
               : !to_primary && was_primary ? "transfer to secondary"
                                            : "setup";
  const auto& fc = p.description().focus_change;
  const int y = p.axis_index("YP"), z = p.axis_index("ZP");
  const auto Y = static_cast<std::size_t>(y), Z = static_cast<std::size_t>(z);
  double zp_park = 0.0;
  for (const auto& [n, v] : fc.receiver_park)
    if (n == "ZP") zp_park = v;
  std::vector<int> sub;
  for (int k = 0; k < p.subreflector().axis_count(); ++k) sub.push_back(p.subreflector_axis(k));
  AxisPositions cur = from;
  auto add = [&](std::optional<Step> s) {
    if (!s) return;
    s->start = plan.total_time;
    plan.total_time += s->duration;
    plan.steps.push_back(std::move(*s));
  };
  const bool yp_moves = std::abs(plan.to[Y] - cur[Y]) > kStill;
  bool sub_moves = false;
  for (int i : sub)
    sub_moves |= std::abs(plan.to[static_cast<std::size_t>(i)] - cur[static_cast<std::size_t>(i)]) > kStill;
  // 1. Receivers up, when they are down and anything else must move.
  if (cur[Z] < fc.zp_retracted && (!to_primary || yp_moves || sub_moves)) {
    AxisPositions up = cur;
    up[Z] = zp_park;
    add(make_step(
        p, cur, up, {z}, fmt::format("ZP up to {} (receivers retracted)", mm(zp_park)),
        fmt::format("the mirror and YP may move only while the receivers are above ZP = {}, clear of "
                    "the subreflector",
                    mm(fc.zp_retracted)),
        true));
  }
  // 2. The subreflector and YP (and ZP between its park and the retracted height) together.
  {
    std::vector<int> together = sub;
    together.push_back(y);
    AxisPositions target = plan.to;
    if (to_primary)
      target[Z] = cur[Z];  // ZP goes down in step 3
    else
      together.push_back(z);
    add(make_step(p, cur, target, together,
                  to_primary ? "subreflector to its primary-focus park, YP onto the receiver"
                             : fmt::format("subreflector to {}, YP to its park", destination),
                  fmt::format("with the receivers up (ZP ≥ {}) the mirror and YP cannot meet, so they move "
                              "together",
                              mm(fc.zp_retracted)),
                  true));
  }
  // 3. For the primary focus, ZP down into the focus.
  if (to_primary)
    add(make_step(
        p, cur, plan.to, {z}, fmt::format("ZP down to {} ({} in the focus)", mm(plan.to[Z]), destination),
        fmt::format("the receiver goes down only once AY ≥ {} (the mirror is clear) and YP is on it",
                    mm(fc.ay_clear)),
        true));
  return plan;
}

MovePlan plan_moves(const Positioner& p, const AxisPositions& from, const subreflector::ReceiverTrack& r,
                    double el) {
  MovePlan plan = plan_moves_to(p, from, p.positions_for(r, el), r.focus == "primary",
                                fmt::format("{} at {:.1f}°", r.code, units::rad_to_deg(el)));
  plan.receiver = r.code;
  plan.elevation = el;
  return plan;
}

// The receiver's pose turned by `angle` about the focus F = (0, 0, D), about x or y (pivot.hpp). θz, which
// the five-axis mechanism does not have, is dropped: zero about x, of order θx·angle (< 1e-5 rad) about y.
subreflector::Pose rotate_about_focus(const subreflector::Pose& p0, double angle, char about, double D) {
  subreflector::Pose out = subreflector::rotate_pose_about(
      p0, about == 'x' ? rotation_xyz(angle, 0, 0) : rotation_xyz(0, angle, 0), Eigen::Vector3d(0, 0, D));
  out.theta_z = 0.0;
  return out;
}

}  // namespace

MovePlan plan_setup(const Positioner& p, const AxisPositions& from, const std::string& receiver, double el) {
  return plan_moves(p, from, p.receiver(receiver), el);
}

MovePlan plan_focus_change(const Positioner& p, const AxisPositions& from, Focus to, double el,
                           const std::string& receiver) {
  const std::string code = !receiver.empty() ? receiver : default_receiver(to);
  const subreflector::ReceiverTrack& r = p.receiver(code);
  if ((r.focus == "primary") != (to == Focus::kPrimary))
    throw InputError(fmt::format("receiver {} is at the {} focus, not the {}", code, r.focus,
                                 to == Focus::kPrimary ? "primary" : "secondary"));
  return plan_moves(p, from, r, el);
}

MovePlan plan_focus_change_to(const Positioner& p, const AxisPositions& from, Focus to,
                              const std::vector<std::pair<std::string, double>>& target) {
  // The focus's own axes as given, every other at its park for that focus (focus_change's parks).
  const auto& fc = p.description().focus_change;
  const bool primary = to == Focus::kPrimary;
  AxisPositions end = from;
  for (const auto& [n, v] : primary ? fc.subreflector_park : fc.receiver_park)
    end[static_cast<std::size_t>(p.axis_index(n))] = v;
  std::vector<std::string> own;
  if (primary) {
    for (const auto& [n, v] : fc.receiver_park) own.push_back(n);
  } else {
    for (int k = 0; k < p.subreflector().axis_count(); ++k)
      own.push_back(p.axes()[static_cast<std::size_t>(p.subreflector_axis(k))].name);
  }
  std::size_t given = 0;
  for (const auto& [n, v] : target) {
    if (std::find(own.begin(), own.end(), n) == own.end())
      throw InputError(fmt::format("{} is not an axis of the {} focus ({})", n,
                                   primary ? "primary" : "secondary", fmt::join(own, ", ")));
    require_finite(n.c_str(), v);
    end[static_cast<std::size_t>(p.axis_index(n))] = v;
    ++given;
  }
  if (given != own.size())
    throw InputError(fmt::format("a focus change to given positions needs every axis of the {} focus: {}",
                                 primary ? "primary" : "secondary", fmt::join(own, ", ")));
  p.check(end);
  if (primary && !p.at_primary(end))
    throw InputError(
        fmt::format("those positions are not at the primary focus (ZP below {})", mm(fc.zp_retracted)));
  if (!primary && p.at_primary(end))
    throw InputError("those positions are at the primary focus, not the secondary");
  MovePlan plan = plan_moves_to(p, from, end, primary, "the given positions");
  plan.receiver.push_back(
      '-');  // no receiver (an assignment of "-" trips GCC 12's false -Wrestrict, bug 105329)
  return plan;
}

std::string default_receiver(Focus f) { return f == Focus::kPrimary ? "XXP" : "KQW"; }

AxisPositions default_focus_change_start(const Positioner& p, Focus to, double el) {
  const Focus other = to == Focus::kPrimary ? Focus::kSecondary : Focus::kPrimary;
  return p.positions_for(p.receiver(default_receiver(other)), el);
}

namespace {

// Beam switching, step 1: the arguments (spec operations.md, beam switching).
void check_beam_switch_arguments(double throw_angle, double dwell, int cycles, char about, double ambient) {
  require_finite("throw", throw_angle);
  if (!(throw_angle > 0))
    throw InputError(fmt::format("throw = {}°: must be > 0", units::rad_to_deg(throw_angle)));
  if (!(dwell >= 0) || !std::isfinite(dwell))
    throw InputError(fmt::format("dwell = {} s: must be >= 0", dwell));
  if (cycles < 1) throw InputError(fmt::format("cycles = {}: must be >= 1", cycles));
  if (about != 'x' && about != 'y')
    throw InputError(fmt::format("rotation about '{}': must be x or y", about));
  drives::check_ambient(ambient);
}

// Step 3: the Z motors' S5 cycle for this switch: each Z axis moves |Δ| with the synchronised profile's speed
// and acceleration, then rests for settle + dwell.
struct ZMotorCycle {
  const drives::Actuator* actuator;
  drives::MotionCycle cycle;
};
std::vector<ZMotorCycle> z_motor_cycles(const Positioner& p, const BeamSwitchPlan& b,
                                        const motion::ScalarProfile& normalized) {
  std::vector<ZMotorCycle> z;
  for (int k = 0; k < p.subreflector().axis_count(); ++k) {
    const auto I = static_cast<std::size_t>(p.subreflector_axis(k));
    const Axis& ax = p.axes()[I];
    if (ax.name.rfind("AZ", 0) != 0) continue;
    const double d = std::abs(b.minus[I] - b.plus[I]);
    if (d == 0) continue;
    z.push_back({&p.drive_of(ax).actuator,
                 drives::MotionCycle{drives::DutyType::kS5, d, d * normalized.peak_velocity(),
                                     d * normalized.peak_acceleration(), b.settle_time + b.dwell}});
  }
  return z;
}

// Step 4: when a Z motor fails, the shortest rest at each end at which every one passes. Resting longer only
// helps the rms torque and the temperature; none when even 10⁶ s is not enough (a check resting does not
// help, such as the peak torque). Bisection to 0.1 ms.
std::optional<double> shortest_sustainable_rest(const std::vector<ZMotorCycle>& z, double from,
                                                double ambient) {
  auto all_pass = [&](double rest) {
    for (const ZMotorCycle& za : z) {
      drives::MotionCycle c = za.cycle;
      c.dwell = rest;
      if (!drives::verify(*za.actuator, c, ambient).pass) return false;
    }
    return true;
  };
  double hi = std::max(1.0, 2 * from);
  constexpr double kCap = 1e6;  // [s]: beyond this the cycle is no longer S5
  while (!all_pass(hi) && hi < kCap) hi *= 2;
  if (!all_pass(hi)) return std::nullopt;
  double lo = from;
  for (int it = 0; it < 60 && hi - lo > 1e-4; ++it) {
    const double mid = 0.5 * (lo + hi);
    (all_pass(mid) ? hi : lo) = mid;
  }
  return hi;
}

}  // namespace

BeamSwitchPlan plan_beam_switch(const Positioner& p, const std::string& receiver, double el,
                                double throw_angle, double dwell, int cycles, char about, double ambient) {
  check_beam_switch_arguments(throw_angle, dwell, cycles, about, ambient);
  const subreflector::ReceiverTrack& r = p.receiver(receiver);
  if (r.focus != "secondary")
    throw InputError(
        fmt::format("beam switching moves the subreflector: {} is at the primary focus", r.code));
  BeamSwitchPlan b;
  b.receiver = r.code;
  b.elevation = el;
  b.throw_angle = throw_angle;
  b.about = about;
  b.dwell = dwell;
  b.cycles = cycles;

  // Step 2, kinematics: the pose at the receiver's readings, rotated by ±throw about the focus (spec
  // subreflector.md §5), back to every axis; both ends checked against the strokes.
  const subreflector::Subreflector& s = p.subreflector();
  const subreflector::ForwardSolution f0 = s.forward(subreflector::readings_at(s, r, el));
  if (!f0.converged) {
    b.converged = false;
    return b;
  }
  const double D = s.description().focus_distance;
  b.plus = b.minus = p.positions_for(r, el);
  const subreflector::ActuatorVector qp = s.inverse(rotate_about_focus(f0.pose, throw_angle, about, D));
  const subreflector::ActuatorVector qm = s.inverse(rotate_about_focus(f0.pose, -throw_angle, about, D));
  const int n = s.axis_count();
  std::array<double, motion::kMaxAxes> from{}, to{};
  std::array<motion::Limits, motion::kMaxAxes> lim{};
  for (int k = 0; k < n; ++k) {
    const auto I = static_cast<std::size_t>(p.subreflector_axis(k)), K = static_cast<std::size_t>(k);
    b.plus[I] = from[K] = qp[k];
    b.minus[I] = to[K] = qm[k];
    lim[K] = trapezoid(p.axes()[I].limits);
  }
  p.check(b.plus);
  p.check(b.minus);
  const motion::SynchronizedMove move(n, from.data(), to.data(), lim.data());
  b.move_time = move.duration();
  b.settle_time = p.description().settle_time;
  b.cycle_time = 2.0 * (b.move_time + b.settle_time + dwell);
  b.on_source_fraction = 2.0 * dwell / b.cycle_time;
  b.total_time = cycles * b.cycle_time;

  // Step 3, the Z motors' checks; step 4, the fastest sustainable cycle when one fails.
  const std::vector<ZMotorCycle> z = z_motor_cycles(p, b, move.normalized());
  for (const ZMotorCycle& za : z) {
    b.z_checks.push_back(drives::verify(*za.actuator, za.cycle, ambient));
    const drives::ActuatorReport& rep = b.z_checks.back();
    if (!rep.pass && b.limiting.empty()) b.limiting = fmt::format("{} {}", rep.actuator, rep.first_failure);
  }
  b.sustainable = b.limiting.empty();
  if (!b.sustainable) {
    if (const auto rest = shortest_sustainable_rest(z, b.settle_time + dwell, ambient)) {
      b.min_dwell = std::max(0.0, *rest - b.settle_time);
      b.fastest_cycle = 2.0 * (b.move_time + *rest);
    }
  }
  return b;
}

TrackPlan plan_track(const Positioner& p, const std::string& receiver, double el_from, double el_to,
                     double rate, double step) {
  require_finite("el_from", el_from);
  require_finite("el_to", el_to);
  if (!(rate > 0) || !std::isfinite(rate))
    throw InputError(fmt::format("rate = {}°/s: must be > 0", units::rad_to_deg(rate)));
  if (!(step > 0) || !std::isfinite(step)) throw InputError(fmt::format("step = {} s: must be > 0", step));
  if (el_from == el_to) throw InputError("tracking needs el_from != el_to");
  const subreflector::ReceiverTrack& r = p.receiver(receiver);
  if (r.focus != "secondary")
    throw InputError(fmt::format("{} is a primary-focus receiver: its axes do not follow elevation", r.code));
  const subreflector::Subreflector& s = p.subreflector();
  const int n = s.axis_count();
  TrackPlan t;
  t.receiver = r.code;
  t.axes = s.actuator_names();
  const double dir = el_to > el_from ? 1.0 : -1.0;
  t.duration = std::abs(el_to - el_from) / rate;
  // Polynomial index per subreflector axis (readings_at names a missing one).
  std::vector<std::size_t> poly(static_cast<std::size_t>(n));
  (void)subreflector::readings_at(s, r, el_from);
  for (int k = 0; k < n; ++k)
    poly[static_cast<std::size_t>(k)] = static_cast<std::size_t>(
        std::find(r.actuators.begin(), r.actuators.end(), t.axes[static_cast<std::size_t>(k)]) -
        r.actuators.begin());
  auto sample = [&](double time) {
    TrackPlanSample q;
    q.time = time;
    q.elevation = time >= t.duration ? el_to : el_from + dir * rate * time;
    const subreflector::ActuatorVector a = subreflector::readings_at(s, r, q.elevation);  // checked
    for (int k = 0; k < n; ++k) {
      q.position.push_back(a[k]);
      q.speed.push_back(r.polynomials[poly[static_cast<std::size_t>(k)]].derivative(q.elevation) * dir *
                        rate);
    }
    return q;
  };
  require_within("el_from", el_from, Range{0.0, units::kPi / 2}, units::Quantity::kAngle, "range");
  require_within("el_to", el_to, Range{0.0, units::kPi / 2}, units::Quantity::kAngle, "range");
  // A million samples, a million program-track points (2.3 days at 0.2 s): the most a plan holds.
  const std::size_t steps = checked_count("track plan samples", std::ceil(t.duration / step - 1e-9) + 1,
                                          1'000'000, "the duration over the step, plus one") -
                            1;
  for (std::size_t i = 0; i <= steps; ++i)
    t.samples.push_back(sample(std::min(static_cast<double>(i) * step, t.duration)));
  t.peak_speed.assign(static_cast<std::size_t>(n), 0.0);
  for (int k = 0; k < n; ++k) {
    const auto K = static_cast<std::size_t>(k);
    const Axis& ax = p.axes()[static_cast<std::size_t>(p.subreflector_axis(k))];
    double slow_time = 0.0;
    for (std::size_t i = 0; i < t.samples.size(); ++i) {
      const double v = std::abs(t.samples[i].speed[K]);
      t.peak_speed[K] = std::max(t.peak_speed[K], v);
      if (v > 0 && v < ax.min_speed && i + 1 < t.samples.size())
        slow_time += t.samples[i + 1].time - t.samples[i].time;
    }
    if (t.peak_speed[K] > ax.limits.velocity)
      t.flags.push_back(fmt::format("{} needs {:.4g} mm/s, above its maximum {:.4g} mm/s: it will lag",
                                    ax.name, units::m_to_mm(t.peak_speed[K]),
                                    units::m_to_mm(ax.limits.velocity)));
    if (slow_time > 0)
      t.flags.push_back(
          fmt::format("{} moves slower than its minimum speed {:.4g} mm/s for {:.0f} s: it will move "
                      "in steps of up to the position tolerance",
                      ax.name, units::m_to_mm(ax.min_speed), slow_time));
  }
  // The controllers follow program-track points every track_interval.
  const double dt = p.description().track_interval;
  std::vector<double> times, targets;
  const std::size_t points = checked_count("program-track points", std::ceil(t.duration / dt - 1e-9) + 1,
                                           1'000'000, "the duration over the track interval, plus one") -
                             1;
  for (std::size_t i = 0; i <= points; ++i) {
    const TrackPlanSample q = sample(std::min(static_cast<double>(i) * dt, t.duration));
    times.push_back(q.time);
    targets.insert(targets.end(), q.position.begin(), q.position.end());
  }
  std::vector<motion::Limits> lim;
  std::vector<Range> strokes;
  for (int k = 0; k < n; ++k) {
    const Axis& ax = p.axes()[static_cast<std::size_t>(p.subreflector_axis(k))];
    lim.push_back(ax.limits);
    strokes.push_back(ax.stroke);
  }
  if (times.size() >= 2) {
    const motion::FollowResult fr =
        motion::follow(n, times, targets, lim.data(), strokes.data(), p.description().control_period,
                       p.description().position_tolerance, p.description().settle_time);
    t.lag = fr.lag;
    t.within_tolerance = fr.within_tolerance;
  }
  return t;
}

}  // namespace dishmotion::operations
