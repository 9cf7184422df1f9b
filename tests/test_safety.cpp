// The safety rules on set points (operations/safety.hpp) against the rules as spec service.md §4 and
// docs/service.md state them, written here on their own: a million random steps on the Medicina positioner,
// drawn near the strokes, the two interlock heights and the stillness threshold (where a rule changes its
// answer), from safe and from unsafe states, with NaN; and the actual positions' watch with its tolerance.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>

#include "dishmotion/operations/safety.hpp"
#include "dishmotion/presets.hpp"

using namespace dishmotion;
using namespace dishmotion::operations;

namespace {

enum class Says { kSafe, kStroke, kInterlock };

// The rules in words: (1) every axis within its stroke, or, beyond it, no farther beyond than it was; (2) not
// in the zone (ZP below its retracted height with AY below its clearance), or, already in it, neither ZP nor
// AY lower; (3) while the receivers are down at either end, the mirror's axes and YP hold (within 1 nm).
Says reference(const Positioner& p, const std::vector<double>& from, const std::vector<double>& to) {
  const FocusChangeRules& fc = p.description().focus_change;
  for (std::size_t i = 0; i < to.size(); ++i) {
    const double lo = p.axes()[i].stroke.lower, hi = p.axes()[i].stroke.upper;
    if (std::isnan(to[i])) return Says::kStroke;
    if (to[i] > hi && !(from[i] >= to[i])) return Says::kStroke;
    if (to[i] < lo && !(from[i] <= to[i])) return Says::kStroke;
  }
  const auto zp = static_cast<std::size_t>(p.find_axis("ZP")), ay = static_cast<std::size_t>(p.find_axis("AY"));
  const bool in_to = to[zp] < fc.zp_retracted && to[ay] < fc.ay_clear;
  const bool in_from = from[zp] < fc.zp_retracted && from[ay] < fc.ay_clear;
  if (in_to && !(in_from && to[zp] >= from[zp] && to[ay] >= from[ay])) return Says::kInterlock;
  if (from[zp] < fc.zp_retracted || to[zp] < fc.zp_retracted)
    for (const char* name : {"AX", "AY", "AZ1", "AZ2", "AZ3", "YP"}) {
      const auto i = static_cast<std::size_t>(p.find_axis(name));
      if (std::abs(to[i] - from[i]) > 1e-9) return Says::kInterlock;
    }
  return Says::kSafe;
}

Says verdict(const SafetyVerdict& v) {
  if (v.ok()) return Says::kSafe;
  return v.rule == SafetyRule::kStroke ? Says::kStroke : Says::kInterlock;
}

}  // namespace

TEST(Safety, AMillionStepsAsTheRulesSay) {
  const Positioner p = presets::medicina_positioner();
  const SafetyRules rules(p);
  const FocusChangeRules& fc = p.description().focus_change;
  const std::size_t n = p.axes().size();
  std::mt19937_64 rng(20261217);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  // A value near one of an axis's edges (its stroke ends, the interlock heights, its present value for the
  // stillness threshold), or anywhere over the stroke and a little beyond.
  auto draw = [&](std::size_t i, double near) {
    const Range& r = p.axes()[i].stroke;
    const double pick = u(rng);
    const std::string& name = p.axes()[i].name;
    const double scale = std::pow(10.0, -9 + 7 * u(rng)) * (u(rng) < 0.5 ? -1 : 1);  // 1 nm … 10 mm
    if (pick < 0.15) return r.lower + scale;
    if (pick < 0.30) return r.upper + scale;
    if (pick < 0.45 && name == "ZP") return fc.zp_retracted + scale;
    if (pick < 0.45 && name == "AY") return fc.ay_clear + scale;
    if (pick < 0.65) return near + (u(rng) < 0.3 ? 0.0 : scale);  // still, or just not
    if (pick < 0.66) return std::nan("");
    return r.lower - 0.01 + (r.upper - r.lower + 0.02) * u(rng);
  };
  long counts[3] = {0, 0, 0};
  for (int k = 0; k < 1000000; ++k) {
    std::vector<double> from(n), to(n);
    for (std::size_t i = 0; i < n; ++i) from[i] = draw(i, p.rest_at_secondary()[i]);
    for (std::size_t i = 0; i < n; ++i) to[i] = draw(i, from[i]);
    const Says want = reference(p, from, to);
    const SafetyVerdict got = rules.step(from.data(), to.data());
    ASSERT_EQ(verdict(got), want) << k << ": " << rules.describe(got);
    ++counts[static_cast<int>(want)];
    // A safe `to` as a single set point agrees with the step from itself (nothing moves).
    if (want == Says::kSafe && !rules.set_point(to.data()).ok()) {
      // Only a state the step allows from an unsafe one (the way back): then `from` was unsafe too.
      ASSERT_FALSE(rules.set_point(from.data()).ok()) << k;
    }
  }
  // Each answer drawn often enough to mean something.
  EXPECT_GT(counts[0], 20000);
  EXPECT_GT(counts[1], 50000);
  EXPECT_GT(counts[2], 50000);
}

