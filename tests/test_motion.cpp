// Motion profiles: seeded random rest-to-rest moves within their limits, exact targets, synchronised axes.

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "dishmotion/core/error.hpp"
#include "dishmotion/motion/profile.hpp"
#include "test_support.hpp"

using namespace dishmotion;
using namespace dishmotion::motion;

namespace {

// Checks a scalar profile by sampling: limits (relative 1e-9), monotone position, continuity, exact end.
void check_profile(const ScalarProfile& p, const Limits& l, int samples) {
  double last = 0.0;
  const double T = p.duration();
  for (int k = 0; k <= samples; ++k) {
    const double t = T * k / samples;
    const State s = p.at(t);
    ASSERT_LE(std::abs(s.velocity), l.velocity * (1 + 1e-9)) << "t " << t;
    ASSERT_LE(std::abs(s.acceleration), l.acceleration * (1 + 1e-9)) << "t " << t;
    ASSERT_GE(s.position, last - 1e-12 * (1 + p.distance()));
    last = s.position;
  }
  const State end = p.at(T);
  ASSERT_EQ(end.position, p.distance());
  ASSERT_EQ(end.velocity, 0.0);
  // Just before the end the profile has arrived, to rounding.
  const State before = p.at(T * (1 - 1e-12));
  ASSERT_NEAR(before.position, p.distance(), 1e-9 * (1 + p.distance()));
  ASSERT_NEAR(before.velocity, 0.0, 1e-6 * l.velocity + 1e-12);
}

}  // namespace

TEST(Profile, TrapezoidAndTriangleByHand) {
  // 0.1 m at 0.014 m/s and 0.05 m/s²: accelerate 0.28 s over 1.96 mm, cruise (0.1 − 0.00392)/0.014 s.
  const ScalarProfile p(0.1, Limits{0.014, 0.05});
  EXPECT_NEAR(p.duration(), 2 * 0.28 + (0.1 - 0.00392) / 0.014, 1e-12);
  EXPECT_NEAR(p.at(0.28).velocity, 0.014, 1e-15);
  // 1 mm is short: triangular, peak √(D·A) = 7.07 mm/s, duration 2·√(D/A) = 0.2828 s.
  const ScalarProfile t(0.001, Limits{0.014, 0.05});
  EXPECT_NEAR(t.peak_velocity(), std::sqrt(0.001 * 0.05), 1e-15);
  EXPECT_NEAR(t.duration(), 2 * std::sqrt(0.001 / 0.05), 1e-12);
}

TEST(Profile, JerkLimitedByHand) {
  // Long move, V·J ≥ A²: accel phase t = V/A + A/J = 0.28 + 0.1 = 0.38 s over V·t/2.
  const Limits l{0.014, 0.05, 0.5};
  const ScalarProfile p(0.1, l);
  EXPECT_NEAR(p.duration(), 2 * 0.38 + (0.1 - 0.014 * 0.38) / 0.014, 1e-12);
  EXPECT_NEAR(p.at(0.1).acceleration, 0.05, 1e-15);  // end of the first jerk segment
  EXPECT_NEAR(p.at(0.38).velocity, 0.014, 1e-15);
  check_profile(p, l, 20000);
  // Jerk is the slope of the acceleration: 0.5 m/s³ in the first segment.
  EXPECT_NEAR((p.at(0.06).acceleration - p.at(0.04).acceleration) / 0.02, 0.5, 1e-9);
}

TEST(Profile, ZeroLengthAndVeryShortMoves) {
  const ScalarProfile z(0.0, Limits{0.014, 0.05, 0.5});
  EXPECT_EQ(z.duration(), 0.0);
  EXPECT_EQ(z.at(1.0).position, 0.0);
  for (double d : {1e-12, 1e-9, 1e-6}) {
    const Limits l{0.014, 0.05, 0.5};
    const ScalarProfile p(d, l);
    EXPECT_GT(p.duration(), 0.0);
    check_profile(p, l, 1000);
    const ScalarProfile q(d, Limits{0.014, 0.05});
    check_profile(q, Limits{0.014, 0.05}, 1000);
  }
}

TEST(Profile, SeededRandomMovesStayWithinTheirLimits) {
  std::mt19937_64 rng(77);
  std::uniform_real_distribution<double> dist(0, 0.2), vel(0.001, 0.02), acc(0.005, 0.2), jerk(0.05, 5);
  std::bernoulli_distribution jerk_limited(0.5);
  for (int k = 0; k < test::kRandomCases; ++k) {
    Limits l{vel(rng), acc(rng), jerk_limited(rng) ? jerk(rng) : std::numeric_limits<double>::infinity()};
    const ScalarProfile p(dist(rng), l);
    check_profile(p, l, 40);
    if (HasFatalFailure()) FAIL() << "case " << k;
  }
}

TEST(SynchronizedMove, AxesStartAndArriveTogetherOnAStraightLine) {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> pos(-0.1, 0.1), vel(0.005, 0.014), acc(0.02, 0.05), jerk(0.2, 0.5);
  for (int k = 0; k < test::kRandomCases / 10; ++k) {
    double a[5], b[5];
    Limits l[5];
    for (int i = 0; i < 5; ++i) {
      a[i] = pos(rng);
      b[i] = k % 17 == 0 && i == 2 ? a[i] : pos(rng);  // sometimes an axis that does not move
      l[i] = Limits{vel(rng), acc(rng), k % 2 ? jerk(rng) : std::numeric_limits<double>::infinity()};
    }
    const SynchronizedMove m(5, a, b, l);
    double p[5], v[5], ac[5];
    for (int s = 0; s <= 50; ++s) {
      const double t = m.duration() * s / 50;
      m.sample(t, p, v, ac);
      const double u = m.normalized().at(t).position;  // the common path parameter
      for (int i = 0; i < 5; ++i) {
        ASSERT_LE(std::abs(v[i]), l[i].velocity * (1 + 1e-9));
        ASSERT_LE(std::abs(ac[i]), l[i].acceleration * (1 + 1e-9));
        if (s < 50) {
          ASSERT_NEAR(p[i], a[i] + (b[i] - a[i]) * u, 1e-15);  // the straight line in actuator space
        }
      }
    }
    m.sample(m.duration(), p);
    for (int i = 0; i < 5; ++i) ASSERT_EQ(p[i], b[i]) << "every target is reached exactly";
  }
  // The slowest axis sets the duration: alone, it would take just as long.
  const double a[2] = {0, 0}, b[2] = {0.1, 0.01};
  const Limits l[2] = {{0.014, 0.05, 0.5}, {0.014, 0.05, 0.5}};
  EXPECT_NEAR(SynchronizedMove(2, a, b, l).duration(), ScalarProfile(0.1, l[0]).duration(), 1e-12);
}

TEST(SynchronizedMove, BadInput) {
  const double a[1] = {0}, b[1] = {std::nan("")};
  const Limits l[1] = {{0.014, 0.05}};
  EXPECT_THROW(SynchronizedMove(1, a, b, l), InputError);
  const double c[1] = {1};
  const Limits bad[1] = {{0.0, 0.05}};
  EXPECT_THROW(SynchronizedMove(1, a, c, bad), InputError);
  EXPECT_THROW(SynchronizedMove(0, a, c, l), InputError);
  EXPECT_THROW(ScalarProfile(-1.0, l[0]), InputError);
  EXPECT_NO_THROW(SynchronizedMove(1, a, a, l));  // zero-length
  EXPECT_EQ(SynchronizedMove(1, a, a, l).duration(), 0.0);
}
