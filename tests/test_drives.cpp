// Drive sizing and verification (report IRA 260/98 vol. 4 ch. 2; spec drives.md): each check against a hand
// computation, the invariants of the models, the friction fit, selection, and bad input.

#include <gtest/gtest.h>

// GCC 12 reports a false -Wrestrict inside std::string for the table of CSV texts below (GCC bug 105329).
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wrestrict"
#endif

#include <algorithm>
#include <cmath>
#include <random>

#include "dishmotion/config/drives_config.hpp"
#include "dishmotion/core/units.hpp"
#include "dishmotion/drives/checks.hpp"
#include "dishmotion/drives/profile.hpp"
#include "dishmotion/drives/selection.hpp"
#include "dishmotion/drives/thermal.hpp"
#include "dishmotion/presets.hpp"

using namespace dishmotion;
using namespace dishmotion::drives;

namespace {

constexpr double kPi = 3.141592653589793;

// A simple actuator for hand computations: lead 5 mm, ratio 20 → k = p/(2π·i) = 3.978874e-5 m/rad.
Actuator hand_actuator() {
  Actuator a;
  a.name = "hand";
  a.motor.name = "M";
  a.motor.torque_constant = a.motor.back_emf_constant = 0.5;
  a.motor.resistance = 2.0;
  a.motor.inductance = 5e-3;
  a.motor.rotor_inertia = 1e-4;
  a.motor.continuous_torque = 2.0;
  a.motor.peak_torque = 6.0;
  a.motor.continuous_current = 4.0;
  a.motor.peak_current = 12.0;
  a.motor.max_speed = 600.0;
  a.motor.rated_temperature_rise = 100.0;
  a.motor.thermal_time_constant = 1200.0;
  a.motor.max_winding_temperature = 393.15;
  a.reducer = {ReducerKind::kWormGear, 20.0, 0.5, -0.2, 1e-4, true};
  a.screw = {0.005, 0.9, 2e-4};
  a.load.mass = 500.0;
  a.load.external_force = 1000.0;  // gravity off: gravity_sin = gravity_cos = 0
  a.drive = {10.0, 300.0};
  a.limits = {0.005, 0.01};
  a.friction = {0.05, 0.0, 0.0, 293.15};
  a.friction_model.viscosity_exponent = 1.0;
  a.encoder_counts = 4096;
  return a;
}
MotionCycle hand_cycle() { return MotionCycle{DutyType::kS5, 0.010, 0.014, 0.05, 2.0}; }

const Check& check(const ActuatorReport& r, std::string_view name) {
  for (const Check& c : r.checks)
    if (c.name == name) return c;
  throw std::runtime_error("no check " + std::string(name));
}

}  // namespace