TEST(Safety, TheActualPositionsAreWatchedAgainstTheZoneLessItsTolerance) {
  const Positioner p = presets::medicina_positioner();
  const SafetyRules rules(p);
  const FocusChangeRules& fc = p.description().focus_change;
  const auto zp = static_cast<std::size_t>(p.find_axis("ZP")), ay = static_cast<std::size_t>(p.find_axis("AY"));
  std::vector<double> x = p.rest_at_secondary();
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-2e-3, 2e-3);
  for (int k = 0; k < 100000; ++k) {
    x[zp] = fc.zp_retracted - fc.interlock_tolerance + u(rng);
    x[ay] = fc.ay_clear - fc.interlock_tolerance + u(rng);
    const bool in = x[zp] < fc.zp_retracted - fc.interlock_tolerance && x[ay] < fc.ay_clear - fc.interlock_tolerance;
    const SafetyVerdict v = rules.actual(x.data());
    ASSERT_EQ(!v.ok(), in) << x[zp] << " " << x[ay];
    if (in) {
      EXPECT_EQ(v.rule, SafetyRule::kInterlockActual);
      EXPECT_NE(rules.describe(v).find("tolerance 0.500 mm"), std::string::npos) << rules.describe(v);
    }
  }
  // On the heights themselves (where the demands may be held) the actual positions are no fault.
  x[zp] = fc.zp_retracted - 0.99 * fc.interlock_tolerance;
  x[ay] = fc.ay_clear - 0.99 * fc.interlock_tolerance;
  EXPECT_TRUE(rules.actual(x.data()).ok());
}

TEST(Safety, ASpeedIsTheLimitAtMostWhenCruisingAndBelowItWhenFollowing) {
  const double lim = 8e-3;  // [m/s]
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(0.0, 2.0);
  for (int k = 0; k < 100000; ++k) {
    const double t = 0.1 + u(rng), d = (u(rng) - 1.0) * lim * t * 1.5;  // up to 1.5× the limit, either way
    const double v = std::abs(d) / t;
    EXPECT_EQ(SafetyRules::cruise(2, d, t, lim).ok(), v <= lim);
    EXPECT_EQ(SafetyRules::follow(2, d, t, lim).ok(), v < lim);
  }
  // On the limit itself: a cruise may, a target moving at it may not be followed.
  EXPECT_TRUE(SafetyRules::cruise(0, lim * 2, 2.0, lim).ok());
  EXPECT_FALSE(SafetyRules::follow(0, lim * 2, 2.0, lim).ok());
  const SafetyVerdict v = SafetyRules::cruise(1, 1.0, 10.0, lim);
  EXPECT_EQ(v.rule, SafetyRule::kSpeed);
  EXPECT_EQ(v.axis, 1);
  EXPECT_DOUBLE_EQ(v.value, 0.1);
  EXPECT_DOUBLE_EQ(v.limit, lim);
  EXPECT_NE(SafetyRules(presets::medicina_positioner()).describe(v).find("AY would move at 100.0000 mm/s, above its limit 8.0000 mm/s"),
            std::string::npos);
  EXPECT_FALSE(SafetyRules::cruise(0, std::nan(""), 1.0, lim).ok());
  EXPECT_FALSE(SafetyRules::follow(0, 1e-3, std::nan(""), lim).ok());
}
