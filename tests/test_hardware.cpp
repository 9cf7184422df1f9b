// The controller on a back-end that is not the simulated one (service/hardware.hpp): a scripted plant that
// records what it is told (tests/scripted_hardware.hpp), written against the interface alone. The loop's
// lifecycle calls, its reads and writes, its fault handling on a drive's own fault and a pre-limit switch, and
// what needs a simulation refused.

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <unistd.h>

#include <bit>
#include <cmath>
#include <filesystem>
#include <memory>

#include "dishmotion/core/error.hpp"
#include "dishmotion/core/units.hpp"
#include "dishmotion/operations/plans.hpp"
#include "dishmotion/presets.hpp"
#include "dishmotion/service/controller.hpp"
#include "dishmotion/service/service.hpp"
#include "scripted_hardware.hpp"
#include "test_support.hpp"

using namespace dishmotion;
using namespace dishmotion::service;
using dishmotion::testing::ScriptedHardware;

namespace {

struct Rig {
  ControllerConfig config;
  operations::Positioner positioner = presets::medicina_positioner();
  ScriptedHardware* hw = nullptr;
  std::unique_ptr<Controller> c;
  double t = 1.8e9;
  std::uint64_t id = 1;

  explicit Rig(std::vector<double> start = {}) {
    if (start.empty()) start = positioner.rest_at_secondary();
    auto h = std::make_unique<ScriptedHardware>(positioner, start);
    hw = h.get();
    c = std::make_unique<Controller>(positioner, config, t, std::move(h));
  }
  Answer send(const Command& cmd) { return c->submit(cmd, id++, t); }
  Answer send(CommandKind k) { return send(Command::of(k)); }
  void run(double seconds) {
    Event e;
    Sample s;
    for (const double end = t + seconds; t < end; t += config.period) {
      c->step(t);
      while (c->next_event(e)) {
      }
      while (c->next_sample(s)) {
      }
    }
  }
  Status status() const { return c->status(); }
  void elevation(double deg) {
    cmd::SetElevation e;
    e.elevation = units::deg_to_rad(deg);
    ASSERT_TRUE(send(e).accepted);
  }
  /// Enabled at 45°, AX moving (5 mm out, 0.3 s into the move): the start of the fault tests.
  void moving() {
    elevation(45);
    ASSERT_TRUE(send(CommandKind::kEnable).accepted);
    run(0.05);
    cmd::Move m;
    m.targets = {{0, status().axis[0].demand + 5e-3}};
    ASSERT_TRUE(send(m).accepted);
    run(0.3);
    ASSERT_TRUE(status().moving);
  }
};

}  // namespace

TEST(Hardware, TheAxesAreTakenOverWhereTheDrivesFindThem) {
  std::vector<double> start = presets::medicina_positioner().rest_at_secondary();
  start[0] += 1.5e-3, start[3] -= 0.7e-3;  // not the rest state the simulated drives start at
  Rig r(start);
  EXPECT_EQ(r.hw->reads, 1);  // the first reading, at construction
  EXPECT_FALSE(r.c->simulated());
  for (int i = 0; i < 7; ++i) {
    EXPECT_EQ(r.status().axis[static_cast<std::size_t>(i)].demand, start[static_cast<std::size_t>(i)]);
    EXPECT_EQ(r.status().axis[static_cast<std::size_t>(i)].actual, start[static_cast<std::size_t>(i)]);
  }
  r.run(0.1);
  EXPECT_EQ(r.hw->reads, 1 + 10);  // one read a period
  EXPECT_EQ(r.hw->writes, 0);      // nothing written before ENABLED
  EXPECT_EQ(r.hw->activations, 0);
}

