// Motion profiles: seeded random rest-to-rest moves within their limits, exact targets, synchronised axes.

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "dishmotion/core/error.hpp"
#include "dishmotion/motion/pose_move.hpp"
#include "dishmotion/motion/profile.hpp"
#include "dishmotion/motion/track_follower.hpp"
#include "dishmotion/presets.hpp"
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

// ---- Program-track following
// -------------------------------------------------------------------------------

namespace {

constexpr double kPeriod = 0.01;  // [s]
const Range kStroke{-0.125, 0.125};

}  // namespace

TEST(TrackFollower, LocksOntoARampWithinTheLimitsWithoutLag) {
  // A ramp at 5 mm/s (limit 14 mm/s) streamed every 0.2 s: after the start transient the lag is zero.
  const Limits l{0.014, 0.05};
  std::vector<double> t, q;
  for (int k = 0; k <= 100; ++k) t.push_back(0.2 * k), q.push_back(-0.05 + 0.005 * 0.2 * k);
  const FollowResult r = follow(1, t, q, &l, &kStroke, kPeriod, 5e-5, 1.0);
  // From rest onto 5 mm/s at 50 mm/s²: the transient lasts about v/A = 0.1 s and lags by about v²/(2A).
  // The same at the end, where the program stops at once and the axis needs v²/(2A) to brake.
  EXPECT_LT(r.lag[0].max_lag, 0.005 * 0.005 / (2 * 0.05) * 1.5 + 0.005 * kPeriod);
  EXPECT_LT(r.lag[0].final_lag, 1e-12);
  for (const FollowSample& s : r.samples)
    if (s.time > 1.0 && s.time < 19.99) {
      ASSERT_NEAR(s.lag[0], 0.0, 1e-12) << s.time;
    }
  EXPECT_NEAR(r.samples.back().position[0], q.back(), 1e-12);
}

TEST(TrackFollower, ARampFasterThanTheLimitLagsByTheSpeedDifference) {
  // 20 mm/s asked of a 14 mm/s axis for 4 s: it runs at 14 mm/s and the lag grows by 6 mm/s.
  const Limits l{0.014, 0.05};
  std::vector<double> t, q;
  for (int k = 0; k <= 20; ++k) t.push_back(0.2 * k), q.push_back(-0.04 + 0.020 * 0.2 * k);
  const FollowResult r = follow(1, t, q, &l, &kStroke, kPeriod, 5e-5, 5.0);
  EXPECT_FALSE(r.within_tolerance);
  // At t = 4 s the axis has done 4·14 mm less its acceleration loss (v²/2A = 1.96 mm): lag ≈ 24 + 1.96 mm.
  double lag_at_4 = 0;
  for (const FollowSample& s : r.samples)
    if (std::abs(s.time - 4.0) < kPeriod / 2) lag_at_4 = s.lag[0];
  EXPECT_NEAR(lag_at_4, 0.024 + 0.014 * 0.014 / (2 * 0.05), 0.0005);
  EXPECT_NEAR(r.lag[0].max_lag, lag_at_4, 0.0005);
  EXPECT_GT(r.lag[0].velocity_limited_time, 3.0);
  // Then it catches up and stops on the last point.
  EXPECT_LT(r.lag[0].final_lag, 1e-9);
  for (const FollowSample& s : r.samples) ASSERT_LE(std::abs(s.velocity[0]), l.velocity * (1 + 1e-12));
}

TEST(TrackFollower, AStepSettlesInAboutTheTimeOptimalProfile) {
  const Limits l{0.014, 0.05};
  for (double d : {0.0001, 0.002, 0.03, 0.1}) {
    const std::vector<double> t{0.0, 0.01, 20.0};
    const std::vector<double> q{0.0, d, d};  // a step at once, then held
    const FollowResult r = follow(1, t, q, &l, &kStroke, kPeriod, 1e-6, 0.0);
    double arrive = -1;
    for (const FollowSample& s : r.samples)
      if (arrive < 0 && std::abs(s.position[0] - d) < 1e-9 && s.time > 0.01) arrive = s.time;
    const double optimal = ScalarProfile(d, Limits{l.velocity, l.acceleration}).duration();
    EXPECT_GE(arrive, optimal - 2 * kPeriod) << d;
    EXPECT_LE(arrive, optimal + 6 * kPeriod + 0.01) << d;
    // No overshoot past the step beyond 1 µm (the discrete braking rule's rounding; the tolerance is 50 µm).
    for (const FollowSample& s : r.samples) ASSERT_LE(s.position[0], d + 1e-6) << d << " at " << s.time;
  }
}

TEST(TrackFollower, RandomTracksNeverExceedTheLimits) {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-0.1, 0.1);
  const Limits l[5] = {{0.014, 0.05}, {0.014, 0.05}, {0.008, 0.02}, {0.014, 0.05}, {0.014, 0.05}};
  const Range strokes[5] = {kStroke, kStroke, kStroke, kStroke, kStroke};
  for (int trial = 0; trial < 50; ++trial) {
    std::vector<double> t, q;
    for (int k = 0; k <= 30; ++k) {
      t.push_back(0.2 * k);
      for (int i = 0; i < 5; ++i)
        q.push_back(k == 0 ? 0.0 : q[static_cast<std::size_t>((k - 1) * 5 + i)] + 0.1 * u(rng) * 0.2);
    }
    const FollowResult r = follow(5, t, q, l, strokes, kPeriod, 5e-5, 30.0);
    for (std::size_t s = 1; s < r.samples.size(); ++s)
      for (int i = 0; i < 5; ++i) {
        const auto I = static_cast<std::size_t>(i);
        ASSERT_LE(std::abs(r.samples[s].velocity[I]), l[i].velocity * (1 + 1e-12));
        const double acc = (r.samples[s].velocity[I] - r.samples[s - 1].velocity[I]) / kPeriod;
        ASSERT_LE(std::abs(acc), l[i].acceleration * (1 + 1e-9));
      }
    for (int i = 0; i < 5; ++i) EXPECT_LT(r.lag[static_cast<std::size_t>(i)].final_lag, 1e-9);
  }
}