TEST(Drives, TheTenChecksAgainstHandComputations) {
  const Actuator a = hand_actuator();
  const ActuatorReport r = verify(a, hand_cycle(), 293.15);
  ASSERT_EQ(r.checks.size(), 10u);
  const double k = 0.005 / (2 * kPi * 20);  // 3.978874e-5 m/rad
  // 1. T_L = F·p/(2π·η_s·i·η_g) = 1000·0.005/(2π·0.9·20·0.5) = 0.0884194 N·m.
  EXPECT_NEAR(check(r, "load_torque").value, 0.0884194, 1e-6);
  EXPECT_DOUBLE_EQ(check(r, "load_torque").limit, 2.0);
  // Assisting through a self-locking gear: −F·k·η_s·η_rev = −1000·3.978874e-5·0.9·(−0.2) = +0.00716197 N·m.
  EXPECT_NEAR(r.load_torque_assisting, 0.00716197, 1e-8);
  // 2. J = 1e-4 + 1e-4 + 2e-4/20² + 500·k² = 2.0129157e-4 kg·m²; ω̇ = 0.05/k = 1256.637 rad/s²;
  //    T_acc = 0.252952 N·m.
  EXPECT_NEAR(check(r, "acceleration_torque").value, 0.252952, 1e-5);
  // 3. Friction c0 only: 0.05 N·m at any speed.
  EXPECT_NEAR(check(r, "viscous_friction_torque").value, 0.05, 1e-12);
  // 4. Peak: accelerating against the load: 0.252952 + 0.05 + 0.0884194 = 0.391371 N·m.
  EXPECT_NEAR(check(r, "peak_torque").value, 0.391371, 1e-5);
  // 5. Triangular? v²/a = 0.00392 m < 0.010 m: trapezoidal; ω = 0.014/k = 351.858 rad/s.
  EXPECT_NEAR(check(r, "motor_speed").value, 351.858, 1e-3);
  // 6. Reflected inertia / rotor: (1e-4 + 5e-7 + 7.9158e-7)/1e-4 = 1.012916.
  EXPECT_NEAR(check(r, "inertia_ratio").value, 1.012916, 1e-5);
  // 7. S5 rms by hand: t_a = 0.28 s, t_r = (0.010 − 0.014·0.28)/0.014 = 0.434286 s, move 0.994286 s,
  //    cycle 2·(0.994286 + 2) = 5.988571 s. Out: acc 0.391371, run 0.138419, dec −0.114533;
  //    back: acc 0.310114, run 0.057162, dec −0.195790; rest 0 (self-locking).
  //    Σ T²t = 0.28·(0.391371² + 0.114533² + 0.310114² + 0.195790²) + 0.434286·(0.138419² + 0.057162²)
  //          = 0.28·0.300794 + 0.434286·0.022427 = 0.084222 + 0.009740 = 0.093962;
  //    rms = √(0.093962/5.988571) = 0.125260 N·m.
  EXPECT_NEAR(r.rms_torque, 0.125260, 2e-5);
  // 8. Peak current 0.391371/0.5 = 0.782742 A, limit min(10, 12) = 10 A.
  EXPECT_NEAR(check(r, "peak_current").value, 0.782742, 1e-5);
  EXPECT_DOUBLE_EQ(check(r, "peak_current").limit, 10.0);
  // 9. Braking: T_b = min(0.5·10, 6) = 5 N·m, plus friction 0.05, plus the assisting load 0.007162:
  //    d = v·t_r + k·J·ω²/(2·T) = 0.014·0.01 + 3.978874e-5·2.0129157e-4·351.858²/(2·5.057162)
  //      = 0.00014 + 9.80e-8 m. Voltage 0.5·351.858 + 2·0.782742 = 177.49 V.
  EXPECT_NEAR(check(r, "braking_distance").value,
              0.00014 + k * 2.0129157e-4 * 351.858 * 351.858 / (2 * 5.057162), 1e-9);
  EXPECT_NEAR(r.supply_voltage, 177.495, 1e-2);
  // 10. Temperature: 20 °C + 100·(0.125260/2)² = 293.15 + 0.392252 K.
  EXPECT_NEAR(check(r, "max_temperature").value, 293.15 + 0.392252, 1e-3);
  EXPECT_TRUE(r.pass);
  // Resolution: p/(i·counts) = 0.005/(20·4096) = 61.035 nm.
  EXPECT_NEAR(r.linear_resolution, 6.1035e-8, 1e-12);
}

TEST(Drives, RmsOfAConstantTorqueIsThatTorque) {
  // S1, no load, no acceleration effect on the running torque: rms = the running friction torque.
  Actuator a = hand_actuator();
  a.load.external_force = 0;
  a.friction = {0.3, 0.0, 0.0, 293.15};
  const ActuatorReport r = verify(a, MotionCycle{DutyType::kS1, 1.0, 0.014, 0.05, 0.0}, 293.15);
  EXPECT_DOUBLE_EQ(r.rms_torque, 0.3);
}

TEST(Drives, AnS2MoveRunsCoolerThanTheSameTorqueHeld) {
  Actuator a = hand_actuator();
  a.friction = {1.5, 0.0, 0.0, 293.15};
  const MotionCycle move{DutyType::kS2, 0.3, 0.014, 0.05, 0.0};
  MotionCycle held = move;
  held.duty = DutyType::kS1;
  const ActuatorReport s2 = verify(a, move, 293.15), s1 = verify(a, held, 293.15);
  EXPECT_LT(s2.max_temperature, s1.max_temperature);
  // And its rms limit is the torque that reaches the rated rise in one move: T_cont/√(1 − e^(−t/τ)).
  EXPECT_NEAR(check(s2, "rms_torque").limit,
              std::min(6.0, 2.0 / std::sqrt(1 - std::exp(-s2.move_time / 1200.0))), 1e-12);
}