TEST(Hardware, EnableSetupAndDisableGoThroughTheLifecycle) {
  Rig r;
  r.elevation(45);
  ASSERT_TRUE(r.send(CommandKind::kEnable).accepted);
  r.run(0.05);
  EXPECT_EQ(r.hw->activations, 1);
  EXPECT_TRUE(r.hw->active);
  EXPECT_EQ(r.status().summary, SummaryState::kEnabled);
  // Enabling again changes nothing (no second take-over).
  ASSERT_TRUE(r.send(CommandKind::kEnable).accepted);
  r.run(0.05);
  EXPECT_EQ(r.hw->activations, 1);
  cmd::Setup s;
  s.receiver = "KQW";
  ASSERT_TRUE(r.send(s).accepted);
  for (int k = 0; k < 6000 && r.status().motion != MotionState::kReady; ++k) r.run(0.01);
  ASSERT_EQ(r.status().motion, MotionState::kReady);
  // The plan: the receiver's positions at 45°, from the operations layer (not from the controller).
  const operations::MovePlan plan =
      operations::plan_setup(r.positioner, r.positioner.rest_at_secondary(), "KQW", units::deg_to_rad(45));
  const operations::AxisPositions& want = plan.to;
  for (int i = 0; i < 7; ++i) {
    const auto I = static_cast<std::size_t>(i);
    EXPECT_NEAR(r.hw->position(i), want[I], 1e-9) << r.positioner.axes()[I].name;
    EXPECT_EQ(r.hw->last[I].position, r.status().axis[I].demand);  // what was written is the demand
  }
  EXPECT_GT(r.hw->writes, 100);
  EXPECT_EQ(r.hw->writes_while_inactive, 0);
  ASSERT_TRUE(r.send(CommandKind::kDisable).accepted);
  const long writes = r.hw->writes;
  r.run(0.1);
  EXPECT_EQ(r.hw->deactivations, 1);
  EXPECT_FALSE(r.hw->active);
  EXPECT_EQ(r.hw->writes, writes);  // nothing written once inactive
}

TEST(Hardware, ADrivesOwnFaultLatchesAndIsResetOnlyOnceItsCauseIsGone) {
  Rig r;
  r.moving();
  r.hw->drive_fault(2, true);
  r.run(0.01);  // one period: the fault read, every amplifier off (stop category 0)
  EXPECT_EQ(r.status().summary, SummaryState::kFault);
  EXPECT_NE(r.status().faults & (1U << static_cast<int>(FaultKind::kDriveFault)), 0u);
  EXPECT_FALSE(r.hw->active);
  EXPECT_EQ(r.hw->errors, 1);
  // The cause still there: a reset clears nothing the drive still reports.
  ASSERT_TRUE(r.send(CommandKind::kReset).accepted);
  r.run(0.05);
  EXPECT_EQ(r.hw->recoveries, 1);
  EXPECT_EQ(r.status().axis[2].drive, DriveStatus::kFault);
  EXPECT_FALSE(r.send(CommandKind::kEnable).accepted);
  // Gone: the next reset clears it, and enable powers the drives again.
  r.hw->drive_fault(2, false);
  r.run(0.05);
  if (r.status().summary == SummaryState::kFault) {
    ASSERT_TRUE(r.send(CommandKind::kReset).accepted);
    r.run(0.05);
  }
  EXPECT_EQ(r.status().axis[2].drive, DriveStatus::kDisabled);
  ASSERT_TRUE(r.send(CommandKind::kEnable).accepted) << r.send(CommandKind::kEnable).reason;
  r.run(0.05);
  EXPECT_TRUE(r.hw->active);
  EXPECT_EQ(r.status().summary, SummaryState::kEnabled);
}

TEST(Hardware, APrelimitSwitchFromTheDrivesIsAFault) {
  Rig r;
  r.moving();
  r.hw->prelimit_axis = 4;
  r.run(0.01);
  EXPECT_EQ(r.status().summary, SummaryState::kFault);
  EXPECT_TRUE(r.status().axis[4].limits.prelimit_positive);
  // Stop category 1: braked to rest under control, the amplifiers on until then, then off.
  EXPECT_TRUE(r.hw->active);
  EXPECT_NE(r.status().axis[0].demand_velocity, 0.0);
  r.run(3.0);
  EXPECT_EQ(r.status().axis[0].demand_velocity, 0.0);
  EXPECT_FALSE(r.hw->active);
  EXPECT_EQ(r.hw->errors, 0);
  EXPECT_EQ(r.hw->deactivations, 1);
}

