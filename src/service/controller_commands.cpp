// The controller's command side (controller.hpp): a command checked against the state, the safety rules and
// the limits, planned, and handed to the loop; one handler per family of commands.
#include "controller_internal.hpp"

namespace dishmotion::service {

// ---- command side ----------------------------------------------------------------------------------------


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
  const CommandKind kind = cmd.kind();
  const std::string_view name = to_string(kind);
  const cmd::Move* move = cmd.get<cmd::Move>();
  if (p_.xy_mount() && (subreflector_only(kind) || (move && move->pose)))
    return Answer::refuse(
        Refusal::kArgument,
        fmt::format("{}{} is a subreflector positioner's command; '{}' is an XY mount (point, track, "
                    "move by X_mm, Y_mm)",
                    name, move ? " by pose" : "", p_.description().name));
  if (!p_.xy_mount() && xy_only(kind))
    return Answer::refuse(Refusal::kArgument, fmt::format("{} is an XY mount's command; '{}' is a subreflector "
                                                          "positioner",
                                                          name, p_.description().name));
  if (kind == CommandKind::kSimulateFault && !sim_)
    return Answer::refuse(Refusal::kArgument, "simulate_fault needs simulated drives: this positioner's are real");
  // The command × state table (commands.hpp), then what depends on more than the two states.
  Answer a = service::check_state(kind, s.summary, s.motion);
  if (!a.accepted) return a;
  auto no = [&](std::string why) { return Answer::refuse(Refusal::kState, std::move(why)); };
  switch (kind) {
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

Answer Controller::plan_sky_track(const cmd::Track& cmd, cmd::ProgramTrack& track, double now) const {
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
  track = cmd::ProgramTrack{};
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
  if (estop_.load() || s.estop_input)
    return Answer::refuse(Refusal::kState, "reset refused: the emergency stop is still pressed");
  return Answer::accept();
}

void Controller::queued_offsets_into(Message& msg) const {
  msg.type = Message::Type::kOffsets;
  // From the offsets this side has queued, not the published status: an offset message the loop has not
  // applied yet (two set_offset in one period) must not be undone by the next (found under load).
  msg.user = queued_offsets_.user;
  msg.system = queued_offsets_.system;
  msg.virtual_user = queued_offsets_.virtual_user;
  msg.virtual_system = queued_offsets_.virtual_system;
}

void Controller::clear_offsets(const cmd::ClearOffset& cmd, Message& msg, Contribution& pending) const {
  queued_offsets_into(msg);
  auto& dst = cmd.system ? msg.system : msg.user;
  auto& vdst = cmd.system ? msg.virtual_system : msg.virtual_user;
  const Contribution& contribution = virtual_contribution_[cmd.system ? 1 : 0];
  pending = contribution;
  if (cmd.virtual_axis >= 0) {  // a virtual axis: take back the axis offsets it was converted to
    const auto K = static_cast<std::size_t>(cmd.virtual_axis);
    for (int i = 0; i < n_; ++i) dst[static_cast<std::size_t>(i)] -= contribution[K][static_cast<std::size_t>(i)];
    pending[K] = {};
    vdst[K] = 0.0;
    return;
  }
  for (int i = 0; i < n_; ++i)
    if (cmd.axis < 0 || cmd.axis == i) {
      dst[static_cast<std::size_t>(i)] = 0.0;
      for (auto& c : pending) c[static_cast<std::size_t>(i)] = 0.0;
    }
  if (cmd.axis < 0) vdst = {};
}

Answer Controller::set_offsets(const cmd::SetOffset& cmd, const Status& s, Message& msg,
                               Contribution& pending) const {
  queued_offsets_into(msg);
  auto& dst = cmd.system ? msg.system : msg.user;
  auto& vdst = cmd.system ? msg.virtual_system : msg.virtual_user;
  pending = virtual_contribution_[cmd.system ? 1 : 0];
  for (const auto& [i, v] : cmd.axes) {
    dst[static_cast<std::size_t>(i)] = v;
    for (auto& c : pending) c[static_cast<std::size_t>(i)] = 0.0;
  }
  if (cmd.virtual_axes.empty()) return Answer::accept();
  // A virtual-axis offset becomes the axis offsets that move the mirror's pose by it, from the pose the axes
  // demand now (without offsets): inverse(pose + v·e_k) − inverse(pose), each coordinate on its own (offsets
  // on several coordinates add: exact to second order in the offsets, which for a few mm or hundredths of a
  // degree on Medicina's mechanism is below a micrometre).
  if (!p_.has_subreflector()) return Answer::refuse(Refusal::kArgument, "set_offset: an XY mount has no virtual axes");
  const subreflector::Subreflector& sr = p_.subreflector();
  try {
    const subreflector::ForwardSolution f = demanded_pose(p_, s);
    if (!f.converged) return Answer::refuse(Refusal::kReach, "set_offset: the mirror's present pose does not converge");
    const subreflector::ActuatorVector at = sr.inverse(f.pose);
    for (const auto& [k, v] : cmd.virtual_axes) {
      subreflector::Pose q = f.pose;
      q[virtual_dof(k)] += v;
      const subreflector::ActuatorVector with = sr.inverse(q);
      const auto K = static_cast<std::size_t>(k);
      for (int j = 0; j < sr.axis_count(); ++j) {
        const auto I = static_cast<std::size_t>(p_.subreflector_axis(j));
        const double c = with[j] - at[j];
        dst[I] += c - pending[K][I];
        pending[K][I] = c;
      }
      vdst[K] = v;
    }
  } catch (const Error& e) {
    return Answer::refuse(Refusal::kReach, fmt::format("set_offset: {}", e.what()));
  }
  return Answer::accept();
}

Answer Controller::check_offsets(std::string_view what, const Status& s, double now, const Message& msg) {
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

Answer Controller::prepare_configure(const cmd::Configure& cmd, Message& msg) {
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
  return Answer::accept();  // the command side's copy (cmd_limits_) follows once queued (submit)
}

Answer Controller::prepare_fault(const cmd::SimulateFault& cmd, Message& msg) {
  msg.type = Message::Type::kFault;
  msg.axis = cmd.axis;
  msg.fault = cmd.fault;
  msg.on = cmd.on;
  return Answer::accept();  // a simulated e-stop's input (estop_) follows once queued (submit)
}

Answer Controller::set_elevation(const cmd::SetElevation& cmd, double now, const Commit& commit) {
  if (!(cmd.elevation >= 0 && cmd.elevation <= units::kPi / 2))
    return Answer::refuse(Refusal::kArgument,
                          fmt::format("elevation {:.4f}° is outside [0, 90]°", units::rad_to_deg(cmd.elevation)));
  if (const Answer r = commit(Answer::done()); !r.accepted) return r;
  elevation_.store(cmd.elevation);
  elevation_time_.store(now);
  return Answer::done();
}

Answer Controller::prepare_motion(const Command& cmd, const Status& s, std::uint64_t id, double now, Message& msg,
                                  std::vector<std::array<double, kMaxAxes>>& pending_plan) const {
  const std::string_view what = to_string(cmd.kind());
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

Answer Controller::submit(const Command& command, std::uint64_t id, double now, const Record& record) {
  auto durable = [&](const Answer& a) {
    if (!record) return a;
    std::string why = record(a);
    return why.empty() ? a : Answer::refuse(Refusal::kStore, std::move(why));
  };
  bool recorded = false;
  const Answer a = decide(command, id, now, [&](const Answer& acceptance) {
    recorded = true;
    return durable(acceptance);
  });
  // A refusal (by the checks, or a full queue found before the record): recorded as well.
  return recorded ? a : durable(a);
}

Answer Controller::decide(const Command& command, std::uint64_t id, double now, const Commit& commit) {
  // Free what the loop is done with.
  Motion* old = nullptr;
  while (retired_.pop(old)) delete old;
  const Status s = status();
  Answer a = check_state(command, s);
  if (!a.accepted) return a;
  // Those that send no message of their own.
  if (const auto* c = command.get<cmd::Track>()) {
    cmd::ProgramTrack track;
    try {
      a = plan_sky_track(*c, track, now);
    } catch (const Error& e) {
      return Answer::refuse(Refusal::kArgument, fmt::format("track: {}", e.what()));
    }
    if (!a.accepted) return a;
    return submit_program_track(track, s, id, now, true, commit);
  }
  if (const auto* c = command.get<cmd::ProgramTrack>())
    return submit_program_track(*c, s, id, now, false, commit);
  if (const auto* c = command.get<cmd::SetElevation>()) return set_elevation(*c, now, commit);
  // The others: a message for the loop, filled by the command's handler.
  Message msg;
  msg.id = id;
  Contribution pending_contribution{};                     // the offsets' virtual contributions, until queued
  bool offsets_system = false;                             // whose they are: system (true) or user
  std::vector<std::array<double, kMaxAxes>> pending_plan;  // a waypoint motion's steps, kept once it is sent
  auto message = [&](Message::Type t) {
    msg.type = t;
    return Answer::accept();
  };
  a = std::visit(
      Overloaded{
          [&](const cmd::Enable&) { return message(Message::Type::kEnable); },
          [&](const cmd::Disable&) { return message(Message::Type::kDisable); },
          [&](const cmd::Standby&) { return message(Message::Type::kStandby); },
          [&](const cmd::Reset&) {
            const Answer r = check_reset(s);
            return r.accepted ? message(Message::Type::kReset) : r;
          },
          [&](const cmd::SetOffset& c) {
            offsets_system = c.system;
            const Answer r = set_offsets(c, s, msg, pending_contribution);
            return r.accepted ? check_offsets("set_offset", s, now, msg) : r;
          },
          [&](const cmd::ClearOffset& c) {
            offsets_system = c.system;
            clear_offsets(c, msg, pending_contribution);
            return check_offsets("clear_offset", s, now, msg);
          },
          [&](const cmd::ElevationTracking& c) {
            msg.on = c.on;
            return message(Message::Type::kTracking);
          },
          [&](const cmd::Configure& c) { return prepare_configure(c, msg); },
          [&](const cmd::SimulateFault& c) { return prepare_fault(c, msg); },
          [&](const auto&) { return prepare_motion(command, s, id, now, msg, pending_plan); },
      },
      command.args());
  if (!a.accepted) return a;
  // Room in the queue first (this side is its only producer: the room stays until the push), then the
  // record, then the loop.
  std::unique_ptr<Motion> owned(msg.motion);
  if (to_loop_->size() >= to_loop_->capacity())
    return Answer::refuse(Refusal::kQueueFull, "the loop's command queue is full (1024 commands): try again");
  if (const Answer r = commit(a); !r.accepted) return r;
  if (!to_loop_->push(msg))
    return Answer::refuse(Refusal::kQueueFull, "the loop's command queue is full (1024 commands): try again");
  (void)owned.release();  // the loop's now
  if (msg.type == Message::Type::kConfigure) {
    // The command side keeps its copy for checks (configure is refused while moving, so no race with the
    // loop that matters: the loop takes the new limits with the message).
    for (int i = 0; i < n_; ++i) cmd_limits_[static_cast<std::size_t>(i)] = msg.limits[static_cast<std::size_t>(i)];
  }
  if (msg.type == Message::Type::kFault && msg.fault == FaultKind::kEmergencyStop) estop_.store(msg.on);
  if (msg.type == Message::Type::kMotion) {
    last_motion_id_ = id;
    last_plan_ = std::move(pending_plan);
    last_plan_id_ = id;
    last_plan_time_ = now;
    last_plan_seen_ = false;
  }
  if (msg.type == Message::Type::kOffsets) {
    virtual_contribution_[offsets_system ? 1 : 0] = pending_contribution;
    queued_offsets_ = {msg.user, msg.system, msg.virtual_user, msg.virtual_system};
  }
  return Answer::accept();
}

Answer Controller::submit_program_track(const cmd::ProgramTrack& cmd, const Status& s, std::uint64_t id, double now,
                                        bool restart, const Commit& commit) {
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
        const operations::SafetyVerdict sv = operations::SafetyRules::follow(
            i, q.position[I] - prev->position[I], q.time - prev->time, cmd_limits_[I].velocity);
        if (!sv.ok())
          return Answer::refuse(Refusal::kSpeed, fmt::format("program_track: between {:.3f} and {:.3f}, {}",
                                                             prev->time, q.time, safety_.describe(sv)));
      }
    }
    prev = &q;
    last = q.time;
  }
  // Room for the points (checked above) and, for a new track, in the loop's queue; then the record; then
  // the points and the loop (this side is the only producer of both queues: the room stays).
  if (!running && to_loop_->size() >= to_loop_->capacity())
    return Answer::refuse(Refusal::kQueueFull, "the loop's command queue is full (1024 commands): try again");
  if (const Answer r = commit(running ? Answer::done() : Answer::accept()); !r.accepted) return r;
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
  msg.motion = m.get();
  if (!to_loop_->push(msg))
    return Answer::refuse(Refusal::kQueueFull, "the loop's command queue is full (1024 commands): try again");
  (void)m.release();  // the loop's now
  last_motion_id_ = id;
  return Answer::accept();
}

}  // namespace dishmotion::service