TEST(Drives, ColderOilNeverLowersTheFriction) {
  const FrictionTemperatureModel m;
  const ViscousFriction f{0.05, 2e-4, 3e-7, 293.15};
  double previous = 0;
  for (double t = 323.15; t >= 243.15; t -= 2.5) {
    const double tv = at_temperature(f, m, t).torque(300.0);
    EXPECT_GE(tv, previous) << t;
    previous = tv;
  }
  // The report's oil: 200 mm²/s at 40 °C and 2200 mm²/s at 0 °C are reproduced by the ASTM D341 law.
  EXPECT_NEAR(m.viscosity.viscosity(313.15) * 1e6, 200.0, 1e-9);
  EXPECT_NEAR(m.viscosity.viscosity(273.15) * 1e6, 2200.0, 1e-7);
  FrictionTemperatureModel flat = m;
  flat.viscosity_exponent = 0.0;  // the assumption switched off: no change
  EXPECT_DOUBLE_EQ(at_temperature(f, flat, 253.15).torque(300.0), f.torque(300.0));
  EXPECT_THROW(ViscosityLaw(313.15, 200e-6, 273.15, 100e-6), InputError);  // thinner when colder
}

TEST(Drives, TwiceTheContinuousTorqueFromColdLastsTauLnFourThirds) {
  const double tau = 1800.0;
  const double t = overload_time(2.0, tau);
  EXPECT_NEAR(t, tau * std::log(4.0 / 3.0), 1e-9);
  EXPECT_NEAR(t / tau, 0.2877, 1e-4);
  // At that time the rise from cold at 2× reaches the rated rise.
  EXPECT_NEAR(rise_after(steady_rise(2.0, 1.0, 105.0), t, tau), 105.0, 1e-9);
  EXPECT_TRUE(std::isinf(overload_time(1.0, tau)));
}

TEST(Drives, FrictionFitRecoversKnownCoefficientsFromNoisyData) {
  const double kt = 0.35, c0 = 0.05, c1 = 7e-4, c2 = 1.8e-6;  // N·m, N·m·s/rad, N·m·s²/rad²
  std::mt19937_64 rng(4);
  std::normal_distribution<double> noise(0.0, 0.002);  // A
  std::vector<FrictionSample> s;
  for (int k = 0; k < 400; ++k) {
    const double w = 5.0 + 395.0 * k / 399.0;
    s.push_back({k % 2 ? w : -w, (c0 + c1 * w + c2 * w * w) / kt + noise(rng)});
  }
  const FrictionFit fit = fit_friction(s, kt, 293.15);
  EXPECT_NEAR(fit.friction.c0, c0, 1e-3);
  EXPECT_NEAR(fit.friction.c1, c1, 2e-5);
  EXPECT_NEAR(fit.friction.c2, c2, 5e-8);
  EXPECT_NEAR(fit.rms_residual, 0.002 * kt, 0.0002);
  EXPECT_GT(fit.r_squared, 0.999);
  EXPECT_THROW((void)fit_friction({{1, 1}, {1, 2}, {-1, 3}}, kt, 293.15), InputError);  // one distinct speed
  EXPECT_THROW((void)fit_friction({{1, 1}, {2, 2}}, kt, 293.15), InputError);
  EXPECT_THROW((void)fit_friction({{1, 1}, {2, std::nan("")}, {3, 3}}, kt, 293.15), InputError);
}

TEST(Drives, FrictionCsv) {
  const auto s = parse_friction_csv("speed_rpm,current_a\n# comment\n1000, 1.2\n2000;1.5\n", "f.csv");
  ASSERT_EQ(s.size(), 2u);
  EXPECT_NEAR(s[0].speed, 1000 * 2 * kPi / 60, 1e-12);
  try {
    (void)parse_friction_csv("1000,1.2\n2000,abc\n", "f.csv");
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_EQ(e.line(), 2);
  }
}

TEST(Drives, FrictionCsvRefusesRowsThatAreNotMeasurements) {
  // The audit: nan/inf rows were dropped silently (taken as headers), and a current of 1e308 gave R² = -nan
  // with exit 0. Each is refused at its line.
  struct Case {
    std::string text, says;
    int line;
  };
  const std::vector<Case> cases = {
      {"speed_rpm,current_a\n1000,1.2\nnan,1.3\n", "must be finite", 3},
      {"nan,1.3\n1000,1.2\n", "must be finite", 1},
      {"inf 1\n", "must be finite", 1},
      {"1000,1.2\n2000,1e308\n", "outside the physical range", 2},
      {"1000,1.2\n-1e9,1\n", "outside the physical range", 2},
      {"speed_rpm,current_a\nrpm,amps\n", "must be numbers", 2},
      {"speed_rpm,current_a\n", "no samples", 1},
      {"1000,\xE9\n", "not UTF-8 text", 1},
  };
  for (const Case& c : cases) {
    try {
      (void)parse_friction_csv(c.text, "f.csv");
      ADD_FAILURE() << "accepted: " << c.text;
    } catch (const ConfigError& e) {
      EXPECT_EQ(e.line(), c.line) << e.what();
      EXPECT_NE(std::string(e.what()).find(c.says), std::string::npos) << e.what();
    }
  }
}

