// The drive simulation (drives/simulation.hpp): torques by hand on a trapezoid, the load's direction, and the
// pre-limit stop against the checks' braking distance.

#include <gtest/gtest.h>

#include <cmath>

#include "dishmotion/core/error.hpp"
#include "dishmotion/drives/checks.hpp"
#include "dishmotion/drives/simulation.hpp"
#include "dishmotion/presets.hpp"
#include "test_support.hpp"

using namespace dishmotion;
using units::deg_to_rad;
using units::mm_to_m;

namespace {

const operations::Positioner& medicina() { return test::medicina_positioner(); }
const drives::Actuator& drive(const std::string& name) { return test::medicina_drive(name); }

}  // namespace

// ---- Drive simulation
// ---------------------------------------------------------------------------------------

TEST(DriveSimulation, TorquesByHandOnATrapezoid) {
  const drives::Actuator& z1 = drive("Z1");
  const double ambient = 293.15, el = deg_to_rad(90.0);
  const motion::ScalarProfile prof(0.040, motion::Limits{0.014, 0.05});
  // Z1's load at 90°: f = m·g·(−1) < 0, so a negative move is the one the load resists.
  const double f = drives::load_force(z1.load, el);
  ASSERT_LT(f, 0.0);
  const drives::Simulation sim = drives::simulate(z1, prof, 0.0, -1, el, ambient, 0.001, 0.5);
  const double k = drives::transmission(z1);
  const double w = 0.014 / k;
  const drives::ViscousFriction fr = drives::at_temperature(z1.friction, z1.friction_model, ambient);
  const double eta_f = z1.screw.efficiency * z1.reducer.efficiency;
  const double run = -(fr.torque(w) + std::abs(f) * k / eta_f);  // motor drives in the negative direction
  const drives::MotionCycle cycle{drives::DutyType::kS5, 0.040, 0.014, 0.05, 0.5};
  const drives::ActuatorReport rep = drives::verify(z1, cycle, ambient);
  const double j = z1.motor.rotor_inertia + rep.reflected_inertia;
  bool saw_run = false, saw_accel = false;
  for (const auto& s : sim.samples) {
    if (std::abs(s.velocity + 0.014) < 1e-12 && s.acceleration == 0.0) {
      EXPECT_NEAR(s.torque, run, 1e-9);
      EXPECT_NEAR(s.current, run / z1.motor.torque_constant, 1e-9);  // the hand torque's current
      saw_run = true;
    }
    if (s.time > 0.01 && s.time < 0.27 && s.acceleration < 0) {
      EXPECT_NEAR(s.torque, j * s.acceleration / k - fr.torque(s.motor_speed) - std::abs(f) * k / eta_f,
                  1e-9);
      saw_accel = true;
    }
  }
  EXPECT_TRUE(saw_run);
  EXPECT_TRUE(saw_accel);
  // The run torque is the checks' "run against the load" (same model, two codes).
  for (const auto& seg : rep.segments)
    if (seg.name == std::string_view("run against the load")) {
      EXPECT_NEAR(std::abs(run), std::abs(seg.torque), 1e-9);
    }
  EXPECT_NEAR(sim.samples.back().position, -0.040, 1e-15);
  EXPECT_EQ(sim.samples.back().velocity, 0.0);
  // Self-locking at rest: no holding torque.
  EXPECT_EQ(sim.samples.back().torque, 0.0);
  EXPECT_TRUE(sim.within_limits);
  // Temperature: never below ambient, never above the steady rise of the peak torque.
  const double bound =
      z1.motor.rated_temperature_rise * std::pow(sim.peak_torque / z1.motor.continuous_torque, 2);
  for (const auto& s : sim.samples) {
    ASSERT_GE(s.temperature, ambient - 1e-12);
    ASSERT_LE(s.temperature, ambient + bound);
  }
  EXPECT_GT(sim.max_temperature, ambient);
  EXPECT_LE(sim.rms_torque, sim.peak_torque);
}

TEST(DriveSimulation, TheLoadHelpsOneWayAndResistsTheOther) {
  const drives::Actuator& z1 = drive("Z1");
  const motion::ScalarProfile prof(0.020, motion::Limits{0.014, 0.05});
  const double el = deg_to_rad(60.0);
  const auto against = drives::simulate(z1, prof, 0.0, -1, el, 293.15, 0.002);
  const auto with = drives::simulate(z1, prof, 0.0, +1, el, 293.15, 0.002);
  // The worm gear is self-locking: even with the load the motor drives, but less.
  EXPECT_GT(against.rms_torque, with.rms_torque);
  EXPECT_GT(against.peak_current, with.peak_current);
  EXPECT_THROW((void)drives::simulate(z1, prof, 0.0, 0, el, 293.15, 0.002), InputError);
  EXPECT_THROW((void)drives::simulate(z1, prof, 0.0, 1, el, 293.15, 0.0), InputError);
}

TEST(PreLimitStop, EveryAxisStopsBeforeItsFinalLimitAndAgreesWithTheChecks) {
  for (const operations::Axis& ax : medicina().axes()) {
    const drives::Actuator& a = medicina().drive_of(ax).actuator;
    const double v = ax.limits.velocity;
    const drives::PreLimitStop stop = drives::prelimit_stop(a, v, 293.15);
    EXPECT_TRUE(stop.stops_before_final_limit) << ax.name;
    EXPECT_LT(stop.distance, stop.gap) << ax.name;
    EXPECT_NEAR(stop.reaction_distance, v * a.limits.reaction_time, 1e-15);
    // The checks integrate the same braking by Simpson's rule: the two agree to 0.1 %.
    const drives::MotionCycle c{drives::DutyType::kS5, 0.01, v, ax.limits.acceleration, 1.0};
    const drives::ActuatorReport rep = drives::verify(a, c, 293.15);
    EXPECT_NEAR(stop.distance, rep.braking_distance, 1e-3 * rep.braking_distance) << ax.name;
    // The speed falls monotonically to zero, the position rises to the stop distance.
    for (std::size_t i = 1; i < stop.samples.size(); ++i) {
      ASSERT_LE(stop.samples[i].velocity, stop.samples[i - 1].velocity + 1e-15);
      ASSERT_GE(stop.samples[i].position, stop.samples[i - 1].position);
    }
    EXPECT_EQ(stop.samples.back().velocity, 0.0);
    EXPECT_NEAR(stop.samples.back().position, stop.distance, 1e-15);
  }
}

TEST(PreLimitStop, ATooSmallGapOrAWeakBrakeIsReported) {
  drives::Actuator a = drive("Y");
  const double v = 0.014;
  a.limits.gap = 1e-4;  // 0.1 mm
  const drives::PreLimitStop stop = drives::prelimit_stop(a, v, 293.15);
  EXPECT_FALSE(stop.stops_before_final_limit);
  EXPECT_GT(stop.distance, a.limits.gap);
  // Low-temperature oil brakes harder (more friction): a shorter stop.
  EXPECT_LT(drives::prelimit_stop(drive("Y"), v, 263.15).distance,
            drives::prelimit_stop(drive("Y"), v, 313.15).distance);
  EXPECT_THROW((void)drives::prelimit_stop(a, 0.0, 293.15), InputError);
}

// ---- Positioner configuration