TEST(Hardware, AFinalLimitSwitchIsItsOwnFaultAndStopsEveryDriveAtOnce) {
  Rig r;
  r.moving();
  r.hw->final_axis = 4;
  r.run(0.01);
  EXPECT_EQ(r.status().summary, SummaryState::kFault);
  EXPECT_NE(r.status().faults & kFaultLimitSwitch, 0u);
  EXPECT_EQ(r.status().fault_note[std::countr_zero(kFaultLimitSwitch)].axis, 4);
  EXPECT_FALSE(r.hw->active);  // stop category 0: in the period the switch is read
  EXPECT_EQ(r.hw->errors, 1);
  // Held off while the switch is pressed; the axis is moved off it by hand, then the reset is taken.
  EXPECT_FALSE(r.send(CommandKind::kReset).accepted);
  r.hw->final_axis = -1;
  r.run(0.02);
  ASSERT_TRUE(r.send(CommandKind::kReset).accepted);
  r.run(0.02);
  EXPECT_NE(r.status().summary, SummaryState::kFault);
}

TEST(Hardware, TheDrivesEmergencyStopChainLatchesAndHoldsOffTheReset) {
  // The e-stop chain of real drives (HAL's estop-in): open → emergency_stop fault, the amplifiers off in the
  // same period (Hardware::error); a reset is refused with code state while it stays open, taken once closed.
  Rig r;
  r.elevation(45);
  ASSERT_TRUE(r.send(CommandKind::kEnable).accepted);
  r.run(0.05);
  ASSERT_TRUE(r.hw->active);
  r.hw->estop = true;
  r.run(0.01);
  EXPECT_EQ(r.status().summary, SummaryState::kFault);
  EXPECT_TRUE(r.status().faults & (1U << static_cast<int>(FaultKind::kEmergencyStop)));
  EXPECT_TRUE(r.status().estop_input);
  EXPECT_FALSE(r.hw->active);
  EXPECT_GE(r.hw->errors, 1);
  const Answer a = r.send(CommandKind::kReset);
  EXPECT_FALSE(a.accepted);
  EXPECT_EQ(a.code, Refusal::kState) << a.reason;
  r.hw->estop = false;
  r.run(0.02);
  EXPECT_FALSE(r.status().estop_input);
  ASSERT_TRUE(r.send(CommandKind::kReset).accepted);
  r.run(0.02);
  EXPECT_NE(r.status().summary, SummaryState::kFault);
  ASSERT_TRUE(r.send(CommandKind::kEnable).accepted);
  r.run(0.02);
  EXPECT_EQ(r.status().summary, SummaryState::kEnabled);
}

TEST(Hardware, WhatNeedsASimulationIsRefusedOnOtherDrives) {
  Rig r;
  cmd::SimulateFault f;
  f.fault = FaultKind::kDriveFault;
  f.axis = 1;
  f.on = true;
  const Answer a = r.send(f);
  EXPECT_FALSE(a.accepted);
  EXPECT_EQ(a.code, Refusal::kArgument) << a.reason;
}

TEST(Hardware, DrivesForAnotherNumberOfAxesAreRefused) {
  const operations::Positioner p = presets::medicina_positioner();
  std::vector<double> five(5, 0.0);
  EXPECT_THROW(Controller(p, ControllerConfig{}, 0.0, std::make_unique<ScriptedHardware>(p, five)), InputError);
}

TEST(Hardware, TheServiceTakesABackEndFromItsConfiguration) {
  // A back-end plugs in through ServiceConfig::drives, without a change to the controller; a faster clock
  // needs simulated drives.
  const test::TempDir tmp("dm-hardware");
  const std::filesystem::path dir = tmp.path() / "state";
  ServiceConfig cfg;
  cfg.state_dir = dir.string();
  int built = 0;
  cfg.drives = [&](const operations::Positioner& p, double) {
    ++built;
    return std::make_unique<ScriptedHardware>(p, p.rest_at_secondary());
  };
  cfg.time_scale = 10;
  EXPECT_THROW(Service{cfg}, InputError);
  EXPECT_FALSE(std::filesystem::exists(dir));  // refused before anything was created
  cfg.time_scale = 1;
  {
    Service s(cfg);
    EXPECT_EQ(built, 2);
  }
}

