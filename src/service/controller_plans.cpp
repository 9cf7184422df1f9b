// The controller's planners (controller.hpp): one per family of motion, each turning its command into the
// waypoints the loop follows, from the library's plans (operations/plans.hpp).
#include "controller_internal.hpp"

namespace dishmotion::service {

// A plan being built (Controller::plan): the state it starts from (the demands without their offsets), the
// elevation, and the helpers every family of motion uses.
struct Controller::Plan {
  Plan(const Status& st, Answer& r, const operations::Positioner& pos) : s(st), refusal(r), p(pos) {}
  const Status& s;
  Answer& refusal;
  const operations::Positioner& p;
  int n = 0;
  double now = 0.0, el = 0.0, elevation_time = -1.0, stale_limit = 0.0, settle = 0.0;
  std::uint32_t all = 0;
  std::unique_ptr<Motion> m;
  operations::AxisPositions from;

  bool reject(Refusal code, std::string why) {
    refusal = Answer::refuse(code, std::move(why));
    return false;
  }
  bool need_elevation() {
    if (elevation_time >= 0 && now - elevation_time <= stale_limit) return true;
    return reject(Refusal::kElevation,
                  elevation_time < 0
                      ? std::string("no elevation: send set_elevation first (the service never assumes 45°)")
                      : fmt::format("the elevation is stale (last set_elevation {:.1f} s ago, limit {} s)",
                                    now - elevation_time, stale_limit));
  }
  Waypoint full(const operations::AxisPositions& to, std::uint32_t mask, double hold) const {
    Waypoint w;
    for (int i = 0; i < n; ++i) w.target[static_cast<std::size_t>(i)] = to[static_cast<std::size_t>(i)];
    w.mask = mask;
    w.hold = hold;
    return w;
  }
  // A library plan's steps as waypoints, every axis where the plan has it.
  void from_plan(const operations::MovePlan& plan) {
    operations::AxisPositions cur = from;
    for (const operations::Step& st : plan.steps) {
      std::uint32_t mask = 0;
      for (const operations::AxisMove& mv : st.moves) {
        const int i = p.axis_index(mv.axis);
        mask |= 1U << i;
        cur[static_cast<std::size_t>(i)] = mv.to;
      }
      m->waypoints.push_back(full(cur, mask, settle));
    }
    if (m->waypoints.empty()) m->waypoints.push_back(full(plan.to, all, 0.0));
  }
  // A Cassegrain receiver's positions every 0.1° of elevation, for elevation tracking.
  void table_for(const subreflector::ReceiverTrack& r) {
    if (r.focus == "primary") return;
    m->table.assign(static_cast<std::size_t>((kTableSteps + 1) * n), std::nan(""));
    for (int k = 0; k <= kTableSteps; ++k) {
      try {
        const operations::AxisPositions q = p.positions_for(r, k * kTableStep);
        for (int i = 0; i < n; ++i) m->table[static_cast<std::size_t>(k * n + i)] = q[static_cast<std::size_t>(i)];
      } catch (const Error&) {
        // unreachable at this elevation: the loop warns and holds there
      }
    }
  }
};

bool Controller::plan_setup_motion(Plan& x, const cmd::Setup& cmd) const {
  Motion* const m = x.m.get();
  const operations::AxisPositions& from = x.from;
  if (!x.need_elevation()) return false;
  const subreflector::ReceiverTrack& r = p_.receiver(cmd.receiver);
  const operations::MovePlan plan = operations::plan_setup(p_, from, cmd.receiver, x.el);
  x.from_plan(plan);
  m->state = plan.state == "transfer to primary"     ? MotionState::kTransferToPrimary
             : plan.state == "transfer to secondary" ? MotionState::kTransferToSecondary
                                                     : MotionState::kStarting;
  m->receiver = r.code;
  x.table_for(r);
  m->clear_table = m->table.empty();
  return true;
}

bool Controller::plan_focus_change_motion(Plan& x, const cmd::FocusChange& cmd) const {
  Motion* const m = x.m.get();
  const operations::AxisPositions& from = x.from;
  operations::MovePlan plan;
  if (!cmd.positions.empty()) {
    // To the positions given (the MSCU's set position in the other focus): no receiver, no elevation.
    std::vector<std::pair<std::string, double>> target;
    for (const auto& [i, v] : cmd.positions)
      target.emplace_back(p_.axes()[static_cast<std::size_t>(i)].name, v);
    plan = operations::plan_focus_change_to(p_, from, cmd.to, target);
  } else {
    if (!x.need_elevation()) return false;
    plan = operations::plan_focus_change(p_, from, cmd.to, x.el, cmd.receiver);
  }
  x.from_plan(plan);
  m->state = cmd.to == operations::Focus::kPrimary ? MotionState::kTransferToPrimary
                                                      : MotionState::kTransferToSecondary;
  m->receiver = plan.receiver;
  if (plan.receiver != "-") x.table_for(p_.receiver(plan.receiver));  // given positions: no receiver
  m->clear_table = m->table.empty();
  return true;
}

bool Controller::plan_park_motion(Plan& x) const {
  Motion* const m = x.m.get();
  const operations::AxisPositions& from = x.from;
  // Receivers up first when they are down, then everything to its park together (the safe order).
  operations::AxisPositions to = p_.rest_at_secondary();
  for (const auto& [n, v] : p_.description().focus_change.subreflector_park)
    to[static_cast<std::size_t>(p_.axis_index(n))] = v;
  for (const auto& [n, v] : p_.description().focus_change.receiver_park)
    to[static_cast<std::size_t>(p_.axis_index(n))] = v;
  if (zp_ >= 0 && p_.at_primary(from)) {
    operations::AxisPositions up = from;
    up[static_cast<std::size_t>(zp_)] = to[static_cast<std::size_t>(zp_)];
    m->waypoints.push_back(x.full(up, 1U << zp_, x.settle));
  }
  m->waypoints.push_back(x.full(to, x.all, x.settle));
  m->state = MotionState::kParking;
  m->end_state = MotionState::kParked;
  m->receiver = "-";
  m->clear_table = true;
  return true;
}

bool Controller::plan_stop_motion(Plan& x) const {
  Motion* const m = x.m.get();
  m->stop = true;
  m->state = MotionState::kStopping;
  m->end_state = x.s.motion == MotionState::kUnconfigured ? MotionState::kUnconfigured : MotionState::kReady;
  return true;
}

bool Controller::plan_point_motion(Plan& x, const cmd::Point& cmd) const {
  // The direction through the mount's kinematics (spec xy-mount.md §2): refused below the elevation limit, at
  // a keyhole, outside the axes' triangles; the strokes are checked with every plan's (submit:
  // operations/safety.hpp), with the offsets. A slew: then on source, READY.
  const xy::XyMount* xmp = p_.xy_mount();
  if (xmp == nullptr) return x.reject(Refusal::kArgument, "point needs an XY mount");
  const xy::XyMount& xm = *xmp;
  const double lim = xm.description().elevation_limit;
  if (!(cmd.elevation >= lim && cmd.elevation <= units::kPi / 2))
    return x.reject(Refusal::kReach, fmt::format("point: elevation {:.4f}° is outside [{:.4f}, 90]° (the mount's "
                                                 "elevation limit)",
                                                 units::rad_to_deg(cmd.elevation), units::rad_to_deg(lim)));
  const xy::XyPoint q = xm.inverse(cmd.azimuth, cmd.elevation);
  operations::AxisPositions to = x.from;
  to[0] = q.x;
  to[1] = q.y;
  Motion* const m = x.m.get();
  m->waypoints.push_back(x.full(to, 3U, x.settle));
  m->state = MotionState::kStarting;
  m->end_state = MotionState::kReady;
  m->start_time = 0.0;
  m->clear_table = true;
  return true;
}

bool Controller::plan_move_motion(Plan& x, const cmd::Move& cmd) const {
  operations::AxisPositions to = x.from;
  std::uint32_t mask = 0;
  if (cmd.pose) {
    const subreflector::ActuatorVector a = p_.subreflector().inverse(*cmd.pose);
    for (int k = 0; k < p_.subreflector().axis_count(); ++k) {
      to[static_cast<std::size_t>(p_.subreflector_axis(k))] = a[k];
      mask |= 1U << p_.subreflector_axis(k);
    }
  }
  for (const auto& [i, v] : cmd.targets) {
    to[static_cast<std::size_t>(i)] = v;
    mask |= 1U << i;
  }
  // Its target and the step to it are checked with every plan's (submit: operations/safety.hpp).
  Motion* const m = x.m.get();
  m->waypoints.push_back(x.full(to, mask, x.settle));
  m->states_from_loop = true;  // set when it starts (apply)
  m->start_time = cmd.start_time;
  m->clear_table = true;
  return true;
}

bool Controller::plan_beam_switch_motion(Plan& x, const cmd::BeamSwitch& cmd) const {
  const Status& s = x.s;
  Motion* const m = x.m.get();
  const operations::AxisPositions& from = x.from;
  if (!x.need_elevation()) return false;
  if (s.receiver[0] == '\0' || s.receiver[0] == '-') {
    return x.reject(Refusal::kState, "beam_switch needs a Cassegrain receiver set up");
  }
  const operations::BeamSwitchPlan b = operations::plan_beam_switch(
      p_, s.receiver, x.el, cmd.throw_angle, cmd.dwell, cmd.cycles, cmd.about, c_.ambient);
  if (!b.converged) {
    return x.reject(Refusal::kReach, fmt::format("beam_switch: no pose for {}'s readings at {:.2f}°",
                                               s.receiver, units::rad_to_deg(x.el)));
  }
  if (!b.sustainable) {
    return x.reject(Refusal::kSpeed,
                 b.min_dwell
                 ? fmt::format(
                       "beam_switch: {} fails its S5 check at dwell {} s; the shortest dwell that "
                       "passes is {:.3f} s (cycle {:.3f} s)",
                       b.limiting, cmd.dwell, *b.min_dwell, *b.fastest_cycle)
                 : fmt::format("beam_switch: {} fails its S5 check at any dwell", b.limiting));
  }
  for (int c = 0; c < b.cycles; ++c)
    for (const operations::AxisPositions* q : {&b.plus, &b.minus}) {
      Waypoint w = x.full(*q, subreflector_mask_, b.settle_time + b.dwell);
      w.trapezoid = true;
      m->waypoints.push_back(w);
    }
  Waypoint back = x.full(from, subreflector_mask_, 0.0);
  back.trapezoid = true;
  m->waypoints.push_back(back);
  m->state = MotionState::kBeamSwitching;
  m->end_state = s.elevation_tracking ? MotionState::kTracking : MotionState::kReady;
  return true;
}

bool Controller::plan_virtual_scan_motion(Plan& x, const cmd::Scan& cmd) const {
  // A virtual axis: the mirror's pose coordinate from −range/2 to +range/2 about the present pose, the
  // actuators at constant speeds on the straight line between the two ends' readings (each at its share of
  // the range over the duration; the pose between the ends is off the line by the mechanism's curvature,
  // second order in the range: below a micrometre over Medicina's focus scans).
  const Status& s = x.s;
  Motion* const m = x.m.get();
  const operations::AxisPositions& from = x.from;
  const subreflector::Subreflector& sr = p_.subreflector();
  const subreflector::ForwardSolution f = demanded_pose(p_, s);
  if (!f.converged) return x.reject(Refusal::kReach, "scan: the mirror's present pose does not converge");
  const std::string_view vname = subreflector::dof_name(virtual_dof(cmd.virtual_axis));
  const bool angle = subreflector::is_angle(virtual_dof(cmd.virtual_axis));
  auto ends = [&](double d) {
    subreflector::Pose q = f.pose;
    q[virtual_dof(cmd.virtual_axis)] += d;
    const subreflector::ActuatorVector a =
        sr.inverse(q);  // throws past a virtual-axis or stroke limit
    operations::AxisPositions out = from;
    for (int k = 0; k < sr.axis_count(); ++k)
      out[static_cast<std::size_t>(p_.subreflector_axis(k))] = a[k];
    return out;
  };
  operations::AxisPositions lo, hi, mid;
  try {
    lo = ends(-cmd.range / 2), hi = ends(cmd.range / 2), mid = ends(0.0);
  } catch (const Error& e) {
    return x.reject(
        refusal_of(e, p_),
        fmt::format("scan of {} over ±{:.4f} {}: {}", vname,
                    angle ? units::rad_to_deg(cmd.range / 2) : units::m_to_mm(cmd.range / 2),
                    angle ? "°" : "mm", e.what()));
  }
  Waypoint w = x.full(hi, subreflector_mask_, 0.0);
  for (int i = 0; i < n_; ++i) {
    const auto I = static_cast<std::size_t>(i);
    if (!((subreflector_mask_ >> i) & 1U)) continue;
    const operations::SafetyVerdict sv =
        operations::SafetyRules::cruise(i, hi[I] - lo[I], cmd.duration, cmd_limits_[I].velocity);
    if (!sv.ok())
      return x.reject(Refusal::kSpeed,
                    fmt::format("scan of {}: {} (range over duration)", vname, safety_.describe(sv)));
    const double v = std::abs(hi[I] - lo[I]) / cmd.duration;
    w.velocity[I] = v > 0 ? v : 0.0;
  }
  m->waypoints.push_back(x.full(lo, subreflector_mask_, x.settle));
  m->waypoints.push_back(w);
  m->waypoints.push_back(x.full(mid, subreflector_mask_, x.settle));
  m->state = MotionState::kScanning;
  m->end_state = MotionState::kReady;
  m->start_time = cmd.start_time;
  return true;
}

bool Controller::plan_scan_motion(Plan& x, const cmd::Scan& cmd) const {
  if (cmd.virtual_axis >= 0) return plan_virtual_scan_motion(x, cmd);
  const Status& s = x.s;
  Motion* const m = x.m.get();
  const operations::AxisPositions& from = x.from;
  const int i = cmd.axis;
  const auto I = static_cast<std::size_t>(i);
  const double c = from[I], lo = c - cmd.range / 2, hi = c + cmd.range / 2;
  const double off = s.axis[I].user_offset + s.axis[I].system_offset;
  const Range& r = p_.axes()[I].stroke;
  if (!(lo + off >= r.lower && hi + off <= r.upper))
    return x.reject(Refusal::kStroke, fmt::format("scan of {} over [{}, {}] (with its offsets) leaves its stroke [{}, {}]",
                              p_.axes()[I].name, mm(lo + off), mm(hi + off), mm(r.lower), mm(r.upper)));
  const double v = cmd.range / cmd.duration;
  const operations::SafetyVerdict sv =
      operations::SafetyRules::cruise(i, cmd.range, cmd.duration, cmd_limits_[I].velocity);
  if (!sv.ok())
    return x.reject(Refusal::kSpeed, fmt::format("scan: {} (range over duration)", safety_.describe(sv)));
  operations::AxisPositions q = from;
  q[I] = lo;
  m->waypoints.push_back(x.full(q, 1U << i, x.settle));
  q[I] = hi;
  Waypoint w = x.full(q, 1U << i, 0.0);
  w.velocity[I] = v;
  m->waypoints.push_back(w);
  q[I] = c;
  m->waypoints.push_back(x.full(q, 1U << i, x.settle));
  m->state = MotionState::kScanning;
  m->end_state = MotionState::kReady;
  m->start_time = cmd.start_time;
  return true;
}

std::unique_ptr<Motion> Controller::plan(const Command& cmd, const Status& s, std::uint64_t id, double now,
                                         Answer& refusal) const {
  Plan x(s, refusal, p_);
  x.n = n_;
  x.now = now;
  x.el = elevation_.load();
  x.elevation_time = elevation_time_.load();
  x.stale_limit = c_.elevation_stale;
  x.settle = p_.description().settle_time;
  x.all = (1U << n_) - 1;
  x.m = std::make_unique<Motion>();
  x.m->id = id;
  x.from.resize(static_cast<std::size_t>(n_));
  for (int i = 0; i < n_; ++i) {
    const AxisStatus& a = s.axis[static_cast<std::size_t>(i)];
    x.from[static_cast<std::size_t>(i)] = a.demand - a.user_offset - a.system_offset;
  }
  try {
    const bool planned = std::visit(
        Overloaded{
            [&](const cmd::Setup& c) { return plan_setup_motion(x, c); },
            [&](const cmd::FocusChange& c) { return plan_focus_change_motion(x, c); },
            [&](const cmd::Park&) { return plan_park_motion(x); },
            [&](const cmd::Stop&) { return plan_stop_motion(x); },
            [&](const cmd::Move& c) { return plan_move_motion(x, c); },
            [&](const cmd::Point& c) { return plan_point_motion(x, c); },
            [&](const cmd::BeamSwitch& c) { return plan_beam_switch_motion(x, c); },
            [&](const cmd::Scan& c) { return plan_scan_motion(x, c); },
            [&](const auto& c) {  // not a motion: submit's other handlers take it
              return x.reject(Refusal::kArgument,
                              fmt::format("{} is not a motion command (a defect: submit routes it)",
                                          to_string(std::remove_cvref_t<decltype(c)>::kind)));
            },
        },
        cmd.args());
    if (!planned) return nullptr;
  } catch (const Error& e) {
    refusal = Answer::refuse(refusal_of(e, p_), e.what());
    return nullptr;
  }
  return std::move(x.m);
}


}  // namespace dishmotion::service
