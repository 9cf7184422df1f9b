// The control loop in-process on a simulated clock (service/controller.hpp): states and rules of spec §2,
// the safety rules of §4, and 100 000 seeded random commands (valid and invalid, any state) with random
// faults against the loop, checking every period's set points against the strokes and the focus-change
// interlocks, and then the record (service/record.hpp) the same way.

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <sqlite3.h>
#include <unistd.h>

#include <atomic>
#include <cmath>
#include <deque>
#include <filesystem>
#include <random>
#include <thread>

#include "dishmotion/presets.hpp"
#include "dishmotion/service/controller.hpp"
#include "dishmotion/service/record.hpp"
#include "dishmotion/service/service.hpp"
#include "test_support.hpp"

using namespace dishmotion;
using namespace dishmotion::service;

namespace {

struct Loop {
  ControllerConfig config;
  operations::Positioner positioner = presets::medicina_positioner();
  Controller c{positioner, config, 1.8e9};
  double t = 1.8e9;
  std::uint64_t id = 1;
  std::vector<Event> events;
  std::vector<Sample> samples;

  Answer send(const Command& cmd) { return c.submit(cmd, id++, t); }
  Answer send(CommandKind k) { return send(Command::of(k)); }
  void run(double seconds) {
    for (const double end = t + seconds; t < end; t += config.period) {
      c.step(t);
      drain();
    }
  }
  void drain() {
    Event e;
    while (c.next_event(e)) events.push_back(e);
    Sample s;
    while (c.next_sample(s)) samples.push_back(s);
  }
  bool until(const std::function<bool(const Status&)>& f, double seconds) {
    for (const double end = t + seconds; t < end; t += config.period) {
      c.step(t);
      drain();
      if (f(c.status())) return true;
    }
    return false;
  }
  /// Sends the focus change to the primary-focus receiver `receiver`; its answer.
  Answer to_primary(const std::string& receiver = "XXP") {
    cmd::FocusChange f;
    f.to = operations::Focus::kPrimary;
    f.receiver = receiver;
    return send(f);
  }
  Status ready(const std::string& receiver = "KQW", double el_deg = 45.0) {
    cmd::SetElevation e;
    e.elevation = units::deg_to_rad(el_deg);
    EXPECT_TRUE(send(e).accepted);
    EXPECT_TRUE(send(CommandKind::kEnable).accepted);
    run(0.05);
    cmd::Setup s;
    s.receiver = receiver;
    const Answer a = send(s);
    EXPECT_TRUE(a.accepted) << a.reason;
    EXPECT_TRUE(until([](const Status& st) { return st.motion == MotionState::kReady; }, 600));
    return c.status();
  }
};

// The set points of a status against the rules of spec §4; "" when they hold.
std::string violation(const operations::Positioner& p, const Status& s, const Status* before) {
  const auto& fc = p.description().focus_change;
  const int zp = p.find_axis("ZP"), ay = p.find_axis("AY"), yp = p.find_axis("YP");
  for (int i = 0; i < s.axes; ++i) {
    const double x = s.axis[static_cast<std::size_t>(i)].demand;
    const Range& r = p.axes()[static_cast<std::size_t>(i)].stroke;
    if (!(x >= r.lower && x <= r.upper))
      return fmt::format("{} = {} outside its stroke", p.axes()[i].name, x);
  }
  const double z = s.axis[static_cast<std::size_t>(zp)].demand;
  if (z < fc.zp_retracted && s.axis[static_cast<std::size_t>(ay)].demand < fc.ay_clear)
    return fmt::format("ZP {} down with AY {} not clear", z, s.axis[static_cast<std::size_t>(ay)].demand);
  if (before &&
      (z < fc.zp_retracted || before->axis[static_cast<std::size_t>(zp)].demand < fc.zp_retracted)) {
    for (int k = 0; k < p.subreflector().axis_count(); ++k) {
      const auto i = static_cast<std::size_t>(p.subreflector_axis(k));
      if (std::abs(s.axis[i].demand - before->axis[i].demand) > 1e-9)
        return fmt::format("{} moved while the receivers were down", p.axes()[i].name);
    }
    if (std::abs(s.axis[static_cast<std::size_t>(yp)].demand -
                 before->axis[static_cast<std::size_t>(yp)].demand) > 1e-9)
      return "YP moved while the receivers were down";
  }
  return "";
}

}  // namespace

TEST(Controller, StartsInStandbyAndRefusesMotionUntilEnabled) {
  Loop l;
  l.run(0.1);
  EXPECT_EQ(l.c.status().summary, SummaryState::kStandby);
  cmd::Setup s;
  s.receiver = "KQW";
  const Answer a = l.send(s);
  EXPECT_FALSE(a.accepted);
  EXPECT_EQ(a.code, Refusal::kState) << a.reason;
  EXPECT_TRUE(a.by_state());
}

TEST(Controller, SetupNeedsAFreshElevationNeverAssumes45Degrees) {
  Loop l;
  EXPECT_TRUE(l.send(CommandKind::kEnable).accepted);
  l.run(0.1);
  cmd::Setup s;
  s.receiver = "KQW";
  Answer a = l.send(s);
  EXPECT_FALSE(a.accepted);
  EXPECT_EQ(a.code, Refusal::kElevation) << a.reason;
  cmd::SetElevation e;
  e.elevation = units::deg_to_rad(45);
  EXPECT_TRUE(l.send(e).accepted);
  l.run(l.config.elevation_stale + 1);
  a = l.send(s);
  EXPECT_FALSE(a.accepted);
  EXPECT_EQ(a.code, Refusal::kElevation) << a.reason;
  EXPECT_TRUE(l.c.status().warnings & kWarnElevationStale);
}

TEST(Controller, SetupAndParkAreRefusedWhileStarting) {
  Loop l;
  cmd::SetElevation e;
  e.elevation = units::deg_to_rad(45);
  (void)l.send(e);
  (void)l.send(CommandKind::kEnable);
  l.run(0.05);
  cmd::Setup s;
  s.receiver = "XXP";  // a focus change: long enough to be caught while it runs
  ASSERT_TRUE(l.send(s).accepted);
  l.run(0.2);
  ASSERT_EQ(l.c.status().motion, MotionState::kTransferToPrimary);
  s.receiver = "KQW";
  Answer a = l.send(s);
  EXPECT_FALSE(a.accepted);
  EXPECT_EQ(a.code, Refusal::kState) << a.reason;
  // A stop is always taken, and supersedes without a jump: the demands stay continuous.
  EXPECT_TRUE(l.send(CommandKind::kStop).accepted);
  EXPECT_TRUE(l.until([](const Status& st) { return !st.moving && st.motion == MotionState::kReady; }, 60));
  bool superseded = false;
  for (const Event& ev : l.events) superseded |= ev.completion == Completion::kSuperseded;
  EXPECT_TRUE(superseded);
}

TEST(Controller, SupersedingBlendsWithinTheLimits) {
  // A move superseded half way by another: no step in the demands beyond what the limits allow in a period.
  Loop l;
  Status s = l.ready();
  const int az1 = l.positioner.axis_index("AZ1");
  const motion::Limits lim = l.positioner.axes()[static_cast<std::size_t>(az1)].limits;
  cmd::Move m;
  m.targets = {{az1, s.axis[static_cast<std::size_t>(az1)].demand + 0.03}};
  ASSERT_TRUE(l.send(m).accepted);
  double v_prev = 0, x_prev = s.axis[static_cast<std::size_t>(az1)].demand;
  for (int k = 0; k < 400; ++k) {
    if (k == 150) {
      m.targets = {{az1, s.axis[static_cast<std::size_t>(az1)].demand - 0.02}};
      ASSERT_TRUE(l.send(m).accepted);
    }
    l.c.step(l.t);
    l.t += l.config.period;
    const Status st = l.c.status();
    const double x = st.axis[static_cast<std::size_t>(az1)].demand, v = (x - x_prev) / l.config.period;
    ASSERT_LE(std::abs(v), lim.velocity * (1 + 1e-6)) << k;
    ASSERT_LE(std::abs(v - v_prev) / l.config.period, lim.acceleration * 1.05 + 1e-9)
        << k << " x " << x << " v " << v << " v_prev " << v_prev << " moving " << st.moving;
    x_prev = x;
    v_prev = v;
  }
}

TEST(Controller, OffsetsApplyWithAndWithoutTracking) {
  Loop l;
  Status s = l.ready();
  const int ax = l.positioner.axis_index("AX");
  cmd::SetOffset o;
  o.axes = {{ax, 0.001}};
  ASSERT_TRUE(l.send(o).accepted);
  l.run(5);
  EXPECT_NEAR(l.c.status().axis[static_cast<std::size_t>(ax)].demand,
              s.axis[static_cast<std::size_t>(ax)].demand + 0.001, 1e-12);
  cmd::ElevationTracking t;
  t.on = true;
  ASSERT_TRUE(l.send(t).accepted);
  cmd::SetElevation e;
  e.elevation = units::deg_to_rad(60);
  ASSERT_TRUE(l.send(e).accepted);
  l.run(8);
  const operations::AxisPositions want =
      l.positioner.positions_for(l.positioner.receiver("KQW"), e.elevation);
  EXPECT_EQ(l.c.status().motion, MotionState::kTracking);
  EXPECT_NEAR(l.c.status().axis[static_cast<std::size_t>(ax)].demand,
              want[static_cast<std::size_t>(ax)] + 0.001, 1e-9);
  // An offset that would leave the stroke is refused with the value and the limit.
  o.axes = {{ax, 0.5}};
  const Answer a = l.send(o);
  EXPECT_FALSE(a.accepted);
  EXPECT_EQ(a.code, Refusal::kStroke) << a.reason;
}

