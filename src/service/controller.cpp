#include "controller_internal.hpp"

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
  s_.estop_input = hw_->emergency_stop();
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
  hw_->faulted(st == SummaryState::kFault);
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
  const bool at_once = (bit & kFaultsStopAtOnce) != 0;
  if (s_.summary == SummaryState::kFault) {
    // Already braking to rest for an earlier fault: one that stops at once cuts the braking short.
    if (at_once && braking_) stop_at_once();
    return;
  }
  interrupt_motion(Completion::kFailed, what);
  set_summary(SummaryState::kFault);
  if (at_once)
    stop_at_once();
  else
    brake_all();
}

void Controller::stop_at_once() {
  hw_->error();  // every amplifier off in this period: the brakes
  braking_ = false;
  profile_valid_ = false;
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
  s_.applied = m.id;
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
  if (s_.estop_input) fault(1U << static_cast<int>(FaultKind::kEmergencyStop), -1, 0, 0, "emergency stop (the drives' chain)");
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
      // A final switch is its own fault (it cuts the drive's power: kFaultsStopAtOnce); a pre-limit one the
      // prelimit fault, braked to rest.
      const bool final = a.limits.final_negative || a.limits.final_positive;
      const bool neg = final ? a.limits.final_negative : a.limits.prelimit_negative;
      const Range& r = p_.axes()[I].stroke;
      fmt::format_to_n(t, sizeof t - 1, "{}: {} {}limit switch at {:.3f} mm (stroke [{:.3f}, {:.3f}] mm)", name,
                       neg ? "negative" : "positive", final ? "final " : "pre-", units::m_to_mm(a.actual),
                       units::m_to_mm(r.lower), units::m_to_mm(r.upper))
          .out[0] = 0;
      fault(final ? kFaultLimitSwitch : 1U << static_cast<int>(FaultKind::kPrelimit), i, a.actual,
            neg ? r.lower : r.upper, t);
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
    // No set point can be trusted now: the brakes, at once (as for an emergency stop).
    stop_at_once();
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
  s_.estop_input = hw_->emergency_stop();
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
  // The record (the command side's word): an event when it starts failing and when it is written again.
  const bool store = store_failing_.load(std::memory_order_relaxed);
  if (store != ((s_.warnings & kWarnStore) != 0)) {
    const char* t = store ? "the record cannot be written: commands are refused (code store)"
                          : "the record is written again: commands are taken";
    if (store) note(s_.warning_note, kWarnStore, -1, t);
    emit(Event::Kind::kWarning, t, 0, Completion::kNone, -1, 0, 0);
    s_.warnings ^= kWarnStore;
  }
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
      char t[200];
      fmt::format_to_n(t, sizeof t - 1, "internal error in the loop: drives braked: {}", e.what()).out[0] = 0;
      fault(kFaultInterlock, -1, 0, 0, t);
      stop_at_once();  // after fault(), which would brake under control: this motion cannot be trusted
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
