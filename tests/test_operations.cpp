// Operations: the positioner configuration, and the plans for setup, focus change, beam switching and
// tracking. (The drive simulation and the pre-limit stop: test_drive_simulation.cpp.)

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "dishmotion/config/positioner_config.hpp"
#include "dishmotion/core/error.hpp"
#include "dishmotion/core/rotation.hpp"
#include "dishmotion/drives/checks.hpp"
#include "dishmotion/drives/simulation.hpp"
#include "dishmotion/operations/plans.hpp"
#include "dishmotion/presets.hpp"
#include "dishmotion/subreflector/pivot.hpp"
#include "test_support.hpp"

using namespace dishmotion;
using units::deg_to_rad;
using units::mm_to_m;

namespace {

const operations::Positioner& medicina() { return test::medicina_positioner(); }

// The trapezoid's time for distance d at V, A (triangular when short).
double trapezoid_time(double d, double V, double A) {
  return d >= V * V / A ? d / V + V / A : 2.0 * std::sqrt(d / A);
}

}  // namespace

// ------------------------------------------------------------------------------

TEST(PositionerConfig, PresetReadsTheMedicinaLimits) {
  const auto& p = medicina();
  EXPECT_EQ(p.axes().size(), 7u);
  EXPECT_DOUBLE_EQ(p.axis("AZ2").stroke.upper, 0.125);
  EXPECT_DOUBLE_EQ(p.axis("YP").stroke.lower, -0.362);
  EXPECT_DOUBLE_EQ(p.axis("ZP").stroke.lower, -0.337);
  EXPECT_DOUBLE_EQ(p.axis("YP").limits.velocity, 0.008);
  EXPECT_DOUBLE_EQ(p.axis("AX").limits.velocity, 0.014);
  EXPECT_DOUBLE_EQ(p.axis("AX").min_speed, 1e-5);
  EXPECT_DOUBLE_EQ(p.description().position_tolerance, 5e-5);
  EXPECT_THROW((void)p.axis("AW"), InputError);
  EXPECT_THROW((void)p.receiver("NOPE"), InputError);
  EXPECT_EQ(p.receiver("P3a").code, "KKC0");
}

TEST(PositionerConfig, MalformedFilesNameTheLine) {
  auto line_of = [](const std::string& text) {
    try {
      (void)config::parse_positioner(text, "p.toml");
    } catch (const ConfigError& e) {
      return e.line();
    }
    return -1;
  };
  const std::string head =
      "name = \"t\"\nposition_tolerance_mm = 0.05\nsettle_s = 0.2\ncontrol_period_s = 0.01\ntrack_interval_s "
      "= 0.2\n";
  const std::string axis =
      "[[axis]]\nname = \"AX\"\ndrive = \"X\"\nstroke_mm = [-80, 80]\nspeed_mm_s = [0.01, 14]\n"
      "acceleration_mm_s2 = 50\njerk_mm_s3 = 500\n";
  const std::string fc =
      "[focus_change]\nsubreflector_park_mm = { AY = 75 }\nreceiver_park_mm = { ZP = 0 }\n"
      "zp_retracted_mm = -5\nay_clear_mm = 70\ninterlock_tolerance_mm = 0.5\n";
  EXPECT_EQ(line_of(head + axis + fc), -1);
  EXPECT_EQ(line_of("name = \"t\"\nposition_tolerance_mm = -1\n"), 2);  // not > 0
  EXPECT_EQ(line_of(head + "[[axis]]\nname = \"AX\"\ndrive = \"X\"\nstroke_mm = [80, -80]\n"),
            9);  // inverted
  EXPECT_EQ(line_of(head + "[[axis]]\nname = \"AX\"\ndrive = \"X\"\nstroke_in = [-3, 3]\n"),
            9);  // the unit is wrong: the line of the wrong key
  EXPECT_EQ(line_of(head + "[[axis]]\nname = \"AX\"\ndrive = \"X\"\nstroke_mm = [-80, 80]\n"), 6);  // missing
  EXPECT_EQ(line_of(head + axis + fc + "colour = 3\n"), 19);
  EXPECT_EQ(line_of(head + axis + "[focus_change]\nsubreflector_park_mm = { AY = 75 }\nreceiver_park_mm = { ZP = 0 }\n"
                    "zp_retracted_mm = -5\nay_clear_mm = 70\ninterlock_tolerance_mm = 0\n"),
            18);  // the tolerance stated, and > 0
  EXPECT_EQ(line_of(head + axis + "[focus_change\n"), 13);  // the unclosed table header on line 13
}