// The interlock's tolerance (operations/safety.hpp): demands held at the retract boundary with the actual ZP
// lagging within the tolerance are no fault; the actual positions entering the zone less the tolerance are;
// and the way out (the receivers up, then the mirror) is taken without a restart, checked like any motion.
TEST(Hardware, TheInterlockAllowsTheFollowingErrorWatchesTheActualPositionsAndHasAWayOut) {
  Rig r;
  const operations::Positioner& p = r.positioner;
  const int zp = p.axis_index("ZP"), ay = p.axis_index("AY");
  const operations::FocusChangeRules& fc = p.description().focus_change;
  ASSERT_GT(fc.interlock_tolerance, 0.0);
  r.elevation(45);
  ASSERT_TRUE(r.send(CommandKind::kEnable).accepted);
  r.run(0.5);
  auto move = [&](int axis, double x) {
    cmd::Move m;
    m.targets = {{axis, x}};
    return r.send(m);
  };
  // AY well below its clearance, ZP exactly at the retracted height: the demands on the boundary.
  ASSERT_TRUE(move(ay, 29.95e-3).accepted);
  r.run(20);
  ASSERT_TRUE(move(zp, fc.zp_retracted).accepted);
  r.run(5);
  ASSERT_EQ(r.status().summary, SummaryState::kEnabled);
  ASSERT_NEAR(r.status().axis[static_cast<std::size_t>(zp)].demand, fc.zp_retracted, 1e-12);
  // A lag of a tenth of the tolerance: the actual ZP inside the heights, outside the zone less the tolerance.
  r.hw->lag[static_cast<std::size_t>(zp)] = 0.1 * fc.interlock_tolerance;
  r.run(5);
  EXPECT_EQ(r.status().summary, SummaryState::kEnabled) << r.status().fault_note[9].text << r.status().fault_note[8].text;
  EXPECT_LT(r.status().axis[static_cast<std::size_t>(zp)].actual, fc.zp_retracted);
  // Beyond the tolerance: the actual positions enter the zone: FAULT, interlock.
  r.hw->lag[static_cast<std::size_t>(zp)] = 1.2 * fc.interlock_tolerance;
  r.run(1);
  Status s = r.status();
  ASSERT_EQ(s.summary, SummaryState::kFault);
  EXPECT_TRUE(s.faults & kFaultInterlock);
  EXPECT_EQ(s.guard_refusals, 0U);  // the actual positions' watch, not the set points' guard
  // Out of it without a restart: reset, enable where the axes are (inside the zone: no new fault).
  r.hw->lag = {};
  ASSERT_TRUE(r.send(CommandKind::kReset).accepted);
  r.run(0.5);
  ASSERT_TRUE(r.send(CommandKind::kEnable).accepted);
  r.run(0.5);
  s = r.status();
  ASSERT_EQ(s.summary, SummaryState::kEnabled) << s.fault_note[9].text << "|" << s.fault_note[8].text;
  const double zp_in = s.axis[static_cast<std::size_t>(zp)].demand;
  EXPECT_LT(zp_in, fc.zp_retracted - fc.interlock_tolerance);
  // Deeper in is refused, so is the mirror while the receivers are down: both by the interlock.
  Answer a = move(zp, zp_in - 1e-3);
  EXPECT_EQ(a.code, Refusal::kInterlock) << a.reason;
  a = move(ay, 75e-3);
  EXPECT_EQ(a.code, Refusal::kInterlock) << a.reason;
  // The way out: park (the receivers up first, then the mirror), checked and carried out.
  a = r.send(CommandKind::kPark);
  ASSERT_TRUE(a.accepted) << a.reason;
  r.run(120);
  s = r.status();
  EXPECT_EQ(s.summary, SummaryState::kEnabled);
  EXPECT_EQ(s.motion, MotionState::kParked);
  EXPECT_EQ(s.guard_refusals, 0U);
  EXPECT_GE(s.axis[static_cast<std::size_t>(zp)].actual, fc.zp_retracted);
}