TEST(TrackFollower, TargetsOutsideTheStrokeAreRefusedBeforeAnythingMoves) {
  const Limits l{0.014, 0.05};
  TrackFollower f(1, &l, &kStroke, std::array<double, 1>{0.0}.data(), 0.0, kPeriod, 5e-5);
  const double bad = 0.130;
  try {
    f.push(0.2, &bad);
    FAIL();
  } catch (const LimitError& e) {
    EXPECT_NE(std::string(e.what()).find("130"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("125"), std::string::npos) << e.what();
  }
  const double ok = 0.01;
  f.push(0.2, &ok);
  EXPECT_THROW(f.push(0.2, &ok), InputError);  // not after the previous point
  const std::vector<double> t{0, 1, 2}, q{0, 0.01, 0.2};
  EXPECT_THROW((void)follow(1, t, q, &l, &kStroke, kPeriod, 5e-5), LimitError);
  // Starved: past the last point the reference is held.
  for (int k = 0; k < 100; ++k) f.step();
  EXPECT_TRUE(f.starved());
  EXPECT_NEAR(f.position()[0], 0.01, 1e-12);
}

// ---- Moves along a straight line in pose space ----------------------------------------------------------

TEST(PoseLineMove, ThePoseStaysOnTheLineAndNoActuatorExceedsItsLimits) {
  const subreflector::Subreflector s = presets::medicina_subreflector();
  std::mt19937_64 rng(11);
  const Limits l[5] = {
      {0.014, 0.05, 0.5}, {0.014, 0.05, 0.5}, {0.014, 0.05, 0.5}, {0.014, 0.05, 0.5}, {0.014, 0.05, 0.5}};
  for (int trial = 0; trial < 200; ++trial) {
    subreflector::Pose a = test::random_pose(s, rng), b = test::random_pose(s, rng);
    // Scale to the moves the mirror makes (within ±20 mm, ±2°) so that the strokes stay inside their limits.
    for (int k = 0; k < 5; ++k)
      a[static_cast<subreflector::Dof>(k)] *= 0.3, b[static_cast<subreflector::Dof>(k)] *= 0.3;
    const PoseLineMove m(s, subreflector::Model::kExact, a, b, l);
    const int n = 400;
    const double h = m.duration() / n;
    subreflector::ActuatorVector q_prev = m.readings_at(0), v_prev = subreflector::ActuatorVector::Zero(5);
    for (int k = 1; k <= n; ++k) {
      const double t = k * h;
      const subreflector::Pose p = m.pose_at(t);
      // On the line: every coordinate at the same fraction of the way.
      const double frac = m.normalized().at(t).position;
      for (int d = 0; d < 5; ++d) {
        const auto D = static_cast<subreflector::Dof>(d);
        ASSERT_NEAR(p[D], a[D] + (b[D] - a[D]) * (t >= m.duration() ? 1.0 : frac), 1e-12);
      }
      const subreflector::ActuatorVector q = m.readings_at(t);
      const subreflector::ActuatorVector v = (q - q_prev) / h;
      for (int i = 0; i < 5; ++i) {
        ASSERT_LE(std::abs(v[i]), l[i].velocity * 1.01) << trial << " t " << t;
        if (k > 1) {
          ASSERT_LE(std::abs((v[i] - v_prev[i]) / h), l[i].acceleration * 1.05) << trial << " t " << t;
        }
      }
      q_prev = q;
      v_prev = v;
    }
    const subreflector::Pose end = m.pose_at(m.duration());
    EXPECT_EQ(end.x, b.x);
    EXPECT_EQ(end.theta_y, b.theta_y);
  }
}

TEST(PoseLineMove, IsNoSlowerThanNeededAndRefusesPathsOutsideTheLimits) {
  const subreflector::Subreflector s = presets::medicina_subreflector();
  const Limits l[5] = {{0.014, 0.05}, {0.014, 0.05}, {0.014, 0.05}, {0.014, 0.05}, {0.014, 0.05}};
  // A pure x translation of 20 mm moves AX alone, 1:1: the same time as AX's own trapezoid.
  subreflector::Pose a, b;
  b.x = 0.020;
  const PoseLineMove m(s, subreflector::Model::kExact, a, b, l);
  EXPECT_NEAR(m.duration(), ScalarProfile(0.020, l[0]).duration(), 0.03);
  // A zero move takes no time.
  EXPECT_EQ(PoseLineMove(s, subreflector::Model::kExact, a, a, l).duration(), 0.0);
  // A path outside the virtual-axis limits is refused with the value and the limit.
  subreflector::Pose far;
  far.x = 0.075;
  EXPECT_THROW(PoseLineMove(s, subreflector::Model::kExact, a, far, l), LimitError);
}