TEST(Controller, OffsetsSentWithinOnePeriodAllApply) {
  // Two offset commands before the loop has run once: the second must build on the first, not on a status
  // that has not seen it (found under load: a user z offset lost to a system θx offset sent right after).
  Loop l;
  Status s = l.ready();
  const int ax = l.positioner.axis_index("AX"), ay = l.positioner.axis_index("AY");
  cmd::SetOffset user;
  user.axes = {{ax, 0.001}};
  cmd::SetOffset system = user;
  system.system = true;
  system.axes = {{ay, -0.002}};
  cmd::SetOffset virtual_z;
  virtual_z.virtual_axes = {{2, 0.0005}};  // z
  ASSERT_TRUE(l.send(user).accepted);
  ASSERT_TRUE(l.send(system).accepted);
  ASSERT_TRUE(l.send(virtual_z).accepted);
  l.run(5);
  const Status st = l.c.status();
  EXPECT_NEAR(st.axis[static_cast<std::size_t>(ax)].user_offset, 0.001, 1e-15);
  EXPECT_NEAR(st.axis[static_cast<std::size_t>(ay)].system_offset, -0.002, 1e-15);
  EXPECT_NEAR(st.virtual_user[2], 0.0005, 1e-15);
  EXPECT_NEAR(st.axis[static_cast<std::size_t>(ax)].demand,
              s.axis[static_cast<std::size_t>(ax)].demand + 0.001, 1e-9);
  // And a clear right after a set takes back exactly that set.
  cmd::ClearOffset clear;
  clear.axis = -1;
  ASSERT_TRUE(l.send(user).accepted);
  ASSERT_TRUE(l.send(clear).accepted);
  l.run(5);
  EXPECT_EQ(l.c.status().axis[static_cast<std::size_t>(ax)].user_offset, 0.0);
  EXPECT_NEAR(l.c.status().axis[static_cast<std::size_t>(ay)].system_offset, -0.002, 1e-15);
}

TEST(Controller, BeamSwitchOnSourceFractionMatchesThePlan) {
  // Measured every control period: the time the mirror sits on an end position (demand there, actual within
  // the tolerance), less the settling at each arrival, over the plan's total time; against the plan (2 %).
  Loop l;
  l.ready();
  const double throw_angle = units::deg_to_rad(0.05), dwell = 2.0;
  const int cycles = 10;
  const operations::BeamSwitchPlan plan =
      operations::plan_beam_switch(l.positioner, "KQW", units::deg_to_rad(45), throw_angle, dwell, cycles);
  ASSERT_TRUE(plan.sustainable);
  cmd::BeamSwitch b;
  b.throw_angle = throw_angle;
  b.dwell = dwell;
  b.cycles = cycles;
  ASSERT_TRUE(l.send(b).accepted);
  const double tol = l.positioner.description().position_tolerance;
  auto at = [&](const Status& s, const operations::AxisPositions& q) {
    for (int k = 0; k < l.positioner.subreflector().axis_count(); ++k) {
      const auto i = static_cast<std::size_t>(l.positioner.subreflector_axis(k));
      if (std::abs(s.axis[i].demand - q[i]) > 1e-12 || std::abs(s.axis[i].actual - q[i]) > tol) return false;
    }
    return true;
  };
  std::vector<double> runs;
  double run = 0;
  bool started = false;
  for (int k = 0; k < 100000; ++k) {
    l.c.step(l.t);
    l.t += l.config.period;
    const Status s = l.c.status();
    started = started || s.motion == MotionState::kBeamSwitching;
    if (started && s.motion != MotionState::kBeamSwitching) break;
    if (started && (at(s, plan.plus) || at(s, plan.minus))) {
      run += l.config.period;
    } else if (run > 0) {
      runs.push_back(run);
      run = 0;
    }
  }
  if (run > 0) runs.push_back(run);
  ASSERT_EQ(runs.size(), 2u * cycles);
  double on = 0;
  for (double r : runs) on += r - plan.settle_time;
  EXPECT_NEAR(on / plan.total_time, plan.on_source_fraction, 0.02);
}