TEST(Drives, OverhaulingLoadWithAndWithoutSelfLocking) {
  Actuator locked = hand_actuator();
  locked.load.external_force = 20000.0;
  Actuator free = locked;
  free.reducer.reverse_efficiency = 0.4;
  free.reducer.self_locking = false;
  const MotionCycle c = hand_cycle();
  const ActuatorReport rl = verify(locked, c, 293.15), rf = verify(free, c, 293.15);
  EXPECT_GE(rl.load_torque_assisting, 0.0)
      << "the motor must drive the load down through a self-locking gear";
  EXPECT_LT(rf.load_torque_assisting, 0.0) << "the load drives the motor";
  // The overhauling load lengthens the braking; the self-locking gear helps it.
  EXPECT_GT(rf.braking_distance, rl.braking_distance);
  // At rest the free gear needs holding torque, the self-locking one none.
  const auto rest = [](const ActuatorReport& r) {
    for (const Segment& s : r.segments)
      if (s.name == "rest") return s.torque;
    return -1.0;
  };
  EXPECT_EQ(rest(rl), 0.0);
  EXPECT_GT(rest(rf), 0.0);
  // Strong enough, it cannot be stopped from the pre-limit at all.
  Actuator runaway = free;
  runaway.load.external_force = 1e6;
  EXPECT_TRUE(std::isinf(verify(runaway, c, 293.15).braking_distance));
  EXPECT_FALSE(verify(runaway, c, 293.15).pass);
}

TEST(Drives, SelectionPicksTheSmallestMotorThatPasses) {
  const auto catalog = presets::motor_catalog();
  const Actuator a = hand_actuator();
  const Selection s = select_motors(a, hand_cycle(), 293.15, catalog);
  ASSERT_FALSE(s.passing.empty());
  EXPECT_EQ(s.passing.size() + s.failing.size(), catalog.size());
  const double smallest = s.passing.front().continuous_torque;
  for (std::size_t k = 0; k < catalog.size(); ++k) {
    const bool pass = verify_with_motor(a, catalog[k], hand_cycle(), 293.15).pass;
    if (catalog[k].continuous_torque < smallest) {
      EXPECT_FALSE(pass) << catalog[k].name;
    }
  }
  for (const Rejection& r : s.failing) EXPECT_FALSE(r.failed_check.empty());
  // The report's iteration ends on a passing motor, no smaller than the smallest passing one.
  const auto steps = iterate_motor_choice(a, hand_cycle(), 293.15, catalog);
  ASSERT_FALSE(steps.empty());
  EXPECT_TRUE(steps.back().pass);
  EXPECT_GE(catalog[static_cast<std::size_t>(steps.back().motor)].continuous_torque, smallest);
}

TEST(Drives, CatalogueConstantsAreConsistent) {
  const auto catalog = presets::motor_catalog();
  EXPECT_GE(catalog.size(), 20u);
  for (const Motor& m : catalog) {
    EXPECT_NEAR(m.torque_constant, m.back_emf_constant, 1e-12) << m.name;  // the K_t = K_e convention
    EXPECT_NEAR(m.torque_constant * m.continuous_current, m.continuous_torque, 0.01 * m.continuous_torque)
        << m.name;
    EXPECT_NEAR(m.torque_constant * m.peak_current, m.peak_torque, 0.01 * m.peak_torque) << m.name;
  }
}

TEST(Drives, MedicinaPresetPassesOnAMildDayAndNotOnAWinterOne) {
  const drives::DriveSet set = presets::medicina_drives();
  ASSERT_EQ(set.actuators.size(), 7u);
  int cold_failures = 0;
  for (const auto& da : set.actuators) {
    EXPECT_TRUE(verify(da.actuator, da.cycle, 293.15).pass) << da.actuator.name;
    const ActuatorReport cold = verify(da.actuator, da.cycle, 263.15);
    cold_failures += !cold.pass;
    EXPECT_GE(check(cold, "viscous_friction_torque").value,
              check(verify(da.actuator, da.cycle, 293.15), "viscous_friction_torque").value);
  }
  EXPECT_GT(cold_failures, 0) << "the report's lesson: viscous friction on a cold day";
  EXPECT_EQ(set.actuators[0].cycle.duty, DutyType::kS5);
  EXPECT_EQ(set.actuators[4].cycle.duty, DutyType::kS2);  // Y: focus change
}

