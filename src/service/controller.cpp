#include "dishmotion/service/controller.hpp"

// GCC 12 reports a false -Wrestrict inside std::string's inlined copies here (GCC bug 105329).
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wrestrict"
#endif

#include <fmt/format.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>

#include "dishmotion/core/error.hpp"
#include "dishmotion/xy/track.hpp"

namespace dishmotion::service {

// ---- names -----------------------------------------------------------------------------------------------

std::string_view to_string(Completion c) {
  constexpr std::string_view n[] = {"", "done", "failed", "superseded"};
  return n[static_cast<int>(c)];
}
std::string_view to_string(Event::Kind k) {
  constexpr std::string_view n[] = {"state", "completion", "fault", "warning", "info", "rejection"};
  return n[static_cast<int>(k)];
}

// ---- what the loop is given ------------------------------------------------------------------------------

namespace {
constexpr int kTableSteps = 900;  // elevation table: 0° to 90° every 0.1°
constexpr double kTableStep = units::kPi / 2 / kTableSteps;

struct Waypoint {
  std::array<double, kMaxAxes> target{};
  std::uint32_t mask = 0;                   ///< axes that move to `target`; the others keep their goal
  double hold = 0.0;                        ///< after arrival [s]
  bool trapezoid = false;                   ///< infinite jerk (beam switching: what its S5 checks assume)
  std::array<double, kMaxAxes> velocity{};  ///< per-axis velocity limit for this move (0: the axis's)
};

void copy_text(char* dst, std::size_t n, std::string_view s) {
  const std::size_t k = std::min(n - 1, s.size());
  std::memcpy(dst, s.data(), k);
  dst[k] = '\0';
}
}  // namespace

struct Motion {
  std::uint64_t id = 0;
  MotionState state = MotionState::kStarting, end_state = MotionState::kReady;
  std::string receiver;  ///< set on completion (empty: unchanged)
  double start_time = 0.0;
  std::vector<Waypoint> waypoints;
  bool stop = false;          ///< brake to rest (stop)
  std::vector<double> table;  ///< elevation tracking: (kTableSteps + 1) × axes, NaN where unreachable
  bool clear_table = false;   ///< the motion ends tracking (park, focus change to primary)
  bool program = false;       ///< a program track: the goal follows the queued points
  /// A move: its states are taken from the loop's state when it starts (not from the command side's view,
  /// which may not have seen the commands queued before it): the positioner stays UNCONFIGURED if it is,
  /// or if the motion it supersedes was to leave it so; otherwise it ends READY.
  bool states_from_loop = false;
};

struct Controller::Message {
  enum class Type : std::uint8_t {
    kEnable,
    kDisable,
    kStandby,
    kReset,
    kMotion,
    kOffsets,
    kTracking,
    kFault,
    kConfigure
  };
  Type type = Type::kEnable;
  std::uint64_t id = 0;
  Motion* motion = nullptr;
  int axis = -1;
  FaultKind fault = FaultKind::kDriveFault;
  bool on = false;
  std::array<double, kMaxAxes> user{}, system{};
  std::array<double, kVirtualAxes> virtual_user{}, virtual_system{};
  std::array<motion::Limits, kMaxAxes> limits{};
};

// ---- construction ----------------------------------------------------------------------------------------

namespace {
std::unique_ptr<Hardware> simulated_hardware(const operations::Positioner& p, const ControllerConfig& c,
                                             double now) {
  return std::make_unique<SimulatedHardware>(p, p.rest_at_secondary(), c.ambient, now);
}
}  // namespace

Controller::Controller(operations::Positioner p, ControllerConfig c, double now)
    : Controller(p, c, now, simulated_hardware(p, c, now)) {}

Controller::Controller(operations::Positioner p, ControllerConfig c, double now,
                       std::unique_ptr<Hardware> hardware)
    : p_(std::move(p)), c_(c), hw_(std::move(hardware)), to_loop_(new SpscQueue<Message>(1024)) {
  if (!(c_.period >= 1e-4 && c_.period <= 0.1))
    throw InputError(fmt::format("loop period {} s is outside [1e-4, 0.1] s", c_.period));
  if (!(c_.telemetry_interval >= c_.period && c_.telemetry_interval <= 10))
    throw InputError(fmt::format("telemetry interval {} s must be within [the loop period {} s, 10 s]",
                                 c_.telemetry_interval, c_.period));
  n_ = static_cast<int>(p_.axes().size());
  if (n_ < 1 || n_ > kMaxAxes)
    throw InputError(fmt::format("positioner '{}': {} axes, the service takes 1 to {}", p_.description().name,
                                 n_, kMaxAxes));
  if (!hw_ || hw_->axes() != n_)
    throw InputError(fmt::format("positioner '{}': {} axes, its drives {}", p_.description().name, n_,
                                 hw_ ? hw_->axes() : 0));
  sim_ = hw_->simulation();
  c_.simulated = sim_ != nullptr;
  // The axes taken over where the drives find them.
  hw_->read(now, reading_.data());
  for (int i = 0; i < n_; ++i) {
    const operations::Axis& a = p_.axes()[static_cast<std::size_t>(i)];
    limits_.push_back(a.limits);
    cmd_limits_.push_back(a.limits);
    max_temperature_.push_back(p_.drive_of(a).actuator.motor.max_winding_temperature);
    const double x = reading_[static_cast<std::size_t>(i)].position;
    base_[static_cast<std::size_t>(i)] = x;
    demand_[static_cast<std::size_t>(i)] = motion::State{x, 0.0, 0.0};
  }
  hard_limits_ = limits_;
  zp_ = p_.find_axis("ZP");
  if (p_.has_subreflector())
    for (int k = 0; k < p_.subreflector().axis_count(); ++k)
      subreflector_mask_ |= 1U << p_.subreflector_axis(k);
  s_.axes = n_;
  s_.summary = SummaryState::kStandby;
  s_.time = now_ = last_time_ = demand_time_ = now;
  for (int i = 0; i < n_; ++i) {
    // The status before the first period: the drives' readings (an axis's position is never shown as 0
    // before the loop runs: 0 is outside an XY mount's strokes).
    const DriveReading& r = reading_[static_cast<std::size_t>(i)];
    AxisStatus& a = s_.axis[static_cast<std::size_t>(i)];
    a.demand = base_[static_cast<std::size_t>(i)];
    a.actual = r.position;
    a.temperature = r.temperature;
    a.drive = r.status;
  }
  published_ = s_;
}

Controller::~Controller() {
  Motion* m = nullptr;
  while (retired_.pop(m)) delete m;
  Message msg;
  while (to_loop_->pop(msg)) delete msg.motion;
  if (table_motion_ != motion_) delete table_motion_;
  delete motion_;
}

// ---- any thread ------------------------------------------------------------------------------------------

Status Controller::status() const {
  for (;;) {
    const std::uint64_t a = seq_.load(std::memory_order_acquire);
    if (a & 1U) continue;
    Status s;
    std::atomic_thread_fence(std::memory_order_acquire);
    std::memcpy(static_cast<void*>(&s), &published_, sizeof s);
    std::atomic_thread_fence(std::memory_order_acquire);
    if (seq_.load(std::memory_order_relaxed) == a) return s;
  }
}

void Controller::publish() {
  seq_.fetch_add(1, std::memory_order_relaxed);
  std::atomic_thread_fence(std::memory_order_release);
  std::memcpy(static_cast<void*>(&published_), &s_, sizeof s_);
  std::atomic_thread_fence(std::memory_order_release);
  seq_.fetch_add(1, std::memory_order_release);
}

// ---- command side ----------------------------------------------------------------------------------------

namespace {
std::string mm(double m) { return fmt::format("{:.3f} mm", units::m_to_mm(m)); }
// What a library error thrown while planning means for the command: an axis's stroke (a LimitError on an
// axis's name), another limit or a keyhole (the mechanism cannot reach it), else its arguments.
Refusal refusal_of(const Error& e, const operations::Positioner& p) {
  if (const auto* l = dynamic_cast<const LimitError*>(&e)) {
    for (const operations::Axis& a : p.axes())
      if (l->quantity() == a.name) return Refusal::kStroke;
    return Refusal::kReach;
  }
  return e.kind() == ErrorKind::kSingularity ? Refusal::kReach : Refusal::kArgument;
}
Refusal refusal_of(const operations::SafetyVerdict& v) {
  return v.rule == operations::SafetyRule::kStroke ? Refusal::kStroke : Refusal::kInterlock;
}
// The mirror's pose where the axes are demanded without their offsets (the forward model; virtual-axis
// offsets and scans start from it).
subreflector::ForwardSolution demanded_pose(const operations::Positioner& p, const Status& s) {
  const subreflector::Subreflector& sr = p.subreflector();
  subreflector::ActuatorVector b(sr.axis_count());
  for (int k = 0; k < sr.axis_count(); ++k) {
    const auto I = static_cast<std::size_t>(p.subreflector_axis(k));
    b[k] = s.axis[I].demand - s.axis[I].user_offset - s.axis[I].system_offset;
  }
  return sr.forward(b);
}
}  // namespace

void Controller::braking_envelope(const Status& s, std::array<double, kMaxAxes>& far,
                                  std::array<double, kMaxAxes>& rest) const {
  for (int i = 0; i < n_; ++i) {
    const auto I = static_cast<std::size_t>(i);
    const AxisStatus& a = s.axis[I];
    far[I] = rest[I] = a.demand;
    if (a.demand_velocity == 0.0 && a.demand_acceleration == 0.0) continue;
    const motion::Limits& l = cmd_limits_[I];
    const motion::State from{a.demand, a.demand_velocity,
                             std::clamp(a.demand_acceleration, -l.acceleration, l.acceleration)};
    const motion::StateProfile stop = motion::StateProfile::stop(from, l);
    rest[I] = stop.at(stop.duration()).position;
    // The farthest point from the start on the way (a stop that reverses passes beyond its rest), sampled
    // finely: near its extreme the position is flat (second order in the sampling interval).
    constexpr int kSamples = 256;
    for (int k = 1; k <= kSamples; ++k) {
      const double x = stop.at(stop.duration() * k / kSamples).position;
      if (std::abs(x - a.demand) > std::abs(far[I] - a.demand)) far[I] = x;
    }
  }
}

operations::SafetyVerdict Controller::check_from_motion(const Status& s, const std::array<double, kMaxAxes>& to,
                                                        std::array<double, kMaxAxes>& from) const {
  // A new target supersedes the running motion from the axes' present state: each axis's profile passes no
  // farther than where braking would take it (motion/retarget.hpp: the time-optimal profile to a point behind
  // brakes as hard as it may). So the way to `to` is checked through that envelope.
  std::array<double, kMaxAxes> now{}, far{}, rest{};
  for (int i = 0; i < n_; ++i) now[static_cast<std::size_t>(i)] = s.axis[static_cast<std::size_t>(i)].demand;
  braking_envelope(s, far, rest);
  operations::SafetyVerdict v = safety_.step(now.data(), far.data());
  if (v.ok()) v = safety_.step(far.data(), rest.data());
  if (v.ok()) v = safety_.step(rest.data(), to.data());
  from = rest;
  return v;
}

Answer Controller::check_state(const Command& cmd, const Status& s) const {
  const std::string_view name = to_string(cmd.kind);
  if (p_.xy_mount() && (subreflector_only(cmd.kind) || (cmd.kind == CommandKind::kMove && cmd.pose)))
    return Answer::refuse(
        Refusal::kArgument,
        fmt::format("{}{} is a subreflector positioner's command; '{}' is an XY mount (point, track, "
                    "move by X_mm, Y_mm)",
                    name, cmd.kind == CommandKind::kMove ? " by pose" : "", p_.description().name));
  if (!p_.xy_mount() && xy_only(cmd.kind))
    return Answer::refuse(Refusal::kArgument, fmt::format("{} is an XY mount's command; '{}' is a subreflector "
                                                          "positioner",
                                                          name, p_.description().name));
  if (cmd.kind == CommandKind::kSimulateFault && !sim_)
    return Answer::refuse(Refusal::kArgument, "simulate_fault needs simulated drives: this positioner's are real");
  // The command × state table (commands.hpp), then what depends on more than the two states.
  Answer a = service::check_state(cmd.kind, s.summary, s.motion);
  if (!a.accepted) return a;
  auto no = [&](std::string why) { return Answer::refuse(Refusal::kState, std::move(why)); };
  switch (cmd.kind) {
    case CommandKind::kEnable:
      for (int i = 0; i < n_; ++i) {
        const auto I = static_cast<std::size_t>(i);
        const Range& r = p_.axes()[I].stroke;
        const double x = s.axis[I].actual, tol = p_.description().position_tolerance;
        if (x < r.lower - tol || x > r.upper + tol)
          return Answer::refuse(
              Refusal::kStroke,
              fmt::format("{} is at {:.3f} mm, beyond its stroke [{:.3f}, {:.3f}] mm by more than the "
                          "tolerance {:.3f} mm: bring it back in local mode first",
                          p_.axes()[I].name, units::m_to_mm(x), units::m_to_mm(r.lower),
                          units::m_to_mm(r.upper), units::m_to_mm(tol)));
      }
      break;
    case CommandKind::kConfigure:
      if (s.moving || s.active_command != 0)
        return no(fmt::format("configure only when stationary: the positioner is {}{}", to_string(s.motion),
                              s.moving ? " and moving" : ""));
      break;
    default:
      break;
  }
  return Answer::accept();
}

// A plan being built (Controller::plan): the command, the state it starts from (the demands without their
// offsets), the elevation, and the helpers every family of motion uses.
struct Controller::Plan {
  Plan(const Command& c, const Status& st, Answer& r, const operations::Positioner& pos)
      : cmd(c), s(st), refusal(r), p(pos) {}
  const Command& cmd;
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

bool Controller::plan_setup_motion(Plan& x) const {
  [[maybe_unused]] const Command& cmd = x.cmd;
  [[maybe_unused]] const Status& s = x.s;
  [[maybe_unused]] Motion* const m = x.m.get();
  [[maybe_unused]] const operations::AxisPositions& from = x.from;
  [[maybe_unused]] const double el = x.el;
  [[maybe_unused]] const double settle = x.settle;
  [[maybe_unused]] const std::uint32_t all = x.all;
  [[maybe_unused]] auto reject = [&](Refusal code, std::string why) { return x.reject(code, std::move(why)); };
  [[maybe_unused]] auto need_elevation = [&] { return x.need_elevation(); };
  [[maybe_unused]] auto full = [&](const operations::AxisPositions& to, std::uint32_t mask, double hold) {
    return x.full(to, mask, hold);
  };
  [[maybe_unused]] auto from_plan = [&](const operations::MovePlan& plan) { x.from_plan(plan); };
  [[maybe_unused]] auto table_for = [&](const subreflector::ReceiverTrack& r) { x.table_for(r); };
  if (!need_elevation()) return false;
  const subreflector::ReceiverTrack& r = p_.receiver(cmd.receiver);
  const operations::MovePlan plan = operations::plan_setup(p_, from, cmd.receiver, el);
  from_plan(plan);
  m->state = plan.state == "transfer to primary"     ? MotionState::kTransferToPrimary
             : plan.state == "transfer to secondary" ? MotionState::kTransferToSecondary
                                                     : MotionState::kStarting;
  m->receiver = r.code;
  table_for(r);
  m->clear_table = m->table.empty();
  return true;
}

bool Controller::plan_focus_change_motion(Plan& x) const {
  [[maybe_unused]] const Command& cmd = x.cmd;
  [[maybe_unused]] const Status& s = x.s;
  [[maybe_unused]] Motion* const m = x.m.get();
  [[maybe_unused]] const operations::AxisPositions& from = x.from;
  [[maybe_unused]] const double el = x.el;
  [[maybe_unused]] const double settle = x.settle;
  [[maybe_unused]] const std::uint32_t all = x.all;
  [[maybe_unused]] auto reject = [&](Refusal code, std::string why) { return x.reject(code, std::move(why)); };
  [[maybe_unused]] auto need_elevation = [&] { return x.need_elevation(); };
  [[maybe_unused]] auto full = [&](const operations::AxisPositions& to, std::uint32_t mask, double hold) {
    return x.full(to, mask, hold);
  };
  [[maybe_unused]] auto from_plan = [&](const operations::MovePlan& plan) { x.from_plan(plan); };
  [[maybe_unused]] auto table_for = [&](const subreflector::ReceiverTrack& r) { x.table_for(r); };
  operations::MovePlan plan;
  if (!cmd.strokes.empty()) {
    // To the positions given (the MSCU's set position in the other focus): no receiver, no elevation.
    std::vector<std::pair<std::string, double>> target;
    for (const auto& [i, v] : cmd.strokes)
      target.emplace_back(p_.axes()[static_cast<std::size_t>(i)].name, v);
    plan = operations::plan_focus_change_to(p_, from, cmd.focus, target);
  } else {
    if (!need_elevation()) return false;
    plan = operations::plan_focus_change(p_, from, cmd.focus, el, cmd.receiver);
  }
  from_plan(plan);
  m->state = cmd.focus == operations::Focus::kPrimary ? MotionState::kTransferToPrimary
                                                      : MotionState::kTransferToSecondary;
  m->receiver = plan.receiver;
  if (plan.receiver != "-") table_for(p_.receiver(plan.receiver));  // given positions: no receiver
  m->clear_table = m->table.empty();
  return true;
}

bool Controller::plan_park_motion(Plan& x) const {
  [[maybe_unused]] const Command& cmd = x.cmd;
  [[maybe_unused]] const Status& s = x.s;
  [[maybe_unused]] Motion* const m = x.m.get();
  [[maybe_unused]] const operations::AxisPositions& from = x.from;
  [[maybe_unused]] const double el = x.el;
  [[maybe_unused]] const double settle = x.settle;
  [[maybe_unused]] const std::uint32_t all = x.all;
  [[maybe_unused]] auto reject = [&](Refusal code, std::string why) { return x.reject(code, std::move(why)); };
  [[maybe_unused]] auto need_elevation = [&] { return x.need_elevation(); };
  [[maybe_unused]] auto full = [&](const operations::AxisPositions& to, std::uint32_t mask, double hold) {
    return x.full(to, mask, hold);
  };
  [[maybe_unused]] auto from_plan = [&](const operations::MovePlan& plan) { x.from_plan(plan); };
  [[maybe_unused]] auto table_for = [&](const subreflector::ReceiverTrack& r) { x.table_for(r); };
  // Receivers up first when they are down, then everything to its park together (the safe order).
  operations::AxisPositions to = p_.rest_at_secondary();
  for (const auto& [n, v] : p_.description().focus_change.subreflector_park)
    to[static_cast<std::size_t>(p_.axis_index(n))] = v;
  for (const auto& [n, v] : p_.description().focus_change.receiver_park)
    to[static_cast<std::size_t>(p_.axis_index(n))] = v;
  if (zp_ >= 0 && p_.at_primary(from)) {
    operations::AxisPositions up = from;
    up[static_cast<std::size_t>(zp_)] = to[static_cast<std::size_t>(zp_)];
    m->waypoints.push_back(full(up, 1U << zp_, settle));
  }
  m->waypoints.push_back(full(to, all, settle));
  m->state = MotionState::kParking;
  m->end_state = MotionState::kParked;
  m->receiver = "-";
  m->clear_table = true;
  return true;
}

bool Controller::plan_move_motion(Plan& x) const {
  [[maybe_unused]] const Command& cmd = x.cmd;
  [[maybe_unused]] const Status& s = x.s;
  [[maybe_unused]] Motion* const m = x.m.get();
  [[maybe_unused]] const operations::AxisPositions& from = x.from;
  [[maybe_unused]] const double el = x.el;
  [[maybe_unused]] const double settle = x.settle;
  [[maybe_unused]] const std::uint32_t all = x.all;
  [[maybe_unused]] auto reject = [&](Refusal code, std::string why) { return x.reject(code, std::move(why)); };
  [[maybe_unused]] auto need_elevation = [&] { return x.need_elevation(); };
  [[maybe_unused]] auto full = [&](const operations::AxisPositions& to, std::uint32_t mask, double hold) {
    return x.full(to, mask, hold);
  };
  [[maybe_unused]] auto from_plan = [&](const operations::MovePlan& plan) { x.from_plan(plan); };
  [[maybe_unused]] auto table_for = [&](const subreflector::ReceiverTrack& r) { x.table_for(r); };
  operations::AxisPositions to = from;
  std::uint32_t mask = 0;
  if (cmd.kind == CommandKind::kPoint) {
    // The direction through the mount's kinematics (spec xy-mount.md §2): refused below the elevation
    // limit, at a keyhole, outside the axes' triangles; the strokes are checked below, with the
    // offsets.
    const xy::XyMount* xmp = p_.xy_mount();
    if (xmp == nullptr) return reject(Refusal::kArgument, "point needs an XY mount");
    const xy::XyMount& xm = *xmp;
    const double lim = xm.description().elevation_limit;
    if (!(cmd.elevation >= lim && cmd.elevation <= units::kPi / 2))
      return reject(
          Refusal::kReach,
          fmt::format("point: elevation {:.4f}° is outside [{:.4f}, 90]° (the mount's "
                      "elevation limit)",
                      units::rad_to_deg(cmd.elevation), units::rad_to_deg(lim)));
    const xy::XyPoint q = xm.inverse(cmd.azimuth, cmd.elevation);
    to[0] = q.x;
    to[1] = q.y;
    mask = 3U;
  }
  if (cmd.pose) {
    const subreflector::ActuatorVector a = p_.subreflector().inverse(*cmd.pose);
    for (int k = 0; k < p_.subreflector().axis_count(); ++k) {
      to[static_cast<std::size_t>(p_.subreflector_axis(k))] = a[k];
      mask |= 1U << p_.subreflector_axis(k);
    }
  }
  for (const auto& [i, v] : cmd.strokes) {
    to[static_cast<std::size_t>(i)] = v;
    mask |= 1U << i;
  }
  // Its target and the step to it are checked with every plan's (submit: operations/safety.hpp).
  m->waypoints.push_back(full(to, mask, settle));
  if (cmd.kind == CommandKind::kPoint) {  // a slew: then on source, READY
    m->state = MotionState::kStarting;
    m->end_state = MotionState::kReady;
    m->start_time = 0.0;
    m->clear_table = true;
    return true;
  }
  m->states_from_loop = true;  // set when it starts (apply)
  m->start_time = cmd.start_time;
  m->clear_table = true;
  return true;
}

bool Controller::plan_beam_switch_motion(Plan& x) const {
  [[maybe_unused]] const Command& cmd = x.cmd;
  [[maybe_unused]] const Status& s = x.s;
  [[maybe_unused]] Motion* const m = x.m.get();
  [[maybe_unused]] const operations::AxisPositions& from = x.from;
  [[maybe_unused]] const double el = x.el;
  [[maybe_unused]] const double settle = x.settle;
  [[maybe_unused]] const std::uint32_t all = x.all;
  [[maybe_unused]] auto reject = [&](Refusal code, std::string why) { return x.reject(code, std::move(why)); };
  [[maybe_unused]] auto need_elevation = [&] { return x.need_elevation(); };
  [[maybe_unused]] auto full = [&](const operations::AxisPositions& to, std::uint32_t mask, double hold) {
    return x.full(to, mask, hold);
  };
  [[maybe_unused]] auto from_plan = [&](const operations::MovePlan& plan) { x.from_plan(plan); };
  [[maybe_unused]] auto table_for = [&](const subreflector::ReceiverTrack& r) { x.table_for(r); };
  if (!need_elevation()) return false;
  if (s.receiver[0] == '\0' || s.receiver[0] == '-') {
    return reject(Refusal::kState, "beam_switch needs a Cassegrain receiver set up");
  }
  const operations::BeamSwitchPlan b = operations::plan_beam_switch(
      p_, s.receiver, el, cmd.throw_angle, cmd.dwell, cmd.cycles, cmd.about, c_.ambient);
  if (!b.converged) {
    return reject(Refusal::kReach, fmt::format("beam_switch: no pose for {}'s readings at {:.2f}°",
                                               s.receiver, units::rad_to_deg(el)));
  }
  if (!b.sustainable) {
    return reject(Refusal::kSpeed,
                 b.min_dwell
                 ? fmt::format(
                       "beam_switch: {} fails its S5 check at dwell {} s; the shortest dwell that "
                       "passes is {:.3f} s (cycle {:.3f} s)",
                       b.limiting, cmd.dwell, *b.min_dwell, *b.fastest_cycle)
                 : fmt::format("beam_switch: {} fails its S5 check at any dwell", b.limiting));
  }
  for (int c = 0; c < b.cycles; ++c)
    for (const operations::AxisPositions* q : {&b.plus, &b.minus}) {
      Waypoint w = full(*q, subreflector_mask_, b.settle_time + b.dwell);
      w.trapezoid = true;
      m->waypoints.push_back(w);
    }
  Waypoint back = full(from, subreflector_mask_, 0.0);
  back.trapezoid = true;
  m->waypoints.push_back(back);
  m->state = MotionState::kBeamSwitching;
  m->end_state = s.elevation_tracking ? MotionState::kTracking : MotionState::kReady;
  return true;
}

bool Controller::plan_scan_motion(Plan& x) const {
  [[maybe_unused]] const Command& cmd = x.cmd;
  [[maybe_unused]] const Status& s = x.s;
  [[maybe_unused]] Motion* const m = x.m.get();
  [[maybe_unused]] const operations::AxisPositions& from = x.from;
  [[maybe_unused]] const double el = x.el;
  [[maybe_unused]] const double settle = x.settle;
  [[maybe_unused]] const std::uint32_t all = x.all;
  [[maybe_unused]] auto reject = [&](Refusal code, std::string why) { return x.reject(code, std::move(why)); };
  [[maybe_unused]] auto need_elevation = [&] { return x.need_elevation(); };
  [[maybe_unused]] auto full = [&](const operations::AxisPositions& to, std::uint32_t mask, double hold) {
    return x.full(to, mask, hold);
  };
  [[maybe_unused]] auto from_plan = [&](const operations::MovePlan& plan) { x.from_plan(plan); };
  [[maybe_unused]] auto table_for = [&](const subreflector::ReceiverTrack& r) { x.table_for(r); };
  if (cmd.virtual_axis >= 0) {
    // A virtual axis: the mirror's pose coordinate from −range/2 to +range/2 about the present pose,
    // the actuators at constant speeds on the straight line between the two ends' readings (each at its
    // share of the range over the duration; the pose between the ends is off the line by the
    // mechanism's curvature, second order in the range: below a micrometre over Medicina's focus
    // scans).
    const subreflector::Subreflector& sr = p_.subreflector();
    const subreflector::ForwardSolution f = demanded_pose(p_, s);
    if (!f.converged) return reject(Refusal::kReach, "scan: the mirror's present pose does not converge");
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
      return reject(
          refusal_of(e, p_),
          fmt::format("scan of {} over ±{:.4f} {}: {}", vname,
                      angle ? units::rad_to_deg(cmd.range / 2) : units::m_to_mm(cmd.range / 2),
                      angle ? "°" : "mm", e.what()));
    }
    Waypoint w = full(hi, subreflector_mask_, 0.0);
    for (int i = 0; i < n_; ++i) {
      const auto I = static_cast<std::size_t>(i);
      if (!((subreflector_mask_ >> i) & 1U)) continue;
      const double v = std::abs(hi[I] - lo[I]) / cmd.duration;
      if (!(v <= cmd_limits_[I].velocity))
        return reject(Refusal::kSpeed, fmt::format(
            "scan of {}: {} would move at {:.4f} mm/s, above its limit {:.4f} mm/s "
            "(range over duration)",
            vname, p_.axes()[I].name, units::m_to_mm(v), units::m_to_mm(cmd_limits_[I].velocity)));
      w.velocity[I] = v > 0 ? v : 0.0;
    }
    m->waypoints.push_back(full(lo, subreflector_mask_, settle));
    m->waypoints.push_back(w);
    m->waypoints.push_back(full(mid, subreflector_mask_, settle));
    m->state = MotionState::kScanning;
    m->end_state = MotionState::kReady;
    m->start_time = cmd.start_time;
    return true;
  }
  const int i = cmd.axis;
  const auto I = static_cast<std::size_t>(i);
  const double c = from[I], lo = c - cmd.range / 2, hi = c + cmd.range / 2;
  const double off = s.axis[I].user_offset + s.axis[I].system_offset;
  const Range& r = p_.axes()[I].stroke;
  if (!(lo + off >= r.lower && hi + off <= r.upper))
    return reject(Refusal::kStroke, fmt::format("scan of {} over [{}, {}] (with its offsets) leaves its stroke [{}, {}]",
                              p_.axes()[I].name, mm(lo + off), mm(hi + off), mm(r.lower), mm(r.upper)));
  const double v = cmd.range / cmd.duration;
  if (!(v <= cmd_limits_[I].velocity))
    return reject(
        Refusal::kSpeed,
        fmt::format("scan speed of {} = {:.4f} mm/s is above its limit {:.4f} mm/s (range over "
                    "duration)",
                    p_.axes()[I].name, units::m_to_mm(v), units::m_to_mm(cmd_limits_[I].velocity)));
  operations::AxisPositions q = from;
  q[I] = lo;
  m->waypoints.push_back(full(q, 1U << i, settle));
  q[I] = hi;
  Waypoint w = full(q, 1U << i, 0.0);
  w.velocity[I] = v;
  m->waypoints.push_back(w);
  q[I] = c;
  m->waypoints.push_back(full(q, 1U << i, settle));
  m->state = MotionState::kScanning;
  m->end_state = MotionState::kReady;
  m->start_time = cmd.start_time;
  return true;
}

std::unique_ptr<Motion> Controller::plan(const Command& cmd, const Status& s, std::uint64_t id, double now,
                                         Answer& refusal) const {
  Plan x(cmd, s, refusal, p_);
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
  Motion* const m = x.m.get();
  try {
    switch (cmd.kind) {
      case CommandKind::kSetup:
        if (!plan_setup_motion(x)) return nullptr;
        break;
      case CommandKind::kFocusChange:
        if (!plan_focus_change_motion(x)) return nullptr;
        break;
      case CommandKind::kPark:
        if (!plan_park_motion(x)) return nullptr;
        break;
      case CommandKind::kStop:
        m->stop = true;
        m->state = MotionState::kStopping;
        m->end_state =
            s.motion == MotionState::kUnconfigured ? MotionState::kUnconfigured : MotionState::kReady;
        break;
      case CommandKind::kPoint:
      case CommandKind::kMove:
        if (!plan_move_motion(x)) return nullptr;
        break;
      case CommandKind::kBeamSwitch:
        if (!plan_beam_switch_motion(x)) return nullptr;
        break;
      case CommandKind::kScan:
        if (!plan_scan_motion(x)) return nullptr;
        break;
      default:
        break;
    }
  } catch (const Error& e) {
    refusal = Answer::refuse(refusal_of(e, p_), e.what());
    return nullptr;
  }
  return std::move(x.m);
}


Answer Controller::plan_sky_track(const Command& cmd, Command& track, double now) const {
  const xy::XyMount* xmp = p_.xy_mount();
  if (xmp == nullptr) return Answer::refuse(Refusal::kArgument, "track needs an XY mount");
  const xy::XyMount& xm = *xmp;
  if (c_.site.name.empty()) return Answer::refuse(Refusal::kArgument, "track: no site is configured for this mount");
  if (!(cmd.ra >= 0 && cmd.ra < 2 * units::kPi) || !(std::abs(cmd.dec) <= units::kPi / 2))
    return Answer::refuse(Refusal::kArgument, fmt::format("track: RA {:.6f}° must be in [0, 360)° and Dec {:.6f}° in [-90, 90]°",
                                                      units::rad_to_deg(cmd.ra), units::rad_to_deg(cmd.dec)));
  // Points every track_interval (5 s for the RPA: the sidereal curvature between two points is below a
  // nanometre of stroke), at most kMaxSkyTrackPoints of them; the track ends before the first point the
  // mount cannot follow (below its elevation limit, outside a stroke or a speed, at a keyhole).
  const double dt = p_.description().track_interval;
  const int most = kMaxTrackPoints / 2;
  if (!(cmd.duration >= 0 && std::isfinite(cmd.duration)))
    return Answer::refuse(Refusal::kArgument,
                          fmt::format("track: duration {} s must be >= 0 (0: as long as it can)", cmd.duration));
  const int n = cmd.duration > 0 ? static_cast<int>(std::ceil(cmd.duration / dt)) + 1 : most;
  if (n > most)
    return Answer::refuse(Refusal::kArgument,
                          fmt::format("track: {} s is {} points of {} s, above the {} a track holds ({:.0f} s): "
                                      "send track again to go on",
                                      cmd.duration, n, dt, most, (most - 1) * dt));
  sky::Weather w;
  w.pressure = sky::standard_pressure(c_.site.height);
  sky::Observer observer(c_.site, w, sky::EarthOrientation{});
  sky::Source source;
  source.ra = cmd.ra;
  source.dec = cmd.dec;
  // The first point a little ahead, so that it is not in the past when the loop takes it.
  const double t0 = now + 2 * c_.period;
  const sky::UtcInstant start = sky::from_unix_seconds(t0);
  const xy::Track t = xy::track_source(xm, observer, source, start, (n - 1) * dt, dt);
  track = Command{};
  track.kind = CommandKind::kProgramTrack;
  const double lim = xm.description().elevation_limit;
  for (std::size_t k = 0; k < t.samples.size(); ++k) {
    const xy::TrackSample& q = t.samples[k];
    const unsigned bad = q.flags & ~static_cast<unsigned>(xy::kNearKeyhole);
    if (bad != 0 || q.elevation < lim) {
      if (k == 0)
        return Answer::refuse(Refusal::kReach,
            fmt::format("track: the source is at azimuth {:.3f}°, elevation {:.3f}°, which the "
                               "mount cannot follow now ({}; elevation limit {:.1f}°)",
                               units::rad_to_deg(q.azimuth), units::rad_to_deg(q.elevation),
                               bad ? xy::flag_names(bad) : "below_elevation_limit", units::rad_to_deg(lim)));
      break;
    }
    TrackPoint p;
    p.time = t0 + static_cast<double>(k) * dt;
    p.mask = 3U;
    p.position[0] = q.x;
    p.position[1] = q.y;
    track.points.push_back(p);
  }
  if (track.points.size() < 2)
    return Answer::refuse(Refusal::kReach, "track: the source leaves the reachable sky within one point's interval");
  return Answer::accept();
}

Answer Controller::check_reset(const Status& s) const {
  // Only once the cause is gone.
  // From the published status (the drives belong to the loop thread).
  for (int i = 0; i < n_; ++i) {
    for (int k = 0; k < kFaultKinds; ++k)
      if ((s.axis[static_cast<std::size_t>(i)].simulated >> k) & 1U)
        return Answer::refuse(Refusal::kState,  // the same reset is taken once the cause is gone
                              fmt::format("reset refused: {} on {} is still active",
                                          to_string(static_cast<FaultKind>(k)),
                                          p_.axes()[static_cast<std::size_t>(i)].name));
    const AxisStatus& ax = s.axis[static_cast<std::size_t>(i)];
    if (ax.limits.any())
      return Answer::refuse(Refusal::kState, fmt::format("reset refused: a limit switch of {} is still pressed",
                                                      p_.axes()[static_cast<std::size_t>(i)].name));
  }
  if (estop_.load()) return Answer::refuse(Refusal::kState, "reset refused: the emergency stop is still pressed");
  return Answer::accept();
}

Answer Controller::prepare_offsets(const Command& cmd, const Status& s, double now, Message& msg,
                                   Contribution& pending_contribution) {
  const std::string_view what = to_string(cmd.kind);
  msg.type = Message::Type::kOffsets;
  // From the offsets this side has queued, not the published status: an offset message the loop has not
  // applied yet (two set_offset in one period) must not be undone by the next (found under load).
  msg.user = queued_offsets_.user;
  msg.system = queued_offsets_.system;
  msg.virtual_user = queued_offsets_.virtual_user;
  msg.virtual_system = queued_offsets_.virtual_system;
  auto& dst = cmd.system ? msg.system : msg.user;
  auto& vdst = cmd.system ? msg.virtual_system : msg.virtual_user;
  auto& contribution = virtual_contribution_[cmd.system ? 1 : 0];
  auto& new_contribution = pending_contribution;
  new_contribution = contribution;
  if (cmd.kind == CommandKind::kClearOffset) {
    if (cmd.virtual_axis >= 0) {  // a virtual axis: take back the axis offsets it was converted to
      const auto K = static_cast<std::size_t>(cmd.virtual_axis);
      for (int i = 0; i < n_; ++i)
        dst[static_cast<std::size_t>(i)] -= contribution[K][static_cast<std::size_t>(i)];
      new_contribution[K] = {};
      vdst[K] = 0.0;
    } else {
      for (int i = 0; i < n_; ++i)
        if (cmd.axis < 0 || cmd.axis == i) {
          dst[static_cast<std::size_t>(i)] = 0.0;
          for (auto& c : new_contribution) c[static_cast<std::size_t>(i)] = 0.0;
        }
      if (cmd.axis < 0) vdst = {};
    }
  } else {
    for (const auto& [i, v] : cmd.strokes) {
      dst[static_cast<std::size_t>(i)] = v;
      for (auto& c : new_contribution) c[static_cast<std::size_t>(i)] = 0.0;
    }
    if (!cmd.virtual_offsets.empty()) {
      // A virtual-axis offset becomes the axis offsets that move the mirror's pose by it, from the pose
      // the axes demand now (without offsets): inverse(pose + v·e_k) − inverse(pose), each coordinate on
      // its own (offsets on several coordinates add: exact to second order in the offsets, which for a
      // few mm or hundredths of a degree on Medicina's mechanism is below a micrometre).
      if (!p_.has_subreflector()) return Answer::refuse(Refusal::kArgument, "set_offset: an XY mount has no virtual axes");
      const subreflector::Subreflector& sr = p_.subreflector();
      try {
        const subreflector::ForwardSolution f = demanded_pose(p_, s);
        if (!f.converged) return Answer::refuse(Refusal::kReach, "set_offset: the mirror's present pose does not converge");
        const subreflector::ActuatorVector at = sr.inverse(f.pose);
        for (const auto& [k, v] : cmd.virtual_offsets) {
          subreflector::Pose q = f.pose;
          q[virtual_dof(k)] += v;
          const subreflector::ActuatorVector with = sr.inverse(q);
          const auto K = static_cast<std::size_t>(k);
          for (int j = 0; j < sr.axis_count(); ++j) {
            const auto I = static_cast<std::size_t>(p_.subreflector_axis(j));
            const double c = with[j] - at[j];
            dst[I] += c - new_contribution[K][I];
            new_contribution[K][I] = c;
          }
          vdst[K] = v;
        }
      } catch (const Error& e) {
        return Answer::refuse(Refusal::kReach, fmt::format("set_offset: {}", e.what()));
      }
    }
  }
  // The offsets on the present positions must keep the safety rules (operations/safety.hpp; checked now,
  // and in the loop): a step from the present demands to them.
  {
    std::array<double, kMaxAxes> from{}, to{};
    for (int i = 0; i < n_; ++i) {
      const auto I = static_cast<std::size_t>(i);
      from[I] = s.axis[I].demand;
      to[I] = s.axis[I].demand - s.axis[I].user_offset - s.axis[I].system_offset + msg.user[I] + msg.system[I];
    }
    operations::SafetyVerdict v = safety_.step(from.data(), to.data());
    if (!v.ok())
      return Answer::refuse(refusal_of(v), fmt::format("{}: with the offsets, {}", what, safety_.describe(v)));
    // And a waypoint motion that may still run goes on with these offsets: the loop merges the offsets'
    // change into whichever of its steps is under way (from where the axes are now to that waypoint with
    // the new offsets), then takes the rest with them. Each is checked (a scan taking ZP down while an
    // offset moves the mirror would break the interlock).
    if (s.active_command == last_plan_id_) last_plan_seen_ = true;
    const bool may_run = last_plan_id_ != 0 && (s.active_command == last_plan_id_ ||
                                                (!last_plan_seen_ && now < last_plan_time_ + 1.0));
    std::array<double, kMaxAxes> prev = to, next{};
    for (std::size_t k = 0; may_run && k < last_plan_.size(); ++k) {
      for (int i = 0; i < n_; ++i) {
        const auto I = static_cast<std::size_t>(i);
        next[I] = last_plan_[k][I] + msg.user[I] + msg.system[I];
      }
      v = safety_.step(from.data(), next.data());  // merged into step k, from the present demands
      if (v.ok()) v = safety_.step(prev.data(), next.data());  // step k after the previous, with them
      if (!v.ok())
        return Answer::refuse(refusal_of(v), fmt::format("{}: with the offsets, the running motion's step {}: {}",
                                                         what, k + 1, safety_.describe(v)));
      prev = next;
    }
  }
  return Answer::accept();
}

Answer Controller::prepare_configure(const Command& cmd, Message& msg) {
  msg.type = Message::Type::kConfigure;
  for (int i = 0; i < n_; ++i)
    msg.limits[static_cast<std::size_t>(i)] = cmd_limits_[static_cast<std::size_t>(i)];
  for (const auto& [i, l] : cmd.limits) {
    const motion::Limits& h = hard_limits_[static_cast<std::size_t>(i)];
    const std::string& name = p_.axes()[static_cast<std::size_t>(i)].name;
    if (!(l.velocity > 0 && l.velocity <= h.velocity))
      return Answer::refuse(Refusal::kSpeed,
                            fmt::format("{} speed {:.4f} mm/s is outside (0, {:.4f}] mm/s (the preset's limit)",
                                        name, units::m_to_mm(l.velocity), units::m_to_mm(h.velocity)));
    if (!(l.acceleration > 0 && l.acceleration <= h.acceleration))
      return Answer::refuse(Refusal::kSpeed,
                            fmt::format("{} acceleration {:.4f} mm/s² is outside (0, {:.4f}] mm/s² (the "
                                        "preset's limit)",
                                        name, units::m_to_mm(l.acceleration), units::m_to_mm(h.acceleration)));
    msg.limits[static_cast<std::size_t>(i)] = motion::Limits{l.velocity, l.acceleration, h.jerk};
  }
  // The command side keeps its copy for checks (configure is refused while moving, so no race with the
  // loop that matters: the loop takes the new limits with the message).
  for (int i = 0; i < n_; ++i)
    cmd_limits_[static_cast<std::size_t>(i)] = msg.limits[static_cast<std::size_t>(i)];
  return Answer::accept();
}

Answer Controller::prepare_motion(const Command& cmd, const Status& s, std::uint64_t id, double now, Message& msg,
                                  std::vector<std::array<double, kMaxAxes>>& pending_plan) const {
  const std::string_view what = to_string(cmd.kind);
  Answer refusal;
  std::unique_ptr<Motion> m = plan(cmd, s, id, now, refusal);
  if (!m) return refusal;
  // Every step of the plan, with the offsets that will be added to it, keeps the safety rules
  // (operations/safety.hpp: strokes, the interlock zone, nothing of the mirror or YP moving while the
  // receivers are down), from the present demands on; the plans check their targets without offsets.
  std::array<double, kMaxAxes> at{}, with{}, before{};
  for (int i = 0; i < n_; ++i) {
    const auto I = static_cast<std::size_t>(i);
    at[I] = s.axis[I].demand - s.axis[I].user_offset - s.axis[I].system_offset;
    before[I] = s.axis[I].demand;
  }
  std::vector<std::array<double, kMaxAxes>> steps;
  steps.reserve(m->waypoints.size());
  for (const Waypoint& w : m->waypoints) {
    for (int i = 0; i < n_; ++i) {
      const auto I = static_cast<std::size_t>(i);
      at[I] = w.target[I];  // every axis, as the loop takes it (advance_motion)
      with[I] = at[I] + s.axis[I].user_offset + s.axis[I].system_offset;
    }
    // The first step from the axes' present motion (through its braking envelope), then step by step.
    const operations::SafetyVerdict v =
        steps.empty() ? check_from_motion(s, with, before) : safety_.step(before.data(), with.data());
    if (!v.ok())
      return Answer::refuse(refusal_of(v), fmt::format("{}: {}{}", what, safety_.describe(v),
                                       s.axis[static_cast<std::size_t>(v.axis)].user_offset != 0 ||
                                               s.axis[static_cast<std::size_t>(v.axis)].system_offset != 0
                                           ? " (its offsets included: clear them first?)"
                                           : ""));
    before = with;
    steps.push_back(at);
  }
  pending_plan = std::move(steps);
  msg.type = Message::Type::kMotion;
  msg.motion = m.release();
  return Answer::accept();
}

Answer Controller::submit(const Command& cmd, std::uint64_t id, double now) {
  // Free what the loop is done with.
  Motion* old = nullptr;
  while (retired_.pop(old)) delete old;
  const Status s = status();
  std::vector<std::array<double, kMaxAxes>> pending_plan;  // a waypoint motion's steps, kept once it is sent
  Answer a = check_state(cmd, s);
  if (!a.accepted) return a;
  if (cmd.kind == CommandKind::kTrack) {
    Command track;
    try {
      a = plan_sky_track(cmd, track, now);
    } catch (const Error& e) {
      return Answer::refuse(Refusal::kArgument, fmt::format("track: {}", e.what()));
    }
    if (!a.accepted) return a;
    return submit_program_track(track, s, id, now, true);
  }
  if (cmd.kind == CommandKind::kProgramTrack) return submit_program_track(cmd, s, id, now, false);
  std::array<std::array<double, kMaxAxes>, kVirtualAxes>
      pending_contribution{};  // set_offset's, until queued
  Message msg;
  msg.id = id;
  switch (cmd.kind) {
    case CommandKind::kEnable:
      msg.type = Message::Type::kEnable;
      break;
    case CommandKind::kDisable:
      msg.type = Message::Type::kDisable;
      break;
    case CommandKind::kStandby:
      msg.type = Message::Type::kStandby;
      break;
    case CommandKind::kReset:
      a = check_reset(s);
      if (!a.accepted) return a;
      msg.type = Message::Type::kReset;
      break;
    case CommandKind::kSetOffset:
    case CommandKind::kClearOffset:
      a = prepare_offsets(cmd, s, now, msg, pending_contribution);
      if (!a.accepted) return a;
      break;
    case CommandKind::kElevationTracking:
      msg.type = Message::Type::kTracking;
      msg.on = cmd.on;
      break;
    case CommandKind::kSetElevation:
      if (!(cmd.elevation >= 0 && cmd.elevation <= units::kPi / 2))
        return Answer::refuse(Refusal::kArgument,
                              fmt::format("elevation {:.4f}° is outside [0, 90]°", units::rad_to_deg(cmd.elevation)));
      elevation_.store(cmd.elevation);
      elevation_time_.store(now);
      return Answer::done();
    case CommandKind::kConfigure:
      a = prepare_configure(cmd, msg);
      if (!a.accepted) return a;
      break;
    case CommandKind::kSimulateFault:
      msg.type = Message::Type::kFault;
      msg.axis = cmd.axis;
      msg.fault = cmd.fault;
      msg.on = cmd.on;
      if (cmd.fault == FaultKind::kEmergencyStop) estop_.store(cmd.on);
      break;
    default:
      a = prepare_motion(cmd, s, id, now, msg, pending_plan);
      if (!a.accepted) return a;
      break;
  }
  if (!to_loop_->push(msg)) {
    delete msg.motion;
    return Answer::refuse(Refusal::kQueueFull, "the loop's command queue is full (1024 commands): try again");
  }
  if (msg.type == Message::Type::kMotion) {
    last_motion_id_ = id;
    last_plan_ = std::move(pending_plan);
    last_plan_id_ = id;
    last_plan_time_ = now;
    last_plan_seen_ = false;
  }
  if (msg.type == Message::Type::kOffsets) {
    virtual_contribution_[cmd.system ? 1 : 0] = pending_contribution;
    queued_offsets_ = {msg.user, msg.system, msg.virtual_user, msg.virtual_system};
  }
  return Answer::accept();
}

Answer Controller::submit_program_track(const Command& cmd, const Status& s, std::uint64_t id, double now,
                                        bool restart) {
  // `restart`: a new track even while one runs (an XY mount's track command supersedes the running one).
  Message msg;
  msg.id = id;
  // Appended while a program track runs, or is queued for the loop and not yet started (the command side's
  // own record: the loop's status may not show it yet); otherwise it starts one (superseding what runs). It
  // runs while it is the last motion sent, its points last, the service is enabled, and the loop shows it
  // or nothing newer.
  const bool running =
      !restart && track_id_ != 0 && last_motion_id_ == track_id_ && last_point_time_ > now &&
      s.summary == SummaryState::kEnabled &&
      ((s.active_command == track_id_ && s.motion == MotionState::kTracking) || s.active_command < track_id_);
  double last = running ? last_point_time_ : -1e300;
  const std::uint32_t mask = cmd.points.empty() ? 0 : cmd.points.front().mask;
  if (running && mask != track_mask_)
    return Answer::refuse(Refusal::kArgument, "program_track: the points must name the same axes as the running track's");
  if (cmd.points.size() > static_cast<std::size_t>(kMaxTrackPoints) - points_.size())
    return Answer::refuse(cmd.points.size() > static_cast<std::size_t>(kMaxTrackPoints) ? Refusal::kArgument
                                                                                         : Refusal::kQueueFull,
                          fmt::format("program_track: {} points, but only {} more fit in the queue ({} at most)",
                                      cmd.points.size(), kMaxTrackPoints - points_.size(), kMaxTrackPoints));
  const TrackPoint* prev = nullptr;
  std::array<double, kMaxAxes> from{}, at{};
  for (int i = 0; i < n_; ++i) from[static_cast<std::size_t>(i)] = s.axis[static_cast<std::size_t>(i)].demand;
  for (const TrackPoint& q : cmd.points) {
    if (q.mask != mask) return Answer::refuse(Refusal::kArgument, "program_track: every point must name the same axes");
    if (!(q.time > last))
      return Answer::refuse(Refusal::kArgument,
          fmt::format("program_track: point at {:.3f} is not after the previous one ({:.3f})", q.time, last));
    if (!running && !prev && q.time < now - c_.period)
      return Answer::refuse(Refusal::kArgument, fmt::format("program_track: the first point ({:.3f}) is in the past (now {:.3f})",
                                                      q.time, now));
    // The point as the drives get it (the offsets added; the axes it does not name where they are), a step
    // from the previous point (or the present demands), by the safety rules (operations/safety.hpp).
    for (int i = 0; i < n_; ++i) {
      const auto I = static_cast<std::size_t>(i);
      at[I] = (mask >> i) & 1U ? q.position[I] + s.axis[I].user_offset + s.axis[I].system_offset
                               : s.axis[I].demand;
    }
    // The first point of a new track from the axes' present motion (through its braking envelope).
    const operations::SafetyVerdict safe = !running && !prev ? check_from_motion(s, at, from)
                                                             : safety_.step(from.data(), at.data());
    if (!safe.ok())
      return Answer::refuse(refusal_of(safe),
                            fmt::format("program_track: the point at {:.3f}: {}", q.time, safety_.describe(safe)));
    from = at;
    for (int i = 0; i < n_; ++i) {
      if (!((mask >> i) & 1U)) continue;
      const auto I = static_cast<std::size_t>(i);
      if (prev) {
        const double v = std::abs(q.position[I] - prev->position[I]) / (q.time - prev->time);
        if (!(v < cmd_limits_[I].velocity))
          return Answer::refuse(Refusal::kSpeed,
                                fmt::format("program_track: {} would move at {:.4f} mm/s between {:.3f} and {:.3f}, "
                                            "above its limit {:.4f} mm/s",
                                            p_.axes()[I].name, units::m_to_mm(v), prev->time, q.time,
                                            units::m_to_mm(cmd_limits_[I].velocity)));
      }
    }
    prev = &q;
    last = q.time;
  }
  if (!running) track_id_ = id;
  for (TrackPoint q : cmd.points) {
    q.track = track_id_;
    (void)points_.push(q);
  }
  last_point_time_ = last;
  track_mask_ = mask;
  if (running) return Answer::done();
  auto m = std::make_unique<Motion>();
  m->id = id;
  m->program = true;
  m->state = MotionState::kTracking;
  m->end_state = MotionState::kReady;
  m->clear_table = true;
  msg.type = Message::Type::kMotion;
  msg.motion = m.release();
  if (!to_loop_->push(msg)) {
    delete msg.motion;
    return Answer::refuse(Refusal::kQueueFull, "the loop's command queue is full (1024 commands): try again");
  }
  last_motion_id_ = id;
  return Answer::accept();
}

// ---- loop side -------------------------------------------------------------------------------------------

namespace {
// Records why `bit` of a fault or warning mask is set (the lowest set bit of `bit`).
template <std::size_t N>
void note(std::array<Note, N>& notes, std::uint32_t bit, int axis, const char* text) {
  const auto k = static_cast<std::size_t>(std::countr_zero(bit));
  if (k >= N) return;
  notes[k].axis = static_cast<std::int8_t>(axis);
  copy_text(notes[k].text, sizeof notes[k].text, text);
}
}  // namespace

void Controller::warn(std::uint32_t bit, int axis, const char* text) {
  if (!(s_.warnings & bit)) note(s_.warning_note, bit, axis, text);
  s_.warnings |= bit;
}

void Controller::emit(Event::Kind kind, const char* text, std::uint64_t command, Completion c, int axis,
                      double value, double limit) {
  Event e;
  e.kind = kind;
  e.time = now_;
  e.command = command;
  e.completion = c;
  e.axis = static_cast<std::int8_t>(axis);
  e.value = value;
  e.limit = limit;
  copy_text(e.text, sizeof e.text, text);
  if (!events_.push(e)) warn(kWarnQueueFull, -1, "the record's queue is full: events were lost");
}

void Controller::set_summary(SummaryState st) {
  if (s_.summary == st) return;
  char t[96];
  fmt::format_to_n(t, sizeof t - 1, "summary state {} -> {}", to_string(s_.summary), to_string(st)).out[0] =
      0;
  s_.summary = st;
  emit(Event::Kind::kState, t);
}

void Controller::set_motion(MotionState st) {
  if (s_.motion == st) return;
  char t[96];
  fmt::format_to_n(t, sizeof t - 1, "motion state {} -> {}", to_string(s_.motion), to_string(st)).out[0] = 0;
  s_.motion = st;
  emit(Event::Kind::kState, t);
}

void Controller::retire(Motion* m) {
  // The command side frees retired motions at each submit, so the queue (256) never fills in practice; if it
  // did, the motion is kept (a bounded leak of one motion) rather than freed here, in the loop.
  if (m && !retired_.push(m)) warn(kWarnQueueFull, -1, "the retired-operations queue is full");
}

void Controller::end_motion(Completion c, const char* why) {
  if (!motion_) return;
  emit(Event::Kind::kCompletion, why, motion_->id, c);
  // A motion whose elevation table is still followed stays alive until the table is replaced or cleared.
  if (motion_ != table_motion_) retire(motion_);
  motion_ = nullptr;
  s_.active_command = 0;
  waypoint_ = 0;
  waypoint_since_ = -1;
}

void Controller::interrupt_motion(Completion c, const char* why) {
  // A transient motion state names a motion that is running: once it is cut short the state says where the
  // axes are left. A setup, focus change, slew or park stopped partway leaves no receiver set up and nothing
  // parked (UNCONFIGURED, the receiver cleared); a beam switch or scan leaves its receiver set up (READY); a
  // stop, the state it was stopping to. The stable states stay.
  MotionState st = s_.motion;
  switch (st) {
    case MotionState::kStarting:
    case MotionState::kTransferToPrimary:
    case MotionState::kTransferToSecondary:
    case MotionState::kParking:
      st = MotionState::kUnconfigured;
      s_.receiver[0] = '\0';
      break;
    case MotionState::kBeamSwitching:
    case MotionState::kScanning:
      st = s_.receiver[0] != '\0' ? MotionState::kReady : MotionState::kUnconfigured;
      break;
    case MotionState::kStopping:
      if (motion_ && motion_->stop) st = motion_->end_state;
      break;
    default:
      break;
  }
  end_motion(c, why);
  set_motion(st);
}

void Controller::set_table(Motion* owner) {
  Motion* old = table_motion_;
  table_motion_ = owner;
  track_table_ = owner ? owner->table.data() : nullptr;
  if (old && old != owner && old != motion_) retire(old);
}

void Controller::brake_all() {
  // Every axis to rest within its deceleration limit, from where it is going now.
  for (int i = 0; i < n_; ++i) {
    const auto I = static_cast<std::size_t>(i);
    // A state beyond the (re)configured limits is brought within them by the first segment.
    demand_[I].acceleration =
        std::clamp(demand_[I].acceleration, -limits_[I].acceleration, limits_[I].acceleration);
    const motion::StateProfile stop = motion::StateProfile::stop(demand_[I], limits_[I]);
    profile_goal_[I] = stop.at(stop.duration()).position;
    profile_goal_v_[I] = 0.0;
  }
  std::array<double, kMaxAxes> v{};
  profile_ = motion::Retarget(n_, demand_.data(), profile_goal_.data(), v.data(), limits_.data());
  profile_start_ = demand_time_;  // from the last set point written: continuous at this period
  profile_valid_ = true;
  braking_ = true;
  for (int i = 0; i < n_; ++i)
    base_[static_cast<std::size_t>(i)] = profile_goal_[static_cast<std::size_t>(i)] -
                                         user_[static_cast<std::size_t>(i)] -
                                         system_[static_cast<std::size_t>(i)];
}

void Controller::fault(std::uint32_t bit, int axis, double value, double limit, const char* what) {
  const bool new_bit = !(s_.faults & bit);
  s_.faults |= bit;
  if (new_bit) {
    note(s_.fault_note, bit, axis, what);
    emit(Event::Kind::kFault, what, 0, Completion::kNone, axis, value, limit);
  }
  if (s_.summary == SummaryState::kFault) return;
  interrupt_motion(Completion::kFailed, what);
  set_summary(SummaryState::kFault);
  if (bit == (1U << static_cast<int>(FaultKind::kEmergencyStop))) {
    hw_->error();  // at once: the brakes
    profile_valid_ = false;
  } else {
    brake_all();
  }
}

void Controller::enable(std::uint64_t id) {
  if (s_.summary == SummaryState::kFault) return;
  if (s_.summary == SummaryState::kEnabled) {
    // Already enabled: the motion goes on (taking over from the drives' positions here would step the
    // demands by the following error and stop them dead, beyond every limit).
    emit(Event::Kind::kCompletion, "already enabled", id, Completion::kDone);
    return;
  }
  hw_->activate();
  for (int i = 0; i < n_; ++i) {
    // Take over from where the axes are (no jump on enable). An axis that overshot its stroke by less
    // than the position tolerance (a following error at the end of a move, then a fault) is taken over at
    // the limit, a step within the tolerance; further out, enable was refused (submit).
    const DriveReading& r = reading_[static_cast<std::size_t>(i)];
    const Range& st = p_.axes()[static_cast<std::size_t>(i)].stroke;
    const double x = r.position < st.lower ? st.lower : r.position > st.upper ? st.upper : r.position;
    demand_[static_cast<std::size_t>(i)] = motion::State{x, 0.0, 0.0};
    // The guard's last set point, and the following error this period's checks see: where it took over.
    s_.axis[static_cast<std::size_t>(i)].demand = x;
    s_.axis[static_cast<std::size_t>(i)].error = x - r.position;
    base_[static_cast<std::size_t>(i)] =
        x - user_[static_cast<std::size_t>(i)] - system_[static_cast<std::size_t>(i)];
  }
  demand_time_ = now_;
  profile_valid_ = false;
  if (s_.summary == SummaryState::kStandby) set_summary(SummaryState::kDisabled);
  set_summary(SummaryState::kEnabled);
  emit(Event::Kind::kCompletion, "enabled", id, Completion::kDone);
}

void Controller::start(Motion* motion) {
  if (s_.summary != SummaryState::kEnabled) {
    emit(Event::Kind::kCompletion, "not run: the service left ENABLED before it started", motion->id,
         Completion::kFailed);
    retire(motion);
    return;
  }
  if (motion->states_from_loop) {
    const bool unconfigured = s_.motion == MotionState::kUnconfigured ||
                              (motion_ && motion_->end_state == MotionState::kUnconfigured);
    MotionState st = s_.motion;
    if (st == MotionState::kUnconfigured || st == MotionState::kTracking || st == MotionState::kParked)
      st = MotionState::kStarting;
    motion->state = st;
    motion->end_state = unconfigured ? MotionState::kUnconfigured : MotionState::kReady;
  }
  end_motion(Completion::kSuperseded, "superseded by a new command");
  if (motion->program) {
    ring_head_ = ring_size_ = 0;  // a new program track: the points queued with it follow
    underrun_ = false;
    track_v_.fill(0.0);  // axes it does not name stay at rest
  }
  motion_ = motion;
  if (!motion_->table.empty())
    set_table(motion_);
  else if (motion_->clear_table)
    set_table(nullptr);
  s_.active_command = motion_->id;
  waypoint_ = 0;
  waypoint_since_ = -1;
  braking_ = motion_->stop;
  if (motion_->stop) brake_all();
  profile_valid_ = false;
  set_motion(motion_->state);
}

void Controller::apply(const Message& m) {
  switch (m.type) {
    case Message::Type::kEnable:
      enable(m.id);
      break;
    case Message::Type::kDisable:
    case Message::Type::kStandby:
      interrupt_motion(Completion::kSuperseded, "the drives were disabled");
      hw_->deactivate();
      profile_valid_ = false;
      if (m.type == Message::Type::kStandby) {
        s_.faults = 0;
        set_summary(SummaryState::kStandby);
      } else {
        set_summary(SummaryState::kDisabled);
      }
      emit(Event::Kind::kCompletion, m.type == Message::Type::kStandby ? "standby" : "disabled", m.id,
           Completion::kDone);
      break;
    case Message::Type::kReset:
      hw_->recover();
      // What the drives say now, not at the top of the period (or the cleared fault is seen again).
      hw_->read(now_, reading_.data());
      for (int i = 0; i < n_; ++i) {
        const DriveReading& r = reading_[static_cast<std::size_t>(i)];
        s_.axis[static_cast<std::size_t>(i)].drive = r.status;
        s_.axis[static_cast<std::size_t>(i)].temperature = r.temperature;
        s_.axis[static_cast<std::size_t>(i)].limits = r.limits;
      }
      s_.faults = 0;
      braking_ = false;
      profile_valid_ = false;
      set_summary(SummaryState::kDisabled);
      emit(Event::Kind::kCompletion, "reset: the faults are cleared; enable to move", m.id,
           Completion::kDone);
      break;
    case Message::Type::kOffsets:
      for (int i = 0; i < n_; ++i) {
        user_[static_cast<std::size_t>(i)] = m.user[static_cast<std::size_t>(i)];
        system_[static_cast<std::size_t>(i)] = m.system[static_cast<std::size_t>(i)];
      }
      s_.virtual_user = m.virtual_user;
      s_.virtual_system = m.virtual_system;
      emit(Event::Kind::kCompletion, "offsets applied", m.id, Completion::kDone);
      break;
    case Message::Type::kTracking:
      s_.elevation_tracking = m.on;
      if (m.on && !motion_ && track_table_ && s_.motion == MotionState::kReady)
        set_motion(MotionState::kTracking);
      if (!m.on && s_.motion == MotionState::kTracking) set_motion(MotionState::kReady);
      emit(Event::Kind::kCompletion, m.on ? "elevation tracking on" : "elevation tracking off", m.id,
           Completion::kDone);
      break;
    case Message::Type::kFault:
      if (m.fault == FaultKind::kEmergencyStop) {
        if (m.on) fault(1U << static_cast<int>(FaultKind::kEmergencyStop), -1, 0, 0, "emergency stop");
      } else {
        if (sim_) sim_->simulate(m.fault, m.axis, m.on);
      }
      emit(Event::Kind::kCompletion, m.on ? "simulated fault set" : "simulated fault cleared", m.id,
           Completion::kDone);
      break;
    case Message::Type::kConfigure:
      for (int i = 0; i < n_; ++i)
        limits_[static_cast<std::size_t>(i)] = m.limits[static_cast<std::size_t>(i)];
      profile_valid_ = false;
      emit(Event::Kind::kCompletion, "limits configured", m.id, Completion::kDone);
      break;
    case Message::Type::kMotion:
      start(m.motion);
      break;
  }
}

void Controller::detect_faults() {
  if (s_.summary == SummaryState::kStandby || s_.summary == SummaryState::kOffline) return;
  char t[200];
  for (int i = 0; i < n_; ++i) {
    const auto I = static_cast<std::size_t>(i);
    const AxisStatus& a = s_.axis[I];
    const std::string& name = p_.axes()[I].name;
    const double max_t = max_temperature_[I];
    if (a.drive == DriveStatus::kFault) {
      fmt::format_to_n(t, sizeof t - 1, "{}: drive fault", name).out[0] = 0;
      fault(1U << static_cast<int>(FaultKind::kDriveFault), i, 0, 0, t);
    }
    if (a.drive == DriveStatus::kLinkLost) {
      fmt::format_to_n(t, sizeof t - 1, "{}: link to the drive lost", name).out[0] = 0;
      fault(1U << static_cast<int>(FaultKind::kLinkLoss), i, 0, 0, t);
    }
    if (a.temperature > max_t) {
      fmt::format_to_n(t, sizeof t - 1, "{}: winding at {:.1f} °C, above its limit {:.1f} °C", name,
                       units::kelvin_to_celsius(a.temperature), units::kelvin_to_celsius(max_t))
          .out[0] = 0;
      fault(1U << static_cast<int>(FaultKind::kOvertemperature), i, a.temperature, max_t, t);
    }
    if (a.limits.any()) {
      const bool neg = a.limits.prelimit_negative || a.limits.final_negative;
      const Range& r = p_.axes()[I].stroke;
      fmt::format_to_n(t, sizeof t - 1, "{}: {} limit switch at {:.3f} mm (stroke [{:.3f}, {:.3f}] mm)", name,
                       neg ? "negative" : "positive", units::m_to_mm(a.actual), units::m_to_mm(r.lower),
                       units::m_to_mm(r.upper))
          .out[0] = 0;
      fault(1U << static_cast<int>(FaultKind::kPrelimit), i, a.actual, neg ? r.lower : r.upper, t);
    }
    if (s_.summary == SummaryState::kEnabled && std::abs(a.error) > c_.following_error) {
      fmt::format_to_n(t, sizeof t - 1, "{}: following error {:.3f} mm beyond its limit {:.3f} mm", name,
                       units::m_to_mm(a.error), units::m_to_mm(c_.following_error))
          .out[0] = 0;
      fault(kFaultFollowingError, i, std::abs(a.error), c_.following_error, t);
    }
  }
  // The actual positions against the interlock zone less its tolerance (operations/safety.hpp), on entering
  // it: axes already inside (after a fault, or taken over there) may leave it by the checked way out.
  std::array<double, kMaxAxes> x{};
  for (int i = 0; i < n_; ++i) x[static_cast<std::size_t>(i)] = s_.axis[static_cast<std::size_t>(i)].actual;
  const operations::SafetyVerdict v = safety_.actual(x.data());
  if (!v.ok() && !actual_in_zone_) {
    safety_.describe(v, t, sizeof t);
    fault(kFaultInterlock, v.axis, v.value, v.limit, t);
  }
  actual_in_zone_ = !v.ok();
}

void Controller::goal(int i, double& position, double& velocity) const {
  const auto I = static_cast<std::size_t>(i);
  position = base_[I] + user_[I] + system_[I];
  velocity = motion_ && motion_->program ? track_v_[I] : 0.0;
}

bool Controller::check_set_points(const std::array<double, kMaxAxes>& x) {
  // The last guard: this period's set points, a step from the last ones, by the same rules every command was
  // checked by (operations/safety.hpp). A refusal here is a defect of the command side; the axes brake.
  std::array<double, kMaxAxes> before{};
  for (int i = 0; i < n_; ++i) before[static_cast<std::size_t>(i)] = s_.axis[static_cast<std::size_t>(i)].demand;
  const operations::SafetyVerdict v = safety_.step(before.data(), x.data());
  if (v.ok()) return true;
  ++s_.guard_refusals;
  char why[200], t[240];
  safety_.describe(v, why, sizeof why);
  fmt::format_to_n(t, sizeof t - 1, "set point refused: {}", why).out[0] = '\0';
  fault(kFaultInterlock, v.axis, v.value, v.limit, t);
  return false;
}

void Controller::program_track_goal() {
  // Program track: the points into the ring, those wholly past dropped; the goal interpolated linearly,
  // moving at the segment's speed; before the first point, its position at rest; after the last (an
  // underrun), the last point at rest, with a warning: the profile decelerates to it.
  TrackPoint q;
  while (ring_size_ < kMaxTrackPoints && points_.pop(q)) {
    if (q.track != motion_->id) continue;  // left over from a track that was superseded
    ring_[static_cast<std::size_t>((ring_head_ + ring_size_) % kMaxTrackPoints)] = q;
    ++ring_size_;
  }
  auto at = [&](int k) -> const TrackPoint& {
    return ring_[static_cast<std::size_t>((ring_head_ + k) % kMaxTrackPoints)];
  };
  while (ring_size_ >= 2 && at(1).time <= now_) {
    ring_head_ = (ring_head_ + 1) % kMaxTrackPoints;
    --ring_size_;
  }
  if (ring_size_ > 0) {
    const TrackPoint& a = at(0);
    const bool between = ring_size_ >= 2 && a.time <= now_;
    for (int i = 0; i < n_; ++i) {
      if (!((a.mask >> i) & 1U)) continue;
      const auto I = static_cast<std::size_t>(i);
      if (between) {
        const TrackPoint& b = at(1);
        const double f = (now_ - a.time) / (b.time - a.time);
        base_[I] = a.position[I] + f * (b.position[I] - a.position[I]);
        track_v_[I] = (b.position[I] - a.position[I]) / (b.time - a.time);
      } else {
        base_[I] = a.position[I];
        track_v_[I] = 0.0;
      }
    }
    if (!between && a.time <= now_ && !underrun_) {
      underrun_ = true;
      const char* t = "program track underrun: no point after the last; decelerating to it";
      warn(kWarnTrackUnderrun, -1, t);
      emit(Event::Kind::kWarning, t, 0, Completion::kNone, -1, now_, a.time);
    }
    if (between) {
      underrun_ = false;
      s_.warnings &= ~kWarnTrackUnderrun;
    }
  }
}

void Controller::tracking_goal() {
  bool hold_track = false;
  // Elevation tracking: the receiver's positions at the elevation, linear in the 0.1° table (the
  // polynomials' curvature over 0.1° is far below a nanometre), moving at the table's slope times the
  // elevation rate (the elevation source gives none: zero).
  const double el = s_.elevation;
  const double k = std::clamp(el / kTableStep, 0.0, static_cast<double>(kTableSteps));
  const int k0 = std::min(static_cast<int>(k), kTableSteps - 1);
  const double f = k - k0;
  for (int i = 0; i < n_; ++i) {
    const double a = track_table_[k0 * n_ + i], b = track_table_[(k0 + 1) * n_ + i];
    if (std::isnan(a) || std::isnan(b)) {
      hold_track = true;
      break;
    }
  }
  if (!hold_track && !s_.elevation_stale) {
    std::array<double, kMaxAxes> next{};
    for (int i = 0; i < n_; ++i) {
      const double a = track_table_[k0 * n_ + i], b = track_table_[(k0 + 1) * n_ + i];
      next[static_cast<std::size_t>(i)] = a + f * (b - a);
    }
    // The receiver's positions with the offsets added must stay within the strokes: otherwise hold where
    // the axes are and warn (the target, not the hardware, is at fault; nothing outside is ever written).
    int bad = -1;
    for (int i = 0; i < n_ && bad < 0; ++i) {
      const auto I = static_cast<std::size_t>(i);
      const double x = next[I] + user_[I] + system_[I];
      if (!(x >= p_.axes()[I].stroke.lower && x <= p_.axes()[I].stroke.upper)) bad = i;
    }
    if (bad < 0) {
      base_ = next;
      s_.warnings &= ~kWarnTrackOutOfStroke;
    } else if (!(s_.warnings & kWarnTrackOutOfStroke)) {
      const auto B = static_cast<std::size_t>(bad);
      const double x = next[B] + user_[B] + system_[B];
      const Range& r = p_.axes()[B].stroke;
      char t[200];
      fmt::format_to_n(
          t, sizeof t - 1,
          "tracking holds: {} would be at {:.3f} mm with its offsets at {:.2f}°, outside its stroke "
          "[{:.3f}, {:.3f}] mm",
          p_.axes()[B].name, units::m_to_mm(x), units::rad_to_deg(el), units::m_to_mm(r.lower),
          units::m_to_mm(r.upper))
          .out[0] = 0;
      warn(kWarnTrackOutOfStroke, bad, t);
      emit(Event::Kind::kWarning, t, 0, Completion::kNone, bad, x, x < r.lower ? r.lower : r.upper);
    }
  }
}

void Controller::retarget(const std::array<double, kMaxAxes>& gp, const std::array<double, kMaxAxes>& gv,
                          bool track) {
  bool same = profile_valid_;
  for (int i = 0; i < n_ && same; ++i)
    same = gp[static_cast<std::size_t>(i)] == profile_goal_[static_cast<std::size_t>(i)] &&
           gv[static_cast<std::size_t>(i)] == profile_goal_v_[static_cast<std::size_t>(i)];
  if (!same) {
    std::array<motion::Limits, kMaxAxes> l{};
    const Waypoint* w = motion_ && !motion_->stop && waypoint_ < motion_->waypoints.size()
                            ? &motion_->waypoints[waypoint_]
                            : nullptr;
    for (int i = 0; i < n_; ++i) {
      const auto I = static_cast<std::size_t>(i);
      l[I] = limits_[I];
      if (w && w->trapezoid) l[I].jerk = std::numeric_limits<double>::infinity();
      if (w && w->velocity[I] > 0) l[I].velocity = w->velocity[I];
      // A state beyond the (re)configured limits is brought within them by the profile's first segment.
      demand_[I].acceleration = std::clamp(demand_[I].acceleration, -l[I].acceleration, l[I].acceleration);
    }
    // From the last set point written (one period ago): this period's set point continues it.
    const bool following = track || (motion_ && motion_->program);
    // The goal is where the target is now, moving at gv; the profile starts at the last set point's time.
    std::array<double, kMaxAxes> g0{};
    for (int i = 0; i < n_; ++i)
      g0[static_cast<std::size_t>(i)] =
          gp[static_cast<std::size_t>(i)] - gv[static_cast<std::size_t>(i)] * (now_ - demand_time_);
    profile_ = motion::Retarget(n_, demand_.data(), g0.data(), gv.data(), l.data(), !following);
    profile_start_ = demand_time_;
    profile_goal_ = gp;
    profile_goal_v_ = gv;
    profile_valid_ = true;
  }
}

void Controller::progress(bool arrived, const std::array<double, kMaxAxes>& x) {
  if (braking_ && arrived) {
    braking_ = false;
    if (s_.summary == SummaryState::kFault) {
      hw_->deactivate();  // at rest: the brakes hold it
    } else if (motion_ && motion_->stop) {
      set_motion(motion_->end_state);
      end_motion(Completion::kDone, "stopped: every axis at rest");
    }
  }
  if (motion_ && motion_->program) {
    if (underrun_ && arrived) {
      set_motion(MotionState::kReady);
      end_motion(Completion::kDone, "program track ended (no more points): at rest on the last point");
    }
    return;
  }
  if (!motion_ || motion_->stop || !arrived) return;
  // At a waypoint: its hold (the settling, then a dwell) runs from the end of the move, as in the plans; it
  // ends once the hold is over and every axis is within the tolerance of its set point.
  if (waypoint_since_ < 0) waypoint_since_ = now_;
  if (now_ - waypoint_since_ + 1e-6 < motion_->waypoints[waypoint_].hold) return;
  bool within = true;
  for (int i = 0; i < n_; ++i)
    within = within && std::abs(s_.axis[static_cast<std::size_t>(i)].actual -
                                x[static_cast<std::size_t>(i)]) <= p_.description().position_tolerance;
  if (!within) return;
  ++waypoint_;
  waypoint_since_ = -1;
  if (waypoint_ < motion_->waypoints.size()) return;
  // Done.
  if (!motion_->receiver.empty()) copy_text(s_.receiver, sizeof s_.receiver, motion_->receiver);
  MotionState end = motion_->end_state;
  if (end == MotionState::kReady && s_.elevation_tracking && track_table_) end = MotionState::kTracking;
  set_motion(end);
  end_motion(Completion::kDone, "done");
}

void Controller::advance_motion() {
  // The goal of every axis, and whether the present profile still leads to it.
  std::array<double, kMaxAxes> gp{}, gv{};
  const bool track =
      !motion_ && !braking_ && s_.elevation_tracking && track_table_ && s_.motion == MotionState::kTracking;
  if (motion_ && !motion_->stop && now_ >= motion_->start_time && waypoint_ < motion_->waypoints.size()) {
    // Every axis to the waypoint's position, those it does not move included: where the plan (and its check
    // on the command side) has them, not where a superseded motion was taking them.
    const Waypoint& w = motion_->waypoints[waypoint_];
    for (int i = 0; i < n_; ++i) base_[static_cast<std::size_t>(i)] = w.target[static_cast<std::size_t>(i)];
  }
  if (motion_ && motion_->program) program_track_goal();
  if (track) tracking_goal();
  for (int i = 0; i < n_; ++i) goal(i, gp[static_cast<std::size_t>(i)], gv[static_cast<std::size_t>(i)]);
  if (!braking_) retarget(gp, gv, track);
  // The set points of this period.
  std::array<double, kMaxAxes> x{}, v{}, a{};
  profile_.sample(now_ - profile_start_, x.data(), v.data(), a.data());
  const bool arrived = now_ - profile_start_ >= profile_.duration();
  if (!check_set_points(x)) {
    // Refused: hold the last accepted set points (fault() has latched FAULT and braked what can brake).
    for (int i = 0; i < n_; ++i) {
      const auto I = static_cast<std::size_t>(i);
      demand_[I] = motion::State{s_.axis[I].demand, 0.0, 0.0};
      base_[I] = s_.axis[I].demand - user_[I] - system_[I];
    }
    profile_valid_ = false;
    braking_ = false;
    // No set point can be trusted now: the brakes, at once (as for an emergency stop).
    hw_->error();
    demand_time_ = now_;
    return;
  }
  for (int i = 0; i < n_; ++i) {
    const auto I = static_cast<std::size_t>(i);
    demand_[I] = motion::State{x[I], v[I], a[I]};
    set_point_[I] = SetPoint{x[I], v[I], a[I]};
  }
  hw_->write(set_point_.data());
  demand_time_ = now_;
  s_.moving = !arrived;
  progress(arrived, x);
}

namespace {
// Every cache line of [p, p + n) fetched into the cache (a prefetch: no value is read, so bytes never
// written, such as a profile's unused segments, are no concern).
void touch(const void* p, std::size_t n) {
  const auto* b = static_cast<const char*>(p);
  for (std::size_t k = 0; k < n; k += 64) __builtin_prefetch(b + k, 0, 3);
  if (n) __builtin_prefetch(b + n - 1, 0, 3);
}
}  // namespace

void Controller::warm() const {
  // All of this object (its status, the published copy, the profile, the tables' headers: 15 KB), each drive,
  // and the queues' next slots: after 10 ms of other threads on this core they are out of the L1 and L2
  // caches, and a period that starts cold takes twice as long, four times at p99 (bench_service: compute
  // p50 7 µs, p99 35 µs at 100 Hz in real time against 3.5 and 9 µs on a 10× simulated clock, the same
  // work; warmed, 2–3 and 11–25 µs).
  touch(this, sizeof *this);
  double rehearsed = hw_->warm(c_.period);  // the back-end's code and data too, nothing changed
  // And a retarget from where the axes are to the current goal (the loop's heaviest call when the goal moves
  // every period, as in elevation tracking): its code into the cache; the result is not used.
  if (profile_valid_) {
    try {
      const motion::Retarget r(n_, demand_.data(), profile_goal_.data(), profile_goal_v_.data(),
                               limits_.data(), false);
      rehearsed += r.duration();
    } catch (const InputError&) {  // not for the loop to act on: step() plans (and checks) for itself
    }
  }
  touch(to_loop_->next_pop_slot(), sizeof(Message));
  touch(samples_.next_push_slot(), sizeof(Sample));
  touch(events_.next_push_slot(), sizeof(Event));
  double sink = rehearsed;
  for (int i = 0; i < n_; ++i) {
    const auto I = static_cast<std::size_t>(i);
    sink += reading_[I].position + s_.axis[I].demand + base_[I] + user_[I] + system_[I];
    if (profile_valid_) sink += profile_.axis(i).at(now_ - profile_start_).position;
    sink += limits_[I].velocity;
  }
  if (track_table_) sink += track_table_[0];
  if (motion_ && waypoint_ < motion_->waypoints.size()) sink += motion_->waypoints[waypoint_].target[0];
  const volatile double keep = sink;  // the rehearsals and reads are the point: keep them
  (void)keep;
}

void Controller::step(double now) {
  now_ = now;
  // Read the drives.
  if (sim_) sim_->set_elevation(s_.elevation_known ? s_.elevation : units::kReferenceElevation);
  hw_->read(now, reading_.data());
  for (int i = 0; i < n_; ++i) {
    const auto I = static_cast<std::size_t>(i);
    const DriveReading& r = reading_[I];
    AxisStatus& a = s_.axis[I];
    a.actual = r.position;
    a.speed = r.speed;
    a.current = r.current;
    a.torque = r.torque;
    a.temperature = r.temperature;
    a.limits = r.limits;
    a.drive = r.status;
    a.error = a.demand - a.actual;
    a.simulated = sim_ ? sim_->simulated(i) : 0;
  }
  // The elevation source.
  const double et = elevation_time_.load(std::memory_order_relaxed);
  s_.elevation_known = et >= 0;
  if (s_.elevation_known) s_.elevation = elevation_.load(std::memory_order_relaxed);
  const bool stale = s_.elevation_known && now - et > c_.elevation_stale;
  if (stale && !s_.elevation_stale) {
    char t[120];
    fmt::format_to_n(t, sizeof t - 1, "elevation stale: no set_elevation for {:.1f} s (limit {} s); holding",
                     now - et, c_.elevation_stale)
        .out[0] = 0;
    note(s_.warning_note, kWarnElevationStale, -1, t);
    emit(Event::Kind::kWarning, t, 0, Completion::kNone, -1, now - et, c_.elevation_stale);
  }
  s_.elevation_stale = stale;
  s_.warnings = (s_.warnings & ~kWarnElevationStale) | (stale ? kWarnElevationStale : 0U);
  // Commands.
  Message m;
  for (int k = 0; k < 64 && to_loop_->pop(m); ++k) apply(m);
  detect_faults();
  // Motion.
  const bool powered =
      s_.summary == SummaryState::kEnabled || (s_.summary == SummaryState::kFault && braking_);
  if (powered) {
    try {
      advance_motion();
    } catch (const std::exception& e) {
      // Nothing in the motion should throw (every input is checked before it reaches the loop); if something
      // does, the drives brake at once and the service latches FAULT rather than the thread dying.
      hw_->error();
      braking_ = false;
      profile_valid_ = false;
      char t[200];
      fmt::format_to_n(t, sizeof t - 1, "internal error in the loop: drives braked: {}", e.what()).out[0] = 0;
      fault(kFaultInterlock, -1, 0, 0, t);
    }
  } else {
    // No motion and no set points: the drives are off (their brakes hold). The demand stays the last set
    // point written; enabling takes over from where the axes are.
    demand_time_ = now;
    s_.moving = false;
  }
  for (int i = 0; i < n_; ++i) {
    const auto I = static_cast<std::size_t>(i);
    s_.axis[I].demand = demand_[I].position;
    s_.axis[I].demand_velocity = demand_[I].velocity;
    s_.axis[I].demand_acceleration = demand_[I].acceleration;
    s_.axis[I].user_offset = user_[I];
    s_.axis[I].system_offset = system_[I];
  }
  s_.time = now;
  ++s_.periods;
  publish();
  // Half a period of slack: times near 1.8e9 s carry only ~2.4e-7 s of resolution.
  if (now - last_sample_ >= c_.telemetry_interval - 0.5 * c_.period) {
    last_sample_ = now;
    Sample q;
    q.time = now;
    q.summary = s_.summary;
    q.motion = s_.motion;
    q.elevation = s_.elevation_known ? s_.elevation : std::nan("");  // NULL in the record when unknown
    q.faults = s_.faults;
    q.warnings = s_.warnings;
    q.axes = n_;
    q.axis = s_.axis;
    if (!samples_.push(q)) warn(kWarnQueueFull, -1, "the record's queue is full: samples were lost");
  }
}

}  // namespace dishmotion::service