TEST(Controller, RandomCommandsAndFaultsNeverBreakTheLimitsOrTheInterlocks) {
  Loop l;
  const test::TempDir dir("dm-random");
  SqliteStore store(dir.file("record.sqlite"));
  std::vector<std::string> names;
  for (const auto& a : l.positioner.axes()) names.push_back(a.name);
  std::mt19937_64 rng(20261216);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const int n = static_cast<int>(l.positioner.axes().size());
  const std::vector<std::string> receivers = {"KQW", "KKC0", "CCC", "XXP", "LLP", "NONE"};
  int accepted = 0, faults = 0, refusals = 0, left = 0, stuck = 0;
  Status before = l.c.status();
  // Speed (issue 23): each axis's demand moves, over every period, at no more than its speed limit, except
  // in the braking that a configure lowering the limit below the axis's speed forces: from the period the
  // new limit applies until the speed is first back within it, and no longer than such a braking can take
  // ((v − V)/A + 2A/J, v the speed when it began).
  std::vector<motion::Limits> lim_now(static_cast<std::size_t>(n));
  std::vector<double> braking_left(static_cast<std::size_t>(n), -1.0), last_speed(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) lim_now[static_cast<std::size_t>(i)] = l.positioner.axes()[static_cast<std::size_t>(i)].limits;
  int brakings = 0;
  std::deque<std::string> trace;  // the last commands, for a failure's message
  std::vector<Sample> batch;
  auto dump = [&] {
    std::string t;
    for (const std::string& x : trace) t += x + "\n";
    return t;
  };
  const int cases = DISHMOTION_RANDOM_CASES;
  for (int k = 0; k < cases; ++k) {
    auto kind = static_cast<CommandKind>(std::uniform_int_distribution<int>(0, 17)(rng));
    const int axis = std::uniform_int_distribution<int>(0, n - 1)(rng);
    const double mm = (u(rng) - 0.5) * 600e-3;  // ±300 mm: often beyond a stroke
    auto random_command = [&]() -> Command {
      switch (kind) {
        case CommandKind::kSetup:
        case CommandKind::kFocusChange: {
          std::string r = receivers[std::uniform_int_distribution<std::size_t>(0, receivers.size() - 1)(rng)];
          const auto to = u(rng) < 0.5 ? operations::Focus::kPrimary : operations::Focus::kSecondary;
          if (r == "NONE") r.clear();
          if (kind == CommandKind::kSetup) return cmd::Setup{r};
          return cmd::FocusChange{to, r, {}};
        }
        case CommandKind::kMove: {
          cmd::Move c;
          c.targets = {{axis, u(rng) < 0.5 ? mm : mm / 20}};
          return c;
        }
        case CommandKind::kSetOffset:
        case CommandKind::kClearOffset: {
          cmd::SetOffset set;
          cmd::ClearOffset clear;
          set.axes = {{axis, mm / 50}};
          set.system = clear.system = u(rng) < 0.5;
          clear.axis = u(rng) < 0.3 ? -1 : axis;
          if (u(rng) < 0.3) {  // a virtual axis: ±6 mm, or ±0.06° (some beyond what the strokes allow)
            const int v = std::uniform_int_distribution<int>(0, kVirtualAxes - 1)(rng);
            set.axes.clear();
            set.virtual_axes = {{v, (u(rng) - 0.5) * (subreflector::is_angle(virtual_dof(v)) ? 2e-3 : 12e-3)}};
            clear.virtual_axis = u(rng) < 0.5 ? v : -1;
          }
          if (kind == CommandKind::kSetOffset) return set;
          return clear;
        }
        case CommandKind::kElevationTracking:
          return cmd::ElevationTracking{u(rng) < 0.7};
        case CommandKind::kSetElevation:
          return cmd::SetElevation{(u(rng) * 1.2 - 0.1) * units::kPi / 2};
        case CommandKind::kBeamSwitch: {
          cmd::BeamSwitch c;
          c.throw_angle = units::deg_to_rad(u(rng) * 0.3 + 1e-3);
          c.dwell = u(rng) * 3;
          c.cycles = 1 + static_cast<int>(u(rng) * 3);
          c.about = u(rng) < 0.5 ? 'x' : 'y';
          return c;
        }
        case CommandKind::kScan: {
          cmd::Scan c;
          c.axis = axis;
          c.range = u(rng) * 0.05 + 1e-4;
          c.duration = u(rng) * 20 + 0.5;
          if (u(rng) < 0.3) {
            c.virtual_axis = std::uniform_int_distribution<int>(0, kVirtualAxes - 1)(rng);
            if (subreflector::is_angle(virtual_dof(c.virtual_axis))) c.range /= 10;  // [rad]
          }
          return c;
        }
        case CommandKind::kConfigure: {
          motion::Limits lim = l.positioner.axes()[static_cast<std::size_t>(axis)].limits;
          lim.velocity *= u(rng) * 1.5;
          lim.acceleration *= u(rng) * 1.5;
          return cmd::Configure{{{axis, lim}}};
        }
        case CommandKind::kProgramTrack: {
          // A few points ahead (sometimes in the past, too fast, or beyond a stroke) on one or two axes.
          cmd::ProgramTrack c;
          const Status s = l.c.status();
          const int other = std::uniform_int_distribution<int>(0, n - 1)(rng);
          double t = l.t + (u(rng) - 0.1) * 2;
          // Or a smooth track whose velocity keeps changing (a sinusoid of 1–5 mm over 2–10 s, up to about
          // twice an axis's speed limit): in the frame of such a target the axis must often pass its limit.
          const bool smooth = u(rng) < 0.4;
          const double amp = 1e-3 + 4e-3 * u(rng), w = 2 * units::kPi / (2 + 8 * u(rng)), t0 = t;
          for (int j = 0; j < 1 + static_cast<int>(u(rng) * (smooth ? 40 : 20)); ++j, t += 0.2) {
            TrackPoint p;
            p.time = t;
            p.mask = (1U << axis) | (u(rng) < 0.5 ? 1U << other : 0U);
            for (int i = 0; i < n; ++i)
              p.position[static_cast<std::size_t>(i)] =
                  s.axis[static_cast<std::size_t>(i)].demand +
                  (smooth ? amp * std::sin(w * (t - t0)) : (u(rng) - 0.5) * (u(rng) < 0.9 ? 2e-3 : 0.3));
            c.points.push_back(p);
          }
          return c;
        }
        case CommandKind::kSimulateFault: {
          // Rare, so that the loop also spends time moving.
          const bool reset = u(rng) < 0.8;
          cmd::SimulateFault c;
          c.axis = axis;
          c.fault = static_cast<FaultKind>(std::uniform_int_distribution<int>(0, kFaultKinds - 1)(rng));
          c.on = u(rng) < 0.5;
          if (reset) return cmd::Reset{};
          return c;
        }
        default:
          return Command::of(kind);
      }
    };
    const Command c = random_command();
    const cmd::Move* move = c.get<cmd::Move>();
    const Answer a = l.send(c);
    accepted += a.accepted;
    if (const auto* configure = c.get<cmd::Configure>(); a.accepted && configure != nullptr)
      for (const auto& [i, lim] : configure->limits) {
        const auto I = static_cast<std::size_t>(i);
        const double v = last_speed[I];
        lim_now[I] = lim;
        braking_left[I] = v > lim.velocity ? (v - lim.velocity) / lim.acceleration +
                                                 2 * lim.acceleration / lim.jerk + 2 * l.config.period
                                           : -1.0;
        brakings += v > lim.velocity;
      }
    trace.push_back(fmt::format(
        "{} {} {} [{}] {}", k, to_string(c.kind()), a.accepted ? "accepted" : "rejected",
        !move ? std::string() : fmt::format("axis {} {:.4f}", move->targets[0].first, move->targets[0].second),
        a.reason));
    if (trace.size() > 40) trace.pop_front();
    if (!a.accepted) {
      ASSERT_FALSE(a.reason.empty());
      ASSERT_NE(a.code, Refusal::kNone) << a.reason;
    }
    const int periods = std::uniform_int_distribution<int>(1, 30)(rng);
    for (int p = 0; p < periods; ++p) {
      l.c.step(l.t);
      l.t += l.config.period;
      const Status s = l.c.status();
      const std::string v = violation(l.positioner, s, &before);
      ASSERT_EQ(v, "") << "after command " << k << " (" << to_string(c.kind()) << "), state "
                       << to_string(s.summary) << "/" << to_string(s.motion) << "\n"
                       << dump();
      // (The demands are the planner's while ENABLED; otherwise they follow the drives.)
      const bool planned = s.summary == SummaryState::kEnabled && before.summary == SummaryState::kEnabled;
      for (int i = 0; i < n && planned; ++i) {
        const auto I = static_cast<std::size_t>(i);
        const double speed = std::abs(s.axis[I].demand - before.axis[I].demand) / l.config.period;
        last_speed[I] = speed;
        if (braking_left[I] >= 0) {
          braking_left[I] -= l.config.period;
          ASSERT_GE(braking_left[I], 0.0) << l.positioner.axes()[I].name << " still above its limit\n" << dump();
          if (speed <= lim_now[I].velocity * (1 + 1e-9)) braking_left[I] = -1.0;
          continue;
        }
        ASSERT_LE(speed, lim_now[I].velocity * (1 + 1e-9) + 1e-12)
            << l.positioner.axes()[I].name << " above its speed limit after command " << k << " ("
            << to_string(c.kind()) << "), state " << to_string(s.summary) << "/" << to_string(s.motion) << "\n"
            << dump();
      }
      before = s;
    }
    Event e;
    while (l.c.next_event(e)) {
      faults += e.kind == Event::Kind::kFault;
      if (e.kind == Event::Kind::kFault &&
          std::string_view(e.text).find("refused") != std::string_view::npos) {
        ++refusals;
        std::printf("refused by the loop: %s\nafter:\n%s", e.text, dump().c_str());
      }
      ASSERT_EQ(std::string_view(e.text).find("internal error"), std::string_view::npos) << e.text << "\n"
                                                                                         << dump();
    }
    // The record in batches, as the service writes it (one transaction per batch).
    Sample q;
    while (l.c.next_sample(q)) batch.push_back(q);
    if (batch.size() >= 200) {
      store.add_samples(batch, names);
      batch.clear();
    }
    // Leave a fault now and then, so that the run is not one long FAULT.
    if (l.c.status().summary == SummaryState::kFault && u(rng) < 0.2) {
      for (int f = 0; f < kFaultKinds; ++f) {
        cmd::SimulateFault off;
        off.fault = static_cast<FaultKind>(f);
        off.axis = -1;
        off.on = false;
        (void)l.send(off);
      }
      l.run(0.05);
      const Answer reset = l.send(CommandKind::kReset);
      l.run(0.02);
      const Answer enable = l.send(CommandKind::kEnable);
      if (reset.accepted && enable.accepted) {
        // Every fault can be left without a restart once its cause is gone: enabled again, where the axes are.
        l.run(0.1);
        const Status s = l.c.status();
        ++left;
        if (s.summary != SummaryState::kEnabled) {
          ++stuck;
          std::string why;
          for (const Note& note : s.fault_note) why += note.text[0] ? std::string(note.text) + "; " : "";
          std::printf("not left: %s (faults %x) motion %s: %s\n", to_string(s.summary).data(), s.faults,
                      to_string(s.motion).data(), why.c_str());
          for (std::size_t j = l.events.size() > 12 ? l.events.size() - 12 : 0; j < l.events.size(); ++j)
            std::printf("  event %.3f %s\n", l.events[j].time, l.events[j].text);
          for (int i = 0; i < s.axes; ++i) {
            const AxisStatus& x = s.axis[static_cast<std::size_t>(i)];
            std::printf("  %d demand %.4f actual %.4f speed %.4f sim %d drive %d\n", i, x.demand * 1e3, x.actual * 1e3,
                        x.speed * 1e3, x.simulated, static_cast<int>(x.drive));
          }
        }
      }
    }
  }
  store.add_samples(batch, names);
  // The record, read back with SQL from the file: every sample's demands within the strokes and the
  // interlocks.
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open_v2(dir.file("record.sqlite").c_str(), &db, SQLITE_OPEN_READONLY, nullptr), SQLITE_OK);
  sqlite3_stmt* q = nullptr;
  ASSERT_EQ(
      sqlite3_prepare_v2(db, "SELECT time, axis, demand, actual FROM telemetry ORDER BY time, axis", -1, &q, nullptr),
      SQLITE_OK);
  const auto& fc = l.positioner.description().focus_change;
  std::map<std::string, double> row, actual;
  double row_time = -1;
  std::size_t samples = 0, actual_in_zone = 0;
  auto check_row = [&] {
    if (row.empty()) return;
    ++samples;
    for (const auto& a : l.positioner.axes()) {
      const double x = row.at(a.name);
      ASSERT_TRUE(x >= a.stroke.lower && x <= a.stroke.upper) << a.name << " " << x << " at " << row_time;
    }
    if (row.at("ZP") < fc.zp_retracted) {
      ASSERT_GE(row.at("AY"), fc.ay_clear) << row_time;
    }
    // The actual positions: never in the zone less the tolerance the preset allows for the following error.
    actual_in_zone += actual.at("ZP") < fc.zp_retracted - fc.interlock_tolerance &&
                      actual.at("AY") < fc.ay_clear - fc.interlock_tolerance;
  };
  while (sqlite3_step(q) == SQLITE_ROW) {
    const double t = sqlite3_column_double(q, 0);
    if (t != row_time) {
      ASSERT_NO_FATAL_FAILURE(check_row());
      row.clear();
      actual.clear();
      row_time = t;
    }
    row[reinterpret_cast<const char*>(sqlite3_column_text(q, 1))] = sqlite3_column_double(q, 2);
    actual[reinterpret_cast<const char*>(sqlite3_column_text(q, 1))] = sqlite3_column_double(q, 3);
  }
  ASSERT_NO_FATAL_FAILURE(check_row());
  sqlite3_finalize(q);
  sqlite3_close(db);
  ASSERT_GT(samples, 1000u);
  RecordProperty("accepted", accepted);
  RecordProperty("faults", faults);
  RecordProperty("refused_set_points", refusals);
  RecordProperty("brakings_after_configure", brakings);
  EXPECT_GT(brakings, 0);
  std::printf(
      "random commands: %d of %d accepted, %d fault events (%d set points refused by the loop), %zu "
      "samples\n",
      accepted, cases, faults, refusals, samples);
  EXPECT_GT(accepted, cases / 20);
  // Every target is checked on the command side: the loop's own check (the last guard) never has to refuse.
  EXPECT_EQ(refusals, 0);
  EXPECT_EQ(l.c.status().guard_refusals, 0U);
  EXPECT_EQ(actual_in_zone, 0U);
  EXPECT_GT(left, 10);
  EXPECT_EQ(stuck, 0) << "of " << left << " faults left";
  RecordProperty("faults_left", left);
}