// ---- Setup and focus change
// --------------------------------------------------------------------------------

TEST(Setup, TargetsAreTheReceiversReadingsAndTheTimeIsTheSynchronisedMove) {
  const auto& p = medicina();
  const auto from = p.rest_at_secondary();
  const double el = deg_to_rad(45.0);
  const operations::MovePlan m = operations::plan_setup(p, from, "KQW", el);
  EXPECT_EQ(m.state, "setup");
  const subreflector::ActuatorVector a = subreflector::readings_at(p.subreflector(), p.receiver("KQW"), el);
  for (int k = 0; k < 5; ++k) EXPECT_EQ(m.to[static_cast<std::size_t>(p.subreflector_axis(k))], a[k]);
  ASSERT_EQ(m.steps.size(), 1u);
  // The slowest axis alone sets the time: AY (12.1 mm) on its jerk-limited profile.
  double slowest = 0;
  for (int k = 0; k < 5; ++k) {
    const auto I = static_cast<std::size_t>(p.subreflector_axis(k));
    slowest =
        std::max(slowest, motion::ScalarProfile(std::abs(m.to[I] - from[I]), p.axes()[I].limits).duration());
  }
  EXPECT_NEAR(m.total_time, slowest + p.description().settle_time, 1e-9);
  for (const auto& mv : m.steps[0].moves) EXPECT_NEAR(mv.duration, slowest, 1e-9);
  // Already there: nothing moves.
  EXPECT_TRUE(operations::plan_setup(p, m.to, "KQW", el).steps.empty());
  // Refused, not clamped.
  EXPECT_THROW((void)operations::plan_setup(p, from, "KQW", deg_to_rad(91.0)), LimitError);
  auto bad = from;
  bad[static_cast<std::size_t>(p.axis_index("ZP"))] = -0.340;  // below ZP's −337 mm
  try {
    (void)operations::plan_setup(p, bad, "KQW", el);
    FAIL();
  } catch (const LimitError& e) {
    EXPECT_NE(std::string(e.what()).find("ZP = -340"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("-337"), std::string::npos) << e.what();
  }
}

TEST(FocusChange, EveryTransferKeepsTheInterlocks) {
  // Between every pair of receivers and at several elevations: YP and the mirror move only while the
  // receivers are up, ZP goes below the retracted height only while AY is clear, and every axis ends on
  // its target.
  const auto& p = medicina();
  const auto& fc = p.description().focus_change;
  const auto Y = static_cast<std::size_t>(p.axis_index("YP")),
             Z = static_cast<std::size_t>(p.axis_index("ZP")),
             AY = static_cast<std::size_t>(p.axis_index("AY"));
  int transfers = 0;
  for (const auto& r0 : p.receivers())
    for (const auto& r1 : p.receivers())
      for (double el : {10.0, 45.0, 85.0}) {
        const auto from = p.positions_for(r0, deg_to_rad(el));
        const operations::MovePlan m = operations::plan_setup(p, from, r1.code, deg_to_rad(el));
        auto cur = from;
        for (const auto& s : m.steps) {
          bool moves_y_or_mirror = false, lowers_z = false;
          for (const auto& mv : s.moves) {
            if (mv.axis == "ZP")
              lowers_z = std::min(mv.from, mv.to) < fc.zp_retracted;
            else
              moves_y_or_mirror = true;
          }
          if (moves_y_or_mirror) {
            EXPECT_GE(cur[Z], fc.zp_retracted) << r0.code << " → " << r1.code << ": " << s.what;
            for (const auto& mv : s.moves)
              if (mv.axis == "ZP") {
                EXPECT_GE(std::min(mv.from, mv.to), fc.zp_retracted);
              }
          }
          if (lowers_z) {
            EXPECT_FALSE(moves_y_or_mirror) << s.what;
            EXPECT_GE(cur[AY], fc.ay_clear) << r0.code << " → " << r1.code;
          }
          for (const auto& mv : s.moves) cur[static_cast<std::size_t>(p.axis_index(mv.axis))] = mv.to;
          EXPECT_FALSE(s.why.empty());
        }
        for (std::size_t i = 0; i < cur.size(); ++i) EXPECT_NEAR(cur[i], m.to[i], 1e-15);
        if (m.state != "setup") ++transfers;
        // Steps follow one another.
        double t = 0;
        for (const auto& s : m.steps) {
          EXPECT_NEAR(s.start, t, 1e-12);
          t += s.duration;
        }
        EXPECT_NEAR(m.total_time, t, 1e-12);
        (void)Y;
      }
  EXPECT_EQ(transfers,
            2 * 5 * 2 * 3);  // five Cassegrain feeds × two primary receivers, both ways, 3 elevations
}

TEST(FocusChange, ToPrimaryThenBackInTheStatedOrder) {
  const auto& p = medicina();
  const auto kqw = p.positions_for(p.receiver("KQW"), deg_to_rad(45.0));
  const operations::MovePlan up =
      operations::plan_focus_change(p, kqw, operations::Focus::kPrimary, deg_to_rad(45.0));
  EXPECT_EQ(up.state, "transfer to primary");
  EXPECT_EQ(up.receiver, "XXP");
  ASSERT_EQ(up.steps.size(), 2u);  // the receivers are already up
  EXPECT_EQ(up.steps[1].moves.size(), 1u);
  EXPECT_EQ(up.steps[1].moves[0].axis, "ZP");
  // YP's 331 mm at 8 mm/s (20 mm/s², 200 mm/s³) is the slowest of step 1; ZP's 307 mm is step 2.
  const auto& yp = p.axis("YP");
  EXPECT_NEAR(up.steps[0].duration, motion::ScalarProfile(0.33109, yp.limits).duration() + 0.2, 1e-9);
  EXPECT_NEAR(up.steps[1].duration, motion::ScalarProfile(0.30692, p.axis("ZP").limits).duration() + 0.2,
              1e-9);
  const operations::MovePlan down =
      operations::plan_focus_change(p, up.to, operations::Focus::kSecondary, deg_to_rad(45.0));
  EXPECT_EQ(down.state, "transfer to secondary");
  ASSERT_EQ(down.steps.size(), 2u);
  EXPECT_EQ(down.steps[0].moves[0].axis, "ZP");  // receivers up first
  for (std::size_t i = 0; i < kqw.size(); ++i) EXPECT_NEAR(down.to[i], kqw[i], 1e-15);
  EXPECT_THROW((void)operations::plan_focus_change(p, kqw, operations::Focus::kPrimary, 0.7, "KQW"),
               InputError);
}

TEST(FocusChange, ToGivenPositionsAgreesWithTheReceiversPlanAndRefusesWhatIsNotOfThatFocus) {
  // The MSCU's focus change: the primary's YP and ZP given (here XXP's at 45°) must plan exactly what the
  // receiver's focus change plans, since XXP's other axes are at their primary-focus parks.
  const auto& p = medicina();
  const auto kqw = p.positions_for(p.receiver("KQW"), deg_to_rad(45.0));
  const auto xxp = p.positions_for(p.receiver("XXP"), deg_to_rad(45.0));
  const auto Y = static_cast<std::size_t>(p.axis_index("YP")),
             Z = static_cast<std::size_t>(p.axis_index("ZP"));
  const operations::MovePlan by_receiver =
      operations::plan_focus_change(p, kqw, operations::Focus::kPrimary, deg_to_rad(45.0));
  const operations::MovePlan given =
      operations::plan_focus_change_to(p, kqw, operations::Focus::kPrimary, {{"YP", xxp[Y]}, {"ZP", xxp[Z]}});
  EXPECT_EQ(given.state, "transfer to primary");
  EXPECT_EQ(given.receiver, "-");
  ASSERT_EQ(given.steps.size(), by_receiver.steps.size());
  for (std::size_t k = 0; k < given.steps.size(); ++k)
    EXPECT_NEAR(given.steps[k].duration, by_receiver.steps[k].duration, 1e-12);
  for (std::size_t i = 0; i < xxp.size(); ++i) EXPECT_NEAR(given.to[i], by_receiver.to[i], 1e-15) << i;
  // Back: the mirror's five given, the receivers to their park.
  std::vector<std::pair<std::string, double>> mirror;
  for (const char* n : {"AX", "AY", "AZ1", "AZ2", "AZ3"})
    mirror.emplace_back(n, kqw[static_cast<std::size_t>(p.axis_index(n))]);
  const operations::MovePlan back =
      operations::plan_focus_change_to(p, given.to, operations::Focus::kSecondary, mirror);
  EXPECT_EQ(back.state, "transfer to secondary");
  EXPECT_EQ(back.steps[0].moves[0].axis, "ZP");  // the receivers up first
  for (std::size_t i = 0; i < kqw.size(); ++i) EXPECT_NEAR(back.to[i], kqw[i], 1e-15) << i;
  // Refused: an axis of the other focus, one missing, outside a stroke, not at that focus.
  EXPECT_THROW((void)operations::plan_focus_change_to(p, kqw, operations::Focus::kPrimary,
                                                      {{"AX", 0.0}, {"ZP", xxp[Z]}}),
               InputError);
  EXPECT_THROW((void)operations::plan_focus_change_to(p, kqw, operations::Focus::kPrimary, {{"YP", xxp[Y]}}),
               InputError);
  EXPECT_THROW((void)operations::plan_focus_change_to(p, kqw, operations::Focus::kPrimary,
                                                      {{"YP", xxp[Y]}, {"ZP", -0.5}}),
               LimitError);
  EXPECT_THROW((void)operations::plan_focus_change_to(p, kqw, operations::Focus::kPrimary,
                                                      {{"YP", xxp[Y]}, {"ZP", 0.0}}),
               InputError);
}

// ---- Beam switching
// ----------------------------------------------------------------------------------------

TEST(BeamSwitch, TimeBudgetByHand) {
  const auto& p = medicina();
  const double T = deg_to_rad(0.1), dwell = 5.0;
  const operations::BeamSwitchPlan b = operations::plan_beam_switch(p, "KQW", deg_to_rad(45.0), T, dwell, 10);
  // By hand: each axis's trapezoid between the two positions; the synchronised move takes the slowest.
  double move = 0;
  for (int k = 0; k < 5; ++k) {
    const auto I = static_cast<std::size_t>(p.subreflector_axis(k));
    const double d = std::abs(b.plus[I] - b.minus[I]);
    if (d > 0)
      move = std::max(move, trapezoid_time(d, p.axes()[I].limits.velocity, p.axes()[I].limits.acceleration));
  }
  EXPECT_NEAR(b.move_time, move, 1e-12);
  const double settle = p.description().settle_time;
  EXPECT_NEAR(b.cycle_time, 2 * (move + settle + dwell), 1e-12);
  EXPECT_NEAR(b.on_source_fraction, 2 * dwell / (2 * (move + settle + dwell)), 1e-12);
  EXPECT_NEAR(b.total_time, 10 * 2 * (move + settle + dwell), 1e-9);  // ten cycles, by hand
  // The two positions are the receiver's pose rotated by ±T about the focus.
  const auto& s = p.subreflector();
  const auto pose0 = s.forward(subreflector::readings_at(s, p.receiver("KQW"), deg_to_rad(45.0))).pose;
  subreflector::ActuatorVector plus(5);
  for (int k = 0; k < 5; ++k) plus[k] = b.plus[static_cast<std::size_t>(p.subreflector_axis(k))];
  const auto pose_plus = s.forward(plus).pose;
  EXPECT_NEAR(pose_plus.theta_x - pose0.theta_x, T, 1e-12);
  EXPECT_NEAR(pose_plus.theta_y, pose0.theta_y, 1e-12);
  // F stays where it was: F = p + R·(F_mirror) with F_mirror = R0ᵀ(F − p0).
  const Eigen::Vector3d F(0, 0, s.description().focus_distance);
  const Eigen::Vector3d f_mirror =
      rotation_xyz(pose0.theta_x, pose0.theta_y, 0).transpose() * (F - pose0.position());
  const Eigen::Vector3d rotated =
      pose_plus.position() + rotation_xyz(pose_plus.theta_x, pose_plus.theta_y, 0) * f_mirror;
  EXPECT_LT((rotated - F).norm(), 1e-10);
  EXPECT_TRUE(b.sustainable);
  EXPECT_EQ(b.z_checks.size(), 3u);
  for (const auto& r : b.z_checks) EXPECT_EQ(r.duty, drives::DutyType::kS5);
}

TEST(BeamSwitch, WeakMotorsGetTheFastestCycleTheyCanSustain) {
  // The same positioner with Z motors of half the continuous torque (still above the running torque): the
  // cycle without dwell fails on rms torque or temperature, and resting longer fixes it.
  drives::DriveSet set = medicina().drives();
  for (auto& a : set.actuators)
    if (a.actuator.name[0] == 'Z' && a.actuator.name != "ZP") a.actuator.motor.continuous_torque *= 0.5;
  const operations::Positioner weak(config::parse_positioner(presets::medicina_positioner_toml(), "preset"),
                                    presets::medicina_subreflector(), presets::medicina_receivers(), set);
  const double T = deg_to_rad(1.0);
  const operations::BeamSwitchPlan b = operations::plan_beam_switch(weak, "KQW", deg_to_rad(45.0), T, 0.0, 1);
  ASSERT_FALSE(b.sustainable);
  ASSERT_TRUE(b.min_dwell.has_value());
  ASSERT_TRUE(b.fastest_cycle.has_value());
  EXPECT_FALSE(b.limiting.empty());
  EXPECT_GT(*b.min_dwell, 0.0);
  EXPECT_NEAR(*b.fastest_cycle, 2 * (b.move_time + b.settle_time + *b.min_dwell), 1e-9);
  // At that dwell it passes; a little less and it does not.
  EXPECT_TRUE(
      operations::plan_beam_switch(weak, "KQW", deg_to_rad(45.0), T, *b.min_dwell + 1e-3, 1).sustainable);
  EXPECT_FALSE(
      operations::plan_beam_switch(weak, "KQW", deg_to_rad(45.0), T, *b.min_dwell * 0.98, 1).sustainable);
  // When resting cannot help (too little peak torque), there is no fastest cycle.
  for (auto& a : set.actuators)
    if (a.actuator.name[0] == 'Z' && a.actuator.name != "ZP") {
      a.actuator.motor.peak_torque = 0.05;
      a.actuator.motor.continuous_torque = 0.04;
    }
  const operations::Positioner feeble(config::parse_positioner(presets::medicina_positioner_toml(), "preset"),
                                      presets::medicina_subreflector(), presets::medicina_receivers(), set);
  const auto f = operations::plan_beam_switch(feeble, "KQW", deg_to_rad(45.0), T, 1.0, 1);
  EXPECT_FALSE(f.sustainable);
  EXPECT_FALSE(f.fastest_cycle.has_value());
}

TEST(BeamSwitch, RefusesThrowsOutsideTheLimits) {
  const auto& p = medicina();
  // θx is limited to ±5°: KQW at 45° is near 0, so a 6° throw leaves the virtual-axis limit.
  EXPECT_THROW((void)operations::plan_beam_switch(p, "KQW", deg_to_rad(45.0), deg_to_rad(6.0), 1.0, 1),
               LimitError);
  EXPECT_THROW((void)operations::plan_beam_switch(p, "KQW", deg_to_rad(45.0), 0.0, 1.0, 1), InputError);
  EXPECT_THROW((void)operations::plan_beam_switch(p, "KQW", deg_to_rad(45.0), 0.001, -1.0, 1), InputError);
  EXPECT_THROW((void)operations::plan_beam_switch(p, "KQW", deg_to_rad(45.0), 0.001, 1.0, 0), InputError);
  EXPECT_THROW((void)operations::plan_beam_switch(p, "XXP", deg_to_rad(45.0), 0.001, 1.0, 1), InputError);
  EXPECT_THROW((void)operations::plan_beam_switch(p, "KQW", deg_to_rad(45.0), 0.001, 1.0, 1, 'z'),
               InputError);
  // About y is planned too.
  EXPECT_GT(operations::plan_beam_switch(p, "KQW", deg_to_rad(45.0), deg_to_rad(0.1), 1.0, 1, 'y').move_time,
            0.0);
}

// ---- Tracking
// ----------------------------------------------------------------------------------------------

TEST(TrackPlan, SpeedsAreTheDerivativeOfThePositionsAndTheAxesKeepUp) {
  const auto& p = medicina();
  const double rate = deg_to_rad(0.5);
  const operations::TrackPlan t =
      operations::plan_track(p, "KQW", deg_to_rad(10.0), deg_to_rad(80.0), rate, 1.0);
  EXPECT_NEAR(t.duration, 140.0, 1e-9);
  ASSERT_EQ(t.samples.size(), 141u);
  for (std::size_t i = 1; i + 1 < t.samples.size(); ++i)
    for (std::size_t k = 0; k < 5; ++k) {
      // Central differences over ±1 s: their error, f'''·h²/6, is below 1e-8 m/s here.
      const double fd = (t.samples[i + 1].position[k] - t.samples[i - 1].position[k]) /
                        (t.samples[i + 1].time - t.samples[i - 1].time);
      ASSERT_NEAR(t.samples[i].speed[k], fd, 1e-8) << t.axes[k] << " at " << t.samples[i].time;
    }
  EXPECT_TRUE(t.within_tolerance);
  for (const auto& l : t.lag) EXPECT_LT(l.max_lag, p.description().position_tolerance);
  // AX creeps: below its 0.01 mm/s minimum, flagged.
  bool flagged = false;
  for (const auto& f : t.flags) flagged |= f.rfind("AX moves slower", 0) == 0;
  EXPECT_TRUE(flagged);
}

TEST(TrackPlan, TooFastARateIsFlaggedAndLags) {
  const auto& p = medicina();
  const operations::TrackPlan t =
      operations::plan_track(p, "KQW", deg_to_rad(80.0), deg_to_rad(10.0), deg_to_rad(120.0), 0.05);
  EXPECT_FALSE(t.within_tolerance);
  bool above = false;
  for (const auto& f : t.flags) above |= f.find("above its maximum") != std::string::npos;
  EXPECT_TRUE(above);
  EXPECT_THROW((void)operations::plan_track(p, "KQW", 0.2, 0.3, 0.0), InputError);
  EXPECT_THROW((void)operations::plan_track(p, "KQW", 0.2, deg_to_rad(95.0), 0.01), LimitError);
  EXPECT_THROW((void)operations::plan_track(p, "LLP", 0.2, 0.3, 0.01), InputError);
}