TEST(Drives, ProfileAgreesWithTheChecks) {
  const Actuator a = hand_actuator();
  const CycleProfile p = cycle_profile(a, hand_cycle(), 293.15, 0.001, 3600);
  double peak = 0;
  for (const auto& s : p.cycle) peak = std::max(peak, std::abs(s.torque));
  EXPECT_NEAR(peak, check(verify(a, hand_cycle(), 293.15), "peak_torque").value, 1e-3);
  EXPECT_NEAR(p.cycle.back().position, 0.0, 1e-12);  // S5: out and back
  EXPECT_NEAR(p.thermal.front().temperature, 293.15, 1e-12);
  EXPECT_GT(p.thermal.back().temperature, p.thermal.front().temperature);
}

TEST(Drives, BadInputIsAnError) {
  Actuator a = hand_actuator();
  a.motor.rotor_inertia = -1e-4;
  EXPECT_THROW((void)verify(a, hand_cycle(), 293.15), InputError);
  a = hand_actuator();
  a.screw.efficiency = 1.2;
  EXPECT_THROW((void)verify(a, hand_cycle(), 293.15), InputError);
  a = hand_actuator();
  a.load.mass = std::nan("");
  EXPECT_THROW((void)verify(a, hand_cycle(), 293.15), InputError);
  a = hand_actuator();
  a.reducer.self_locking = false;  // but the reverse efficiency says it is
  EXPECT_THROW((void)verify(a, hand_cycle(), 293.15), InputError);
  EXPECT_THROW((void)verify(hand_actuator(), MotionCycle{DutyType::kS5, -1, 1, 1, 0}, 293.15), InputError);
}

TEST(Drives, BadConfigurationGivesTheLine) {
  const std::string preset(presets::medicina_drives_toml());
  auto error_of = [](const std::string& text) {
    try {
      (void)config::parse_drives(text, "d.toml");
    } catch (const ConfigError& e) {
      return std::make_pair(e.line(), std::string(e.what()));
    }
    return std::make_pair(-1, std::string());
  };
  auto replaced = [&](const std::string& from, const std::string& to) {
    std::string t = preset;
    t.replace(t.find(from), from.size(), to);
    return t;
  };
  // The line each error must name: that of the first occurrence of the text in the preset (or, for a missing
  // key, of its table's header), counted here from the text itself.
  auto line_of = [&](const std::string& needle) {
    const auto at = preset.find(needle);
    return static_cast<int>(std::count(preset.begin(), preset.begin() + static_cast<long>(at), '\n')) + 1;
  };
  auto [line, msg] = error_of(replaced("rotor_inertia_kg_cm2 = 2.6", "rotor_inertia_kg_cm2 = -2.6"));
  EXPECT_EQ(line, line_of("rotor_inertia_kg_cm2 = 2.6"));
  EXPECT_NE(msg.find("'actuator[1].motor.rotor_inertia_kg_cm2' = -2.6: outside the physical range"),
            std::string::npos)
      << msg;
  std::tie(line, msg) = error_of(replaced("efficiency = 0.45", "efficiency = 1.45"));
  EXPECT_NE(msg.find("efficiency' = 1.45: outside the physical range (0, 1]"), std::string::npos) << msg;
  EXPECT_EQ(line, line_of("efficiency = 0.45"));
  std::tie(line, msg) = error_of(replaced("mass_kg = 250", "mass_kg = nan"));
  EXPECT_NE(msg.find("not a finite number"), std::string::npos) << msg;
  EXPECT_EQ(line, line_of("mass_kg = 250"));
  std::tie(line, msg) = error_of(replaced("lead_mm = 5\n", ""));
  EXPECT_NE(msg.find("missing key 'actuator[1].screw.lead_mm'"), std::string::npos) << msg;
  EXPECT_EQ(line, line_of("[actuator.screw]"));
  std::tie(line, msg) = error_of(replaced("dwell_s = 2", "dwell_min = 2"));
  EXPECT_NE(msg.find("did you mean 'dwell_s'"), std::string::npos) << msg;
  EXPECT_EQ(line, line_of("dwell_s = 2"));
}