TEST(Controller, EveryFaultKindStopsEveryAxisInItsCategoryAndLatches) {
  for (int f = 0; f < kFaultKinds; ++f) {
    Loop l;
    Status s = l.ready();
    const int az1 = l.positioner.axis_index("AZ1");
    cmd::Move m;
    m.targets = {{az1, s.axis[static_cast<std::size_t>(az1)].demand + 0.02}};
    ASSERT_TRUE(l.send(m).accepted);
    l.run(0.5);
    cmd::SimulateFault fault;
    fault.fault = static_cast<FaultKind>(f);
    fault.axis = az1;
    fault.on = true;
    ASSERT_TRUE(l.send(fault).accepted);
    ASSERT_TRUE(l.until([](const Status& st) { return st.summary == SummaryState::kFault; }, 30))
        << to_string(fault.fault);
    // The period the fault is seen writes the drives' enables; the next period reads them back. Stop
    // category 0 (kFaultsStopAtOnce): every amplifier off; category 1: the healthy ones on, braking AZ1 to
    // rest from its speed under its deceleration limit.
    l.run(l.config.period);
    const Status first = l.c.status();
    // (The simulated overtemperature trips its drive, as a drive's thermal protection does: a drive fault.)
    const bool at_once = (first.faults & kFaultsStopAtOnce) != 0;
    const bool expected_at_once =
        fault.fault == FaultKind::kEmergencyStop || fault.fault == FaultKind::kDriveFault ||
        fault.fault == FaultKind::kLinkLoss || fault.fault == FaultKind::kOvertemperature;
    EXPECT_EQ(at_once, expected_at_once) << to_string(fault.fault);
    for (int i = 0; i < first.axes; ++i) {
      const AxisStatus& a = first.axis[static_cast<std::size_t>(i)];
      if (at_once) {
        EXPECT_NE(a.drive, DriveStatus::kEnabled) << to_string(fault.fault) << " axis " << i;
      } else if (i != az1) {
        EXPECT_EQ(a.drive, DriveStatus::kEnabled) << to_string(fault.fault) << " axis " << i;
      }
    }
    if (!at_once) {
      const double limit = l.positioner.axes()[static_cast<std::size_t>(az1)].limits.acceleration;
      double v = first.axis[static_cast<std::size_t>(az1)].demand_velocity;
      EXPECT_GT(std::abs(v), 1e-4) << to_string(fault.fault) << ": AZ1 was moving";
      for (int k = 0; k < 200 && v != 0.0; ++k) {
        l.run(l.config.period);
        const double next = l.c.status().axis[static_cast<std::size_t>(az1)].demand_velocity;
        EXPECT_LE(std::abs(next - v), limit * l.config.period * (1 + 1e-9)) << to_string(fault.fault);
        v = next;
      }
      EXPECT_EQ(v, 0.0) << to_string(fault.fault) << ": AZ1 at rest within 2 s";
    }
    l.run(10);
    const Status st = l.c.status();
    for (int i = 0; i < st.axes; ++i)
      EXPECT_NE(st.axis[static_cast<std::size_t>(i)].drive, DriveStatus::kEnabled)
          << to_string(fault.fault) << ": at rest, every amplifier off";
    for (int i = 0; i < st.axes; ++i) {
      ASSERT_EQ(st.axis[static_cast<std::size_t>(i)].speed, 0.0) << to_string(fault.fault) << " axis " << i;
    }
    bool event = false;
    for (const Event& e : l.events)
      event |= e.kind == Event::Kind::kFault && (fault.fault == FaultKind::kEmergencyStop || e.axis == az1);
    EXPECT_TRUE(event) << to_string(fault.fault);
    const Answer refused = l.send(CommandKind::kReset);
    EXPECT_FALSE(refused.accepted) << to_string(fault.fault);
    EXPECT_EQ(refused.code, Refusal::kState) << refused.reason;
    EXPECT_TRUE(refused.by_state()) << to_string(fault.fault) << ": refused by the state, not by its values";
    fault.on = false;
    ASSERT_TRUE(l.send(fault).accepted);
    l.run(0.1);
    const Answer a = l.send(CommandKind::kReset);
    ASSERT_TRUE(a.accepted) << to_string(fault.fault) << ": " << a.reason;
    ASSERT_TRUE(l.until([](const Status& x) { return x.summary == SummaryState::kDisabled; }, 1))
        << to_string(fault.fault);
  }
}

TEST(Controller, AFaultThatStopsAtOnceCutsShortTheBrakingOfAnEarlierOne) {
  Loop l;
  Status s = l.ready();
  const int az1 = l.positioner.axis_index("AZ1"), az2 = l.positioner.axis_index("AZ2");
  cmd::Move m;
  m.targets = {{az1, s.axis[static_cast<std::size_t>(az1)].demand + 0.02}};
  ASSERT_TRUE(l.send(m).accepted);
  l.run(0.5);
  cmd::SimulateFault pre;
  pre.fault = FaultKind::kPrelimit;  // category 1: braked to rest
  pre.axis = az1;
  ASSERT_TRUE(l.send(pre).accepted);
  ASSERT_TRUE(l.until([](const Status& st) { return st.summary == SummaryState::kFault; }, 1));
  l.run(l.config.period);
  ASSERT_EQ(l.c.status().axis[static_cast<std::size_t>(az2)].drive, DriveStatus::kEnabled) << "braking";
  ASSERT_NE(l.c.status().axis[static_cast<std::size_t>(az1)].demand_velocity, 0.0) << "braking";
  cmd::SimulateFault drive;
  drive.fault = FaultKind::kDriveFault;
  drive.axis = az2;
  ASSERT_TRUE(l.send(drive).accepted);
  // A period applies the command; the next reads the drive's fault and cuts every amplifier; the one after
  // reads them back.
  ASSERT_TRUE(l.until(
      [&](const Status& st) { return st.axis[static_cast<std::size_t>(az2)].drive == DriveStatus::kFault; },
      3 * l.config.period));
  l.run(l.config.period);
  for (int i = 0; i < l.c.status().axes; ++i)
    EXPECT_NE(l.c.status().axis[static_cast<std::size_t>(i)].drive, DriveStatus::kEnabled) << "axis " << i;
  EXPECT_NE(l.c.status().faults & (1U << static_cast<int>(FaultKind::kDriveFault)), 0U);
}

TEST(Controller, ACommandWhoseRecordFailsIsNeverCarriedOut) {
  // Controller::Record: the answer made durable before the command takes effect; a record that fails drops
  // the command (code store), whatever its kind: a motion, the elevation, a program track's points, the
  // limits, a simulated e-stop.
  Loop l;
  Status s = l.ready();
  const int az1 = l.positioner.axis_index("AZ1");
  const double before = s.axis[static_cast<std::size_t>(az1)].demand;
  int calls = 0;
  const Controller::Record failing = [&](const Answer&) {
    ++calls;
    return std::string("record.sqlite: COMMIT: database or disk is full");
  };
  auto refused = [&](const Command& c) {
    calls = 0;
    const Answer a = l.c.submit(c, l.id++, l.t, failing);
    EXPECT_FALSE(a.accepted) << to_string(c.kind());
    EXPECT_EQ(a.code, Refusal::kStore) << to_string(c.kind());
    EXPECT_NE(a.reason.find("disk is full"), std::string::npos) << a.reason;
    EXPECT_EQ(calls, 1) << to_string(c.kind()) << ": recorded once";
  };
  cmd::Move m;
  m.targets = {{az1, before + 0.01}};
  refused(m);
  cmd::SetElevation e;
  e.elevation = units::deg_to_rad(20.0);
  refused(e);
  cmd::Configure slow;
  slow.limits = {{az1, motion::Limits{1e-3, 1e-3, 0.0}}};
  refused(slow);
  cmd::SimulateFault estop;
  estop.fault = FaultKind::kEmergencyStop;
  refused(estop);
  cmd::SetOffset off;
  off.axes = {{az1, 1e-3}};
  refused(off);
  l.run(2.0);
  const Status after = l.c.status();
  EXPECT_EQ(after.axis[static_cast<std::size_t>(az1)].demand, before) << "the move never reached the loop";
  EXPECT_EQ(after.axis[static_cast<std::size_t>(az1)].user_offset, 0.0);
  EXPECT_NEAR(after.elevation, units::deg_to_rad(45.0), 1e-12) << "the elevation unchanged";
  EXPECT_EQ(after.summary, SummaryState::kEnabled) << "no e-stop";
  EXPECT_FALSE(after.moving);
  // A refusal is recorded as well (once), and keeps its own code when the record holds.
  calls = 0;
  std::string seen;
  const Answer r = l.c.submit(Command::of(CommandKind::kReset), l.id++, l.t, [&](const Answer& a) {
    ++calls;
    seen = a.reason;
    return std::string();
  });
  EXPECT_EQ(r.code, Refusal::kState);
  EXPECT_EQ(calls, 1);
  EXPECT_EQ(seen, r.reason);
  // The same move with a record that holds: carried out, the limits and the elevation as before.
  calls = 0;
  const Answer ok = l.c.submit(m, l.id++, l.t, [&](const Answer& a) {
    ++calls;
    EXPECT_TRUE(a.accepted);
    EXPECT_EQ(l.c.status().axis[static_cast<std::size_t>(az1)].demand, before) << "recorded before it runs";
    return std::string();
  });
  ASSERT_TRUE(ok.accepted) << ok.reason;
  EXPECT_EQ(calls, 1);
  ASSERT_TRUE(l.until([](const Status& st) { return st.motion == MotionState::kReady && !st.moving; }, 30));
  EXPECT_NEAR(l.c.status().axis[static_cast<std::size_t>(az1)].demand, before + 0.01, 1e-9);
}

TEST(Controller, AFailingRecordIsAWarningWithAnEventAtEachEnd) {
  Loop l;
  l.run(0.05);
  l.c.store_failing(true);
  l.run(0.05);
  EXPECT_NE(l.c.status().warnings & kWarnStore, 0U);
  l.c.store_failing(false);
  l.run(0.05);
  EXPECT_EQ(l.c.status().warnings & kWarnStore, 0U);
  int warnings = 0;
  for (const Event& e : l.events)
    if (e.kind == Event::Kind::kWarning && std::string_view(e.text).find("record") != std::string_view::npos)
      ++warnings;
  EXPECT_EQ(warnings, 2);
}

TEST(CommandJson, BadArgumentsAreNamedWithTheirValue) {
  const operations::Positioner p = presets::medicina_positioner();
  auto why = [&](const char* text) {
    try {
      (void)parse_command(nlohmann::json::parse(text), p);
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_NE(why(R"({"command": "warp"})").find("unknown command 'warp'"), std::string::npos);
  EXPECT_NE(why(R"({"command": "set_elevation", "args": {"elevation_deg": 95}})").find("95"),
            std::string::npos);
  EXPECT_NE(
      why(R"({"command": "set_elevation", "args": {"elevation_deg": "high"}})").find("must be a number"),
      std::string::npos);
  EXPECT_NE(why(R"({"command": "move", "args": {"QQ_mm": 1}})").find("QQ_mm"), std::string::npos);
  EXPECT_NE(why(R"({"command": "setup", "args": {"receiver": "ZZZ"}})").find("ZZZ"), std::string::npos);
  EXPECT_NE(why(R"({"command": "beam_switch", "args": {"throw_deg": 0.1, "dwell_s": 1, "cycles": 1.5}})")
                .find("whole"),
            std::string::npos);
  EXPECT_NE(why(R"({"command": "enable", "args": {"now": true}})").find("not an argument"),
            std::string::npos);
  EXPECT_NE(why(R"({"command": "simulate_fault", "args": {"axis": "AX", "kind": "fire"}})").find("fire"),
            std::string::npos);
  EXPECT_EQ(why(R"({"command": "move", "args": {"AX_mm": 1.5, "AZ1_mm": -2}})"), "accepted");
  const Command c = parse_command(nlohmann::json::parse(R"({"command": "move", "args": {"AX_mm": 1.5}})"), p);
  const cmd::Move& move = std::get<cmd::Move>(c.args());
  ASSERT_EQ(move.targets.size(), 1u);
  EXPECT_DOUBLE_EQ(move.targets[0].second, 1.5e-3);  // mm at the edge, m inside
}

TEST(Controller, ProgramTrackFollowsItsPointsAndDeceleratesOnUnderrun) {
  // Points every 0.2 s (DISCOS), sent ahead, a sine of 2 mm on AZ1 over 20 s; then no more points.
  Loop l;
  const Status s0 = l.ready();
  const int az1 = l.positioner.axis_index("AZ1");
  const double x0 = s0.axis[static_cast<std::size_t>(az1)].demand, t0 = l.t + 1.0;
  auto path = [&](double t) { return x0 + 0.002 * std::sin(2 * units::kPi * (t - t0) / 10.0); };
  cmd::ProgramTrack c;
  for (int k = 0; k <= 50; ++k) {
    TrackPoint p;
    p.time = t0 + 0.2 * k;
    p.mask = 1U << az1;
    p.position[static_cast<std::size_t>(az1)] = path(p.time);
    c.points.push_back(p);
  }
  Answer a = l.send(c);
  ASSERT_TRUE(a.accepted) << a.reason;
  // Appended while it runs: the next 50 points.
  l.run(3.0);
  c.points.clear();
  for (int k = 51; k <= 100; ++k) {
    TrackPoint p;
    p.time = t0 + 0.2 * k;
    p.mask = 1U << az1;
    p.position[static_cast<std::size_t>(az1)] = path(p.time);
    c.points.push_back(p);
  }
  a = l.send(c);
  ASSERT_TRUE(a.accepted) << a.reason;
  double worst = 0;
  while (l.t < t0 + 19.5) {
    l.c.step(l.t);
    const Status s = l.c.status();
    if (l.t > t0 + 1.0) {
      // The chord between points is within 0.2²/8·|x''| (2.6 nm) of the sine; at each point the speed
      // changes, which the jerk-limited profile takes over a few periods: a lag of a few µm, a fifth of the
      // tolerance.
      worst = std::max(worst, std::abs(s.axis[static_cast<std::size_t>(az1)].demand - path(l.t)));
      ASSERT_EQ(s.motion, MotionState::kTracking);
    }
    l.t += l.config.period;
  }
  EXPECT_LT(worst, l.positioner.description().position_tolerance / 5) << "the demand follows the track";
  // Underrun: decelerate to the last point, warn, READY.
  ASSERT_TRUE(l.until([](const Status& s) { return s.motion == MotionState::kReady; }, 10));
  EXPECT_NEAR(l.c.status().axis[static_cast<std::size_t>(az1)].demand, path(t0 + 20.0), 1e-9);
  bool warned = false;
  for (const Event& e : l.events)
    warned |= std::string_view(e.text).find("underrun") != std::string_view::npos;
  EXPECT_TRUE(warned);
  // Too fast between two points: refused with the speed and the limit.
  c.points.resize(2);
  c.points[0].time = l.t + 1;
  c.points[1].time = l.t + 1.2;
  c.points[1].position[static_cast<std::size_t>(az1)] =
      c.points[0].position[static_cast<std::size_t>(az1)] + 0.01;
  a = l.send(c);
  EXPECT_FALSE(a.accepted);
  EXPECT_EQ(a.code, Refusal::kSpeed) << a.reason;
}

TEST(Controller, RandomXyMountCommandsNeverLeaveTheStrokes) {
  // The RPA XY mount: random directions (below the elevation limit, at the keyholes, beyond the strokes),
  // sources (below the horizon, circumpolar), moves, offsets, program tracks, stops, parks and faults; every
  // period's set points within the strokes, and none refused by the loop.
  ControllerConfig config;
  config.site = presets::site("hcro");
  const operations::Positioner p = presets::rpa_positioner();
  Controller c(p, config, 1.8e9);
  double t = 1.8e9;
  std::uint64_t id = 1;
  std::mt19937_64 rng(20261217);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const CommandKind kinds[] = {CommandKind::kPoint,     CommandKind::kPoint,         CommandKind::kTrack,
                               CommandKind::kMove,      CommandKind::kStop,          CommandKind::kPark,
                               CommandKind::kSetOffset, CommandKind::kClearOffset,   CommandKind::kEnable,
                               CommandKind::kReset,     CommandKind::kSimulateFault, CommandKind::kScan,
                               CommandKind::kSetup,     CommandKind::kBeamSwitch};
  int accepted = 0, refusals = 0, tracks = 0, points = 0;
  const int cases = DISHMOTION_RANDOM_CASES / 5;
  for (int k = 0; k < cases; ++k) {
    const CommandKind kind = kinds[std::uniform_int_distribution<std::size_t>(0, std::size(kinds) - 1)(rng)];
    const int axis = u(rng) < 0.5 ? 0 : 1;
    double azimuth = u(rng) * 2 * units::kPi;
    double elevation = (u(rng) * 1.3 - 0.2) * units::kPi / 2;
    if (u(rng) < 0.05) azimuth = units::kPi / 2, elevation = 0;  // a keyhole
    const double ra = u(rng) * 2 * units::kPi, dec = (u(rng) - 0.5) * units::kPi;
    const double duration = 10 + u(rng) * 300;
    double stroke = 0.05 + u(rng) * 1.5;  // often beyond a stroke
    const bool system = u(rng) < 0.5;
    if (kind == CommandKind::kSetOffset) stroke = (u(rng) - 0.5) * 0.02;
    const double range = u(rng) * 0.05;
    const double scan_duration = kind == CommandKind::kScan ? 1 + u(rng) * 20 : duration;
    const auto fault = static_cast<FaultKind>(std::uniform_int_distribution<int>(0, kFaultKinds - 1)(rng));
    const bool on = u(rng) < 0.5;
    const Command cmd = [&]() -> Command {
      switch (kind) {
        case CommandKind::kPoint:
          return cmd::Point{azimuth, elevation};
        case CommandKind::kTrack:
          return cmd::Track{ra, dec, duration};
        case CommandKind::kMove:
          return cmd::Move{{{axis, stroke}}, std::nullopt, 0.0};
        case CommandKind::kSetOffset:
          return cmd::SetOffset{system, {{axis, stroke}}, {}};
        case CommandKind::kClearOffset:
          return cmd::ClearOffset{system, axis, -1};
        case CommandKind::kSimulateFault:
          return cmd::SimulateFault{axis, fault, on};
        case CommandKind::kScan:
          return cmd::Scan{axis, -1, range, scan_duration, 0.0};
        case CommandKind::kBeamSwitch:
          return cmd::BeamSwitch{units::deg_to_rad(0.05), 2.0, 'x', 1};
        case CommandKind::kSetup:
          return cmd::Setup{"KQW"};
        default:
          return Command::of(kind);
      }
    }();
    const Answer a = c.submit(cmd, id++, t);
    accepted += a.accepted;
    tracks += a.accepted && cmd.kind() == CommandKind::kTrack;
    points += a.accepted && cmd.kind() == CommandKind::kPoint;
    if (!a.accepted) {
      ASSERT_FALSE(a.reason.empty());
      ASSERT_NE(a.code, Refusal::kNone) << a.reason;
    }
    if (cmd.kind() == CommandKind::kSetup || cmd.kind() == CommandKind::kBeamSwitch) {
      ASSERT_FALSE(a.accepted);
    }
    const int periods = std::uniform_int_distribution<int>(1, 200)(rng);
    for (int q = 0; q < periods; ++q) {
      c.step(t);
      t += config.period;
      const Status s = c.status();
      for (int i = 0; i < 2; ++i) {
        const Range& r = p.axes()[static_cast<std::size_t>(i)].stroke;
        const double x = s.axis[static_cast<std::size_t>(i)].demand;
        ASSERT_TRUE(x >= r.lower && x <= r.upper) << p.axes()[static_cast<std::size_t>(i)].name << " = " << x
                                                  << " after command " << k << " " << to_string(cmd.kind());
      }
    }
    Event e;
    while (c.next_event(e))
      if (e.kind == Event::Kind::kFault && std::string_view(e.text).find("refused") != std::string_view::npos)
        ++refusals;
    Sample q;
    while (c.next_sample(q)) {
    }
    if (c.status().summary == SummaryState::kFault && u(rng) < 0.3) {
      for (int f = 0; f < kFaultKinds; ++f) {
        cmd::SimulateFault off;
        off.fault = static_cast<FaultKind>(f);
        off.axis = -1;
        off.on = false;
        (void)c.submit(off, id++, t);
      }
      for (int q2 = 0; q2 < 5; ++q2, t += config.period) c.step(t);
      cmd::Reset r;
      (void)c.submit(r, id++, t);
    }
  }
  std::printf("XY mount random commands: %d of %d accepted (%d points, %d tracks), %d refused by the loop\n",
              accepted, cases, points, tracks, refusals);
  EXPECT_GT(points, cases / 100);
  EXPECT_GT(tracks, cases / 200);
  EXPECT_EQ(refusals, 0);
}

TEST(Controller, XyMountPointReachesBocksLengths) {
  // D. Bock 2000 eqs. 1-4 written out here (XYEW), against the controller at rest on the direction.
  ControllerConfig config;
  config.site = presets::site("hcro");
  Controller c(presets::rpa_positioner(), config, 1.8e9);
  double t = 1.8e9;
  cmd::Enable en;
  ASSERT_TRUE(c.submit(en, 1, t).accepted);
  const double A = units::deg_to_rad(250.0), E = units::deg_to_rad(35.0);
  cmd::Point pt;
  pt.azimuth = A;
  pt.elevation = E;
  for (int q = 0; q < 5; ++q, t += config.period) c.step(t);
  const Answer a = c.submit(pt, 2, t);
  ASSERT_TRUE(a.accepted) << a.reason;
  for (int q = 0; q < 20000 && (c.status().motion != MotionState::kReady || c.status().moving);
       ++q, t += config.period)
    c.step(t);
  ASSERT_EQ(c.status().motion, MotionState::kReady);
  const double in = 0.0254;
  const double alpha = std::atan2(std::cos(A) * std::cos(E), std::sin(E)),
               beta = std::asin(std::sin(A) * std::cos(E));
  auto len = [&](double a_in, double b_in, double C, double m_in, double angle) {
    const double ga = a_in * in, gb = b_in * in, m = m_in * in;
    return std::sqrt(ga * ga + gb * gb - 2 * ga * gb * std::cos(angle + C) - m * m);
  };
  const double x = len(42.190, 14.5, 1.26638, 3.0, alpha), y = len(19.017, 14.9, 1.38104, 3.0, beta);
  const Status s = c.status();
  EXPECT_NEAR(s.axis[0].actual, x, 5e-5);  // the position tolerance, 0.05 mm
  EXPECT_NEAR(s.axis[1].actual, y, 5e-5);
  EXPECT_NEAR(s.axis[0].demand, x, 1e-9);
  EXPECT_NEAR(s.axis[1].demand, y, 1e-9);
}

TEST(Record, CheckpointsKeepTheLogBounded) {
  // Commits never checkpoint (record.hpp): checkpoint() must, or the log grows with every command.
  const test::TempDir tmp("dm-wal");
  const std::string path = tmp.file("record.sqlite");
  {
    SqliteStore store(path);
    std::uintmax_t most = 0;
    for (int k = 0; k < 3000; ++k) {
      Transaction tx(store);
      const std::uint64_t id =
          store.add_command(k, "set_offset", "{\"kind\": \"user\", \"AX_mm\": 0.1}", "test", "me");
      store.answer_command(id, true, "", Refusal::kNone);
      tx.commit();
      if (k % 100 == 99) {
        store.checkpoint();
        most = std::max(most, std::filesystem::file_size(path + "-wal"));
      }
    }
    // 3 000 commands of two pages each are ~25 MB of log; checkpointed every 100 it stays near 1 MB.
    EXPECT_LT(most, 4u << 20) << "the log grew to " << most << " bytes";
    EXPECT_GT(std::filesystem::file_size(path), 64u << 10);  // the commands reached the main file
    EXPECT_EQ(store.command(3000)["command"], "set_offset");
  }
}

TEST(Record, AReaderHoldingAnOldSnapshotDoesNotLetTheLogGrowWithoutBound) {
  // A reader that keeps a snapshot pins the log: no passive checkpoint can copy it whole, so it only grows
  // under the commits. Once past the bound (kMaxLogFrames) and the reader gone, a checkpoint empties it.
  const test::TempDir tmp("dm-wal-reader");
  const std::string path = tmp.file("record.sqlite");
  SqliteStore store(path);
  auto commit = [&](int k) {
    Transaction tx(store);
    const std::uint64_t id = store.add_command(k, "set_offset", std::string(3000, 'x'), "test", "me");
    store.answer_command(id, true, "", Refusal::kNone);
    tx.commit();
  };
  commit(0);
  sqlite3* reader = nullptr;
  ASSERT_EQ(sqlite3_open_v2(path.c_str(), &reader, SQLITE_OPEN_READONLY, nullptr), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(reader, "BEGIN; SELECT count(*) FROM commands;", nullptr, nullptr, nullptr), SQLITE_OK);
  const std::uintmax_t bound = static_cast<std::uintmax_t>(SqliteStore::kMaxLogFrames) * 4096;
  int k = 1;
  for (; std::filesystem::file_size(path + "-wal") <= bound + (8u << 20); ++k) {
    commit(k);
    if (k % 500 == 0) store.checkpoint();  // passive: the reader's snapshot holds the log
  }
  sqlite3_exec(reader, "COMMIT", nullptr, nullptr, nullptr);
  sqlite3_close(reader);
  commit(k);
  store.checkpoint();
  EXPECT_LT(std::filesystem::file_size(path + "-wal"), 1u << 20) << "after " << k << " commits";
  EXPECT_EQ(store.command(static_cast<std::uint64_t>(k) + 1)["command"], "set_offset");
}

// What the operator's page shows of a fault or a warning: the axis and the text of the event that set it.
TEST(Controller, FaultsAndWarningsKeepTheirAxisAndTheirEventsText) {
  Loop l;
  l.ready();
  const int az2 = l.positioner.axis_index("AZ2");
  cmd::SimulateFault f;
  f.fault = FaultKind::kDriveFault;
  f.axis = az2;
  f.on = true;
  ASSERT_TRUE(l.send(f).accepted);
  ASSERT_TRUE(l.until([](const Status& s) { return s.summary == SummaryState::kFault; }, 5));
  const Status s = l.c.status();
  const Note& n = s.fault_note[static_cast<std::size_t>(FaultKind::kDriveFault)];
  EXPECT_EQ(n.axis, az2);
  EXPECT_STREQ(n.text, "AZ2: drive fault");
  bool same = false;
  for (const Event& e : l.events)
    same |= e.kind == Event::Kind::kFault && e.axis == az2 && std::string(e.text) == n.text;
  EXPECT_TRUE(same);
  // No set_elevation for longer than its limit: the warning, with the event's text (its value and limit).
  EXPECT_FALSE(s.warnings & kWarnElevationStale);
  l.run(l.config.elevation_stale + 0.5);
  const Status w = l.c.status();
  ASSERT_TRUE(w.warnings & kWarnElevationStale);
  const std::string text = w.warning_note[0].text;
  EXPECT_EQ(text.rfind("elevation stale: no set_elevation for ", 0), 0u) << text;
  EXPECT_NE(text.find("(limit 10 s)"), std::string::npos) << text;
}

// The sky map the page draws for an XY mount, against the mount's checked inverse: a grid direction is
// reachable exactly when the inverse has a solution within both strokes; the keyholes are where it has none.
TEST(ServiceViews, TheSkyMapAgreesWithTheMountsInverseAndTheSwitchesLieBeyondTheStrokes) {
  const test::TempDir tmp("dm-views");
  const std::string dir = tmp.file("state");
  {
    ServiceConfig c;
    c.preset = "rpa";
    c.state_dir = dir;
    Service svc(c);
    const xy::XyMount& m = *svc.positioner().xy_mount();
    const nlohmann::json sky = svc.sky();
    const int na = sky["az_count"], ne = sky["el_count"];
    ASSERT_EQ(sky["reachable"].size(), static_cast<std::size_t>(na * ne));
    int reachable = 0;
    for (int j = 0; j < ne; ++j)
      for (int i = 0; i < na; ++i) {
        const double az = units::deg_to_rad(2.0 * i), el = units::deg_to_rad(std::min(90.0, 2.0 * j));
        bool ok = false;
        try {
          const xy::XyPoint p = m.inverse(az, el);
          m.check_strokes(p.x, p.y);
          ok = true;
        } catch (const Error&) {
        }
        const int shown = sky["reachable"][static_cast<std::size_t>(j * na + i)];
        EXPECT_EQ(shown, ok ? 1 : 0) << "az " << 2 * i << " el " << 2 * j;
        reachable += shown;
      }
    EXPECT_GT(reachable, 0);
    EXPECT_LT(reachable, na * ne);
    for (const auto& k : sky["keyholes"])
      EXPECT_THROW(m.inverse(units::deg_to_rad(k["azimuth_deg"].get<double>()),
                             units::deg_to_rad(k["elevation_deg"].get<double>())),
                   SingularityError);
    // Each axis's switches: the pre-limits 2 mm beyond the stroke, the final limits beyond them.
    for (const auto& a : svc.axes()) {
      const double lo = a["stroke_mm"][0], hi = a["stroke_mm"][1];
      EXPECT_NEAR(a["prelimit_mm"][0].get<double>(), lo - 2.0, 1e-9);
      EXPECT_NEAR(a["prelimit_mm"][1].get<double>(), hi + 2.0, 1e-9);
      EXPECT_LT(a["final_limit_mm"][0].get<double>(), lo - 2.0);
      EXPECT_GT(a["final_limit_mm"][1].get<double>(), hi + 2.0);
    }
  }
  {
    // The subreflector has no sky; its primary-focus receivers' fixed positions are in the configuration.
    ServiceConfig c;
    c.state_dir = dir;
    Service svc(c);
    EXPECT_TRUE(svc.sky().is_null());
    const nlohmann::json config = svc.config();
    bool xxp = false;
    for (const auto& r : config["receivers"])
      if (r["code"] == "XXP") {
        xxp = true;
        EXPECT_NEAR(r["positions_mm"]["YP"].get<double>(), -331.09, 1e-9);
        EXPECT_NEAR(r["positions_mm"]["ZP"].get<double>(), -306.92, 1e-9);
      } else if (r["focus"] == "secondary") {
        EXPECT_FALSE(r.contains("positions_mm")) << r["code"];  // they follow the elevation
      }
    EXPECT_TRUE(xxp);
    EXPECT_NEAR(config["focus_change"]["receiver_park_mm"]["ZP"].get<double>(), 0.0, 1e-9);
  }
}

// The history the page plots over long spans: decimated in the record, one row per axis per interval.
namespace {
TelemetryQuery whole(double from, double to, int limit, std::string after = "") {
  TelemetryQuery q;
  q.from = from;
  q.to = to;
  q.limit = limit;
  q.after = std::move(after);
  return q;
}

// Every page of a telemetry read, followed to its end: the rows and the pages' sizes.
std::vector<nlohmann::json> all_pages(Store& store, TelemetryQuery q, std::vector<std::size_t>* sizes = nullptr) {
  std::vector<nlohmann::json> rows;
  for (int pages = 0; pages < 100000; ++pages) {
    const TelemetryPage page = store.telemetry(q);
    if (sizes) sizes->push_back(page.rows.size());
    for (const auto& r : page.rows) rows.push_back(r);
    if (page.next.empty()) return rows;
    EXPECT_EQ(page.rows.size(), static_cast<std::size_t>(q.limit)) << "only a full page has a next one";
    q.after = page.next;
  }
  ADD_FAILURE() << "the pages never ended";
  return rows;
}
}  // namespace

// Pages over irregular samples (gaps, several rows at one time) against a reference computed from the samples
// written: every row once, in order; the decimation the first sample at or after each kept time plus the
// interval; any page size and axis filter.
TEST(Record, TelemetryPagesFollowedToTheEndGiveEveryRowOnceAndTheDecimationOfTheWholeRange) {
  const test::TempDir tmp("dm-pages");
  SqliteStore store(tmp.file("record.sqlite"));
  std::mt19937 rng(20261218);
  std::uniform_real_distribution<double> gap(0.0, 1.0);
  std::vector<double> times;
  double t = 1000.0;
  for (int k = 0; k < 1500; ++k) {
    // Mostly 0.1 s, sometimes a gap of seconds, sometimes two samples at the same time.
    const double u = gap(rng);
    t += u < 0.05 ? 5.0 * gap(rng) : (u < 0.08 ? 0.0 : 0.1);
    times.push_back(t);
  }
  const std::vector<std::string> names = {"AX", "AY", "AZ"};
  {
    std::vector<Sample> v;
    for (std::size_t k = 0; k < times.size(); ++k) {
      Sample q;
      q.time = times[k];
      q.axes = 3;
      for (int i = 0; i < 3; ++i) q.axis[static_cast<std::size_t>(i)].actual = 1e-3 * static_cast<double>(k) + i;
      v.push_back(q);
    }
    Transaction tx(store);
    store.add_samples(v, names);
    tx.commit();
  }
  // The reference: sample k's row of axis i has actual = k + 1000 i mm.
  auto key = [](const nlohmann::json& r) {
    return std::pair<double, double>(r["time"].get<double>(), r["actual_mm"].get<double>());
  };
  std::uniform_int_distribution<int> limit(1, 40), pick(0, 6);
  for (int trial = 0; trial < 300; ++trial) {
    TelemetryQuery q;
    q.from = times[static_cast<std::size_t>(pick(rng)) * 100] + (trial % 3 == 0 ? 0.0 : 0.05);
    q.to = q.from + 20.0 + 10.0 * pick(rng);
    q.limit = limit(rng);
    q.interval = trial % 2 ? 0.0 : std::vector<double>{0.1, 0.25, 1.0, 3.7}[static_cast<std::size_t>(trial % 4)];
    const int mask = 1 + pick(rng) % 7;  // a non-empty subset of the axes, or all (mask 7: the filter empty)
    if (mask != 7)
      for (int i = 0; i < 3; ++i)
        if (mask & (1 << i)) q.axes.push_back(names[static_cast<std::size_t>(i)]);
    std::vector<std::pair<double, double>> want;
    double next = q.from;
    for (std::size_t k = 0; k < times.size();) {
      if (times[k] < next) {
        ++k;
        continue;
      }
      if (times[k] > q.to) break;
      // A sample is a time: every row written at it, then (decimated) the next at or after it plus the
      // interval.
      const double ts = times[k];
      for (; k < times.size() && times[k] == ts; ++k)
        for (int i = 0; i < 3; ++i)
          if (mask & (1 << i)) want.emplace_back(ts, static_cast<double>(k) + 1000.0 * i);
      if (q.interval > 0) next = ts + q.interval;
    }
    std::vector<std::size_t> sizes;
    const auto rows = all_pages(store, q, &sizes);
    ASSERT_EQ(rows.size(), want.size()) << "trial " << trial << " limit " << q.limit << " interval "
                                        << q.interval;
    for (std::size_t k = 0; k < rows.size(); ++k) {
      ASSERT_EQ(key(rows[k]).first, want[k].first) << trial << " row " << k;
      ASSERT_NEAR(key(rows[k]).second, want[k].second, 1e-9) << trial << " row " << k;
    }
    for (const std::size_t n : sizes) EXPECT_LE(n, static_cast<std::size_t>(q.limit));
  }
  // The page's own bounds: a limit outside [1, kMaxRows] and a cursor not of this API are errors, not clamps.
  for (const int bad : {0, -1, TelemetryQuery::kMaxRows + 1})
    EXPECT_THROW(store.telemetry(whole(1000, 2000, bad)), InputError) << bad;
  for (const char* bad : {"x", "1000@", "@5", "1000@5x", "nan@1", "1e999@1", "1000.5"})
    EXPECT_THROW(store.telemetry(whole(1000, 2000, 10, bad)), InputError) << bad;
  const TelemetryPage most = store.telemetry(whole(0, 1e10, TelemetryQuery::kMaxRows));
  // The largest page: full, with a next one, when the record holds more.
  const std::size_t rows_in_record = 3 * times.size(), largest = TelemetryQuery::kMaxRows;
  EXPECT_EQ(most.rows.size(), std::min(rows_in_record, largest));
  EXPECT_EQ(most.next.empty(), rows_in_record <= largest);
}

// The reads are on connections of their own: during a write transaction they see what is committed, at once
// (not the writer's uncommitted rows, and without waiting for it), from several threads.
TEST(Record, ReadsSeeTheCommittedRecordBesideAnOpenWriteAndEachOther) {
  const test::TempDir tmp("dm-readers");
  SqliteStore store(tmp.file("record.sqlite"));
  auto samples = [](double t0, int n) {
    std::vector<Sample> v;
    for (int k = 0; k < n; ++k) {
      Sample q;
      q.time = t0 + 0.1 * k;
      q.axes = 1;
      v.push_back(q);
    }
    return v;
  };
  {
    Transaction tx(store);
    store.add_samples(samples(1000, 100), {"A"});
    tx.commit();
  }
  Transaction open(store);
  store.add_samples(samples(2000, 50), {"A"});
  Event e;
  e.time = 2000;
  store.add_event(e, "");
  std::vector<std::thread> readers;
  std::atomic<int> right{0};
  for (int k = 0; k < 2 * SqliteStore::kReaders; ++k)
    readers.emplace_back([&] {
      for (int n = 0; n < 20; ++n)
        if (store.telemetry(whole(0, 1e10, 1000)).rows.size() == 100u &&
            store.events_since(0, 100).empty() && store.last_event_id() == 0)
          ++right;
    });
  for (auto& r : readers) r.join();
  EXPECT_EQ(right.load(), 2 * SqliteStore::kReaders * 20);
  open.commit();
  EXPECT_EQ(store.telemetry(whole(0, 1e10, 1000)).rows.size(), 150u);
  EXPECT_EQ(store.events_since(0, 100).size(), 1u);
}

TEST(Record, TheLastEventsAreTheLast) {
  const test::TempDir tmp("dm-last-events");
  SqliteStore store(tmp.file("record.sqlite"));
  {
    Transaction tx(store);
    for (int k = 0; k < 30; ++k) {
      Event e;
      e.time = 1000.0 + k;
      fmt::format_to_n(e.text, sizeof e.text - 1, "event {}", k).out[0] = 0;
      store.add_event(e, "");
    }
    tx.commit();
  }
  // The newest, oldest first.
  const std::uint64_t last = store.last_event_id();
  const nlohmann::json tail = store.events_since(last - 5, 5);
  ASSERT_EQ(tail.size(), 5u);
  EXPECT_EQ(tail[0]["text"], "event 25");
  EXPECT_EQ(tail[4]["text"], "event 29");
}

// A move's states come from the loop when it starts, not from the command side's view (which has not seen the
// commands queued before it): two moves sent within one period leave an unconfigured positioner UNCONFIGURED,
// as one does; after a setup a move ends READY.
TEST(Controller, AMovesEndStateIsTheLoopsWhateverTheCommandsBeforeIt) {
  Loop l;
  cmd::SetElevation e;
  e.elevation = units::deg_to_rad(45.0);
  ASSERT_TRUE(l.send(e).accepted);
  ASSERT_TRUE(l.send(CommandKind::kEnable).accepted);
  l.run(0.05);
  const int az1 = l.positioner.axis_index("AZ1");
  const double x0 = l.c.status().axis[static_cast<std::size_t>(az1)].actual;
  auto rest = [](const Status& s) { return !s.moving && s.active_command == 0; };
  cmd::Move m;
  // One move; two sent together (the loop has applied neither); two a few periods apart (the second
  // supersedes the first under way: the command side then sees STARTING, which is no configuration).
  double x = x0;
  for (const double apart : {-1.0, 0.0, 0.05}) {
    for (int k = 0; k < (apart < 0 ? 1 : 2); ++k) {
      x += 1e-3;
      m.targets = {{az1, x}};
      ASSERT_TRUE(l.send(m).accepted);
      if (apart > 0) l.run(apart);
    }
    l.run(0.02);
    ASSERT_TRUE(l.until(rest, 60));
    const Status s = l.c.status();
    EXPECT_EQ(s.motion, MotionState::kUnconfigured) << "apart " << apart;
    EXPECT_NEAR(s.axis[static_cast<std::size_t>(az1)].actual, x, 5e-5) << "apart " << apart;
  }
  const Status ready = l.ready();
  m.targets = {{az1, ready.axis[static_cast<std::size_t>(az1)].demand + 1e-3}};
  ASSERT_TRUE(l.send(m).accepted);
  m.targets = {{az1, ready.axis[static_cast<std::size_t>(az1)].demand + 2e-3}};
  ASSERT_TRUE(l.send(m).accepted);
  l.run(0.02);
  ASSERT_TRUE(l.until(rest, 60));
  EXPECT_EQ(l.c.status().motion, MotionState::kReady);
}

// A program track's next points sent before the loop has started the track (a loaded machine, or a client
// that streams at once) are appended to it, not a new track that drops the first points.
TEST(Controller, PointsSentBeforeTheLoopStartsTheTrackAreAppended) {
  Loop l;
  const Status s0 = l.ready();
  const int az1 = l.positioner.axis_index("AZ1");
  const double x0 = s0.axis[static_cast<std::size_t>(az1)].demand, t0 = l.t + 1.0;
  auto batch = [&](int from, int to) {
    cmd::ProgramTrack c;
    for (int k = from; k < to; ++k) {
      TrackPoint p;
      p.time = t0 + 0.2 * k;
      p.mask = 1U << az1;
      p.position[static_cast<std::size_t>(az1)] = x0 + 1e-4 * k;
      c.points.push_back(p);
    }
    return c;
  };
  const std::uint64_t first = l.id;
  ASSERT_TRUE(l.send(batch(0, 30)).accepted);
  const Answer second = l.send(batch(30, 60));  // the loop has not run since the first
  ASSERT_TRUE(second.accepted) << second.reason;
  ASSERT_TRUE(l.until([](const Status& s) { return s.motion == MotionState::kTracking; }, 5));
  ASSERT_TRUE(l.until([](const Status& s) { return s.motion == MotionState::kReady && !s.moving; }, 60));
  EXPECT_NEAR(l.c.status().axis[static_cast<std::size_t>(az1)].actual, x0 + 1e-4 * 59, 5e-5);
  bool done = false, superseded = false;
  for (const Event& e : l.events)
    if (e.kind == Event::Kind::kCompletion && e.command == first) {
      done |= e.completion == Completion::kDone;
      superseded |= e.completion == Completion::kSuperseded;
    }
  EXPECT_TRUE(done);
  EXPECT_FALSE(superseded);
  // After its end, a new track is a new one (its first point may not be in the past).
  Command late = batch(0, 2);
  EXPECT_FALSE(l.send(late).accepted);
}

TEST(Controller, WarmingBetweenPeriodsChangesNothing) {
  // warm() runs while the loop waits (the period's data read into the cache, each drive's simulation and a
  // retarget rehearsed on copies): two loops given the same commands, one warmed before every period, must
  // publish the same status, bit for bit, through a setup, tracking with the elevation changing and an
  // offset.
  Loop a, b;
  auto both = [&](const Command& c) {
    const Answer x = a.send(c), y = b.send(c);
    EXPECT_EQ(x.accepted, y.accepted);
  };
  cmd::SetElevation e;
  e.elevation = units::deg_to_rad(30);
  both(e);
  cmd::Enable en;
  both(en);
  cmd::Setup s;
  s.receiver = "KQW";
  cmd::ElevationTracking t;
  t.on = true;
  cmd::SetOffset o;
  o.axes = {{a.positioner.axis_index("AX"), 0.0005}};
  int compared = 0;
  for (int k = 0; k < 3000; ++k) {
    if (k == 5) both(s);
    if (k == 2000) both(t);
    if (k == 2400) both(o);
    if (k >= 2000) {
      e.elevation = units::deg_to_rad(30 + 0.01 * (k - 2000));
      both(e);
    }
    b.c.warm();
    a.c.step(a.t);
    b.c.step(b.t);
    a.drain();
    b.drain();
    a.t += a.config.period;
    b.t += b.config.period;
    const Status x = a.c.status(), y = b.c.status();
    ASSERT_EQ(x.motion, y.motion) << "period " << k;
    for (int i = 0; i < x.axes; ++i) {
      const auto I = static_cast<std::size_t>(i);
      ASSERT_EQ(x.axis[I].demand, y.axis[I].demand) << "period " << k << " axis " << i;
      ASSERT_EQ(x.axis[I].actual, y.axis[I].actual) << "period " << k << " axis " << i;
      ASSERT_EQ(x.axis[I].temperature, y.axis[I].temperature) << "period " << k << " axis " << i;
    }
    ++compared;
  }
  EXPECT_EQ(a.c.status().motion, MotionState::kTracking);
  EXPECT_EQ(a.events.size(), b.events.size());
  EXPECT_EQ(compared, 3000);
}

TEST(SimulatedDrive, RehearsingReachesWhereAdvancingDoesAndChangesNothing) {
  // The loop rehearses each drive's next period while it waits: the position must be the one advance()
  // then reaches (the same sub-steps), at rest, moving under its position loop, braking and at a final limit,
  // and the drive must read exactly as before.
  const operations::Positioner p = presets::medicina_positioner();
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int moving = 0;
  for (int k = 0; k < 200; ++k) {
    const operations::Axis& a = p.axes()[static_cast<std::size_t>(k) % p.axes().size()];
    const double mid = 0.5 * (a.stroke.lower + a.stroke.upper), span = a.stroke.upper - a.stroke.lower;
    SimulatedDrive d(a, p.drive_of(a).actuator, mid, 293.15, 0.0);
    d.set_elevation(units::deg_to_rad(90 * std::abs(u(rng))));
    double t = 0.0;
    if (k % 4 != 0) d.enable();
    const double target = mid + 0.3 * span * u(rng);
    for (int n = 0; n < 50 + k; ++n) {
      t += 0.01;
      d.set_point(target, 0.0, 0.0);
      d.advance(t);
    }
    if (k % 7 == 3) d.disable();  // braking from a speed
    const DriveReading before = d.read();
    moving += before.speed != 0.0;
    const double dt = ((k % 2 ? 0.01 : 0.001) + t) - t;  // the step advance(t + dt) will take
    const double rehearsed = d.rehearse(dt);
    const DriveReading same = d.read();
    EXPECT_EQ(same.position, before.position);
    EXPECT_EQ(same.speed, before.speed);
    EXPECT_EQ(same.torque, before.torque);
    EXPECT_EQ(same.temperature, before.temperature);
    d.advance(t + dt);
    EXPECT_EQ(rehearsed, d.read().position) << "case " << k;
  }
  EXPECT_GT(moving, 100);
}

TEST(Controller, AMotionCutShortLeavesATrueMotionState) {
  // Issue 20: a focus change interrupted by disable left TRANSFER_TO_PRIMARY with nothing moving, and every
  // later set position was refused by that state. Cut short by disable, standby or a fault, a transfer, a
  // setup or a park leaves UNCONFIGURED (no receiver set up); a scan leaves READY.
  for (int how = 0; how < 3; ++how) {
    Loop l;
    l.ready("KQW");
    ASSERT_TRUE(l.to_primary("XXP").accepted);
    ASSERT_TRUE(l.until([](const Status& s) { return s.motion == MotionState::kTransferToPrimary && s.moving; },
                        10));
    l.run(1.0);
    auto drive_fault = [&](bool on) {
      cmd::SimulateFault e;
      e.fault = FaultKind::kDriveFault;
      e.axis = 1;
      e.on = on;
      ASSERT_TRUE(l.send(e).accepted);
    };
    if (how == 0) {
      ASSERT_TRUE(l.send(CommandKind::kDisable).accepted);
    } else if (how == 1) {
      ASSERT_TRUE(l.send(CommandKind::kStandby).accepted);
    } else {
      drive_fault(true);
    }
    l.run(3.0);
    EXPECT_EQ(l.c.status().motion, MotionState::kUnconfigured) << how;
    EXPECT_STREQ(l.c.status().receiver, "") << how;
    if (how == 2) {
      drive_fault(false);
      l.run(0.05);
      ASSERT_TRUE(l.send(CommandKind::kReset).accepted);
      l.run(0.05);
    }
    // The next motion is taken: enable, then a move of one axis, and a setup from there.
    ASSERT_TRUE(l.send(CommandKind::kEnable).accepted);
    l.run(0.05);
    cmd::Move m;
    m.targets = {{0, l.c.status().axis[0].demand + 1e-3}};
    const Answer a = l.send(m);
    EXPECT_TRUE(a.accepted) << how << ": " << a.reason;
    l.run(2.0);
    cmd::SetElevation e;
    e.elevation = units::deg_to_rad(45);
    ASSERT_TRUE(l.send(e).accepted);
    cmd::Setup s;
    s.receiver = "KQW";
    const Answer b = l.send(s);
    EXPECT_TRUE(b.accepted) << how << ": " << b.reason;
  }
  // A scan cut short keeps its receiver set up.
  Loop l;
  l.ready("KQW");
  cmd::Scan sc;
  sc.axis = 0;
  sc.range = 2e-3;
  sc.duration = 10;
  ASSERT_TRUE(l.send(sc).accepted);
  ASSERT_TRUE(l.until([](const Status& s) { return s.motion == MotionState::kScanning; }, 5));
  ASSERT_TRUE(l.send(CommandKind::kDisable).accepted);
  l.run(0.1);
  EXPECT_EQ(l.c.status().motion, MotionState::kReady);
  EXPECT_STREQ(l.c.status().receiver, "KQW");
}

TEST(Controller, EveryPlanIsCheckedByTheSafetyRulesBeforeAnythingMoves) {
  // Issue 20's findings, refused at once by the rules the loop's last guard applies (operations/safety.hpp),
  // where they were accepted and then latched FAULT in the loop.
  {
    // A program track lowering ZP from 0 to -28 mm with AY at 0 (ZP below its retracted height with AY
    // below its clearance).
    Loop l;
    l.ready("KQW");
    const Status s = l.c.status();
    const int zp = l.positioner.axis_index("ZP");
    cmd::ProgramTrack c;
    for (int k = 0; k < 20; ++k) {
      TrackPoint p;
      p.time = l.t + 1.0 + 0.5 * k;
      p.mask = 1U << zp;
      for (int i = 0; i < s.axes; ++i) p.position[static_cast<std::size_t>(i)] = s.axis[static_cast<std::size_t>(i)].demand;
      p.position[static_cast<std::size_t>(zp)] = s.axis[static_cast<std::size_t>(zp)].demand - 1.4e-3 * k;
      c.points.push_back(p);
    }
    const Answer a = l.send(c);
    EXPECT_FALSE(a.accepted);
    EXPECT_EQ(a.code, Refusal::kInterlock) << a.reason;
    l.run(12);
    EXPECT_NE(l.c.status().summary, SummaryState::kFault);
  }
  {
    // At the primary focus: a scan of AZ1 is refused like a move of AZ1 (the mirror does not move while the
    // receivers are down); a scan of ZP, a receiver's axis, is taken.
    Loop l;
    l.ready("KQW");
    ASSERT_TRUE(l.to_primary("XXP").accepted);
    ASSERT_TRUE(l.until([](const Status& s) { return s.motion == MotionState::kReady && !s.moving; }, 600));
    const int az1 = l.positioner.axis_index("AZ1"), zp = l.positioner.axis_index("ZP");
    cmd::Move m;
    m.targets = {{az1, l.c.status().axis[static_cast<std::size_t>(az1)].demand + 1e-3}};
    const Answer move = l.send(m);
    cmd::Scan sc;
    sc.axis = az1;
    sc.range = 2e-3;
    sc.duration = 5;
    const Answer scan = l.send(sc);
    EXPECT_FALSE(move.accepted);
    EXPECT_FALSE(scan.accepted);
    EXPECT_EQ(scan.code, Refusal::kInterlock) << scan.reason;
    EXPECT_EQ(move.code, Refusal::kInterlock) << move.reason;
    sc.axis = zp;
    const Answer zscan = l.send(sc);
    EXPECT_TRUE(zscan.accepted) << zscan.reason;
    l.run(8);
    EXPECT_EQ(l.c.status().summary, SummaryState::kEnabled);
  }
}
