// Profiles from a moving state (motion/retarget.hpp): seeded random states and targets by the hundred
// thousand, checked by sampling against the limits, for continuity with the start state, for the exact
// target, against the rest-to-rest profile (an independent model) from rest, and for synchronised arrival.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "dishmotion/core/error.hpp"
#include "dishmotion/motion/profile.hpp"
#include "dishmotion/motion/retarget.hpp"

using namespace dishmotion;
using namespace dishmotion::motion;

namespace {

// Limits of the size of the Medicina axes (tens of mm/s, ~mm/s², jerk a few times that), varied.
Limits random_limits(std::mt19937_64& rng, bool infinite_jerk) {
  std::uniform_real_distribution<double> u(0.3, 3.0);
  Limits l;
  l.velocity = 0.01 * u(rng);
  l.acceleration = 0.01 * u(rng);
  l.jerk = infinite_jerk ? std::numeric_limits<double>::infinity() : 0.05 * u(rng);
  return l;
}

// A state the axis can be in: within the limits, and brakeable within the velocity limit (the velocity once
// the acceleration is brought to zero at the jerk limit is within ±V).
State random_state(std::mt19937_64& rng, const Limits& l, bool infinite_jerk) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (;;) {
    State s{0.2 * u(rng), l.velocity * u(rng), infinite_jerk ? 0.0 : l.acceleration * u(rng)};
    if (std::uniform_int_distribution<int>(0, 9)(rng) == 0) s.acceleration = 0;  // on the limits and at rest
    if (std::uniform_int_distribution<int>(0, 9)(rng) == 0)
      s.velocity = std::copysign(l.velocity, s.velocity);
    if (std::uniform_int_distribution<int>(0, 19)(rng) == 0) s.velocity = s.acceleration = 0;
    const double vz =
        infinite_jerk ? s.velocity : s.velocity + s.acceleration * std::abs(s.acceleration) / (2 * l.jerk);
    if (std::abs(vz) <= l.velocity) return s;
  }
}

// Samples a profile densely and at either side of every instant of interest; returns the failures.
void check(const StateProfile& p, const State& from, double target, double vf, const Limits& l) {
  const double T = p.duration();
  ASSERT_TRUE(std::isfinite(T) && T >= 0);
  // Continuity with the start state: no jump.
  const State s0 = p.at(0.0);
  ASSERT_NEAR(s0.position, from.position, 1e-12);
  ASSERT_NEAR(s0.velocity, from.velocity, 1e-12);
  if (std::isfinite(l.jerk)) {
    ASSERT_NEAR(s0.acceleration, from.acceleration, 1e-12);
  }
  const double tolv = l.velocity * 1e-9, tola = l.acceleration * 1e-9;
  State prev = s0;
  const int n = 64;
  const double dt = T / n;
  for (int k = 1; k <= n; ++k) {
    const double t = dt * k;
    const State s = p.at(t);
    ASSERT_LE(std::abs(s.velocity), l.velocity + tolv) << "t " << t << " of " << T;
    ASSERT_LE(std::abs(s.acceleration), l.acceleration + tola) << "t " << t;
    // Position and velocity continuous: the change over dt is bounded by the limits.
    ASSERT_LE(std::abs(s.position - prev.position), (l.velocity + tolv) * dt + 1e-12) << "t " << t;
    ASSERT_LE(std::abs(s.velocity - prev.velocity), (l.acceleration + tola) * dt + 1e-12) << "t " << t;
    if (std::isfinite(l.jerk)) {
      ASSERT_LE(std::abs(s.acceleration - prev.acceleration), l.jerk * dt * (1 + 1e-9) + 1e-12) << "t " << t;
    }
    prev = s;
  }
  // On the moving target from T on, and just before T already there to rounding.
  const State end = p.at(T);
  ASSERT_NEAR(end.position, target + vf * T, 1e-12);
  ASSERT_EQ(end.velocity, vf);
  const State before = p.at(T - 1e-9);
  ASSERT_NEAR(before.position, target + vf * (T - 1e-9), 1e-9);
  ASSERT_NEAR(before.velocity, vf, 1e-6);
  const State later = p.at(T + 5.0);
  ASSERT_NEAR(later.position, target + vf * (T + 5.0), 1e-12);
}

}  // namespace

TEST(Retarget, FromRestMatchesTheRestToRestProfile) {
  // Two models against each other: from rest to a target at rest, the time-optimal profile is the
  // rest-to-rest one of profile.hpp (the same seven segments), to 1e-9 s.
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> d(-0.3, 0.3);
  for (int i = 0; i < 20000; ++i) {
    const bool inf = i % 4 == 0;
    const Limits l = random_limits(rng, inf);
    const double target = d(rng);
    const StateProfile p({0.0, 0.0, 0.0}, target, 0.0, l);
    const ScalarProfile r(std::abs(target), l);
    ASSERT_NEAR(p.duration(), r.duration(), 1e-9 * (1 + r.duration())) << "target " << target;
    for (double f : {0.1, 0.37, 0.5, 0.81}) {
      const double t = f * r.duration();
      ASSERT_NEAR(p.at(t).position, std::copysign(r.at(t).position, target), 1e-9) << "t " << t;
    }
  }
}

TEST(Retarget, RandomStatesStayWithinTheLimitsAndMeetTheTarget) {
  std::mt19937_64 rng(12);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const int cases = DISHMOTION_RANDOM_CASES;
  for (int i = 0; i < cases; ++i) {
    const bool inf = i % 5 == 0;
    const Limits l = random_limits(rng, inf);
    const State from = random_state(rng, l, inf);
    const double target = i % 7 == 0 ? from.position : 0.25 * u(rng);
    const double vf = i % 3 == 0 ? 0.0 : 0.9 * l.velocity * u(rng);  // a moving program-track point
    const StateProfile p(from, target, vf, l);
    ASSERT_NO_FATAL_FAILURE(check(p, from, target, vf, l))
        << "case " << i << " from " << from.position << " " << from.velocity << " " << from.acceleration
        << " to " << target << " " << vf << " limits " << l.velocity << " " << l.acceleration << " "
        << l.jerk;
  }
}

TEST(Retarget, SpeedTowardsTheTargetNeverSlowsTheMove) {
  // A consequence of time-optimality that the construction does not assume: an axis already moving towards
  // its target at rest arrives no later than the same axis starting at rest.
  std::mt19937_64 rng(13);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int i = 0; i < 20000; ++i) {
    const Limits l = random_limits(rng, false);
    const double v = l.velocity * u(rng), target = 0.3 * u(rng) + 0.01;
    // Only targets beyond the stop: a generous bound on the jerk-limited stopping distance from v.
    const double A = l.acceleration, J = l.jerk;
    if (target < v * (v / A + A / J) + v * std::sqrt(v / J)) continue;
    const StateProfile moving({0.0, v, 0.0}, target, 0.0, l);
    const StateProfile rest({0.0, 0.0, 0.0}, target, 0.0, l);
    ASSERT_LE(moving.duration(), rest.duration() + 1e-9) << "v " << v << " target " << target;
  }
}

TEST(Retarget, AxesArriveTogether) {
  std::mt19937_64 rng(14);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int unsynchronized = 0;
  const int cases = DISHMOTION_RANDOM_CASES / 2;
  for (int i = 0; i < cases; ++i) {
    const int n = 1 + i % kMaxAxes;
    const bool inf = i % 11 == 0;
    std::array<State, kMaxAxes> from{};
    std::array<double, kMaxAxes> target{}, vf{};
    std::array<Limits, kMaxAxes> l{};
    for (int k = 0; k < n; ++k) {
      l[k] = random_limits(rng, inf);
      from[k] = random_state(rng, l[k], inf);
      target[k] = 0.25 * u(rng);
      vf[k] = i % 2 ? 0.0 : 0.5 * l[k].velocity * u(rng);
    }
    const Retarget r(n, from.data(), target.data(), vf.data(), l.data());
    if (!r.synchronized()) ++unsynchronized;
    for (int k = 0; k < n; ++k) {
      ASSERT_NO_FATAL_FAILURE(check(r.axis(k), from[k], target[k], vf[k], l[k]))
          << "case " << i << " axis " << k;
      ASSERT_NEAR(r.axis(k).duration(), r.duration(), 1e-9) << "case " << i << " axis " << k;
    }
    std::array<double, kMaxAxes> p{}, v{};
    r.sample(r.duration(), p.data(), v.data());
    for (int k = 0; k < n; ++k) ASSERT_NEAR(p[k], target[k] + vf[k] * r.duration(), 1e-11);
  }
  // Axes that cannot take a profile of the common duration wait on their target instead; few do.
  RecordProperty("unsynchronized", unsynchronized);
  EXPECT_LT(unsynchronized, cases / 100) << unsynchronized << " of " << cases;
}

TEST(Retarget, BadInputIsAnError) {
  const Limits l{0.01, 0.01, 0.05};
  EXPECT_THROW(StateProfile({0.0, 0.0, 0.02}, 0.1, 0.0, l), InputError);  // acceleration beyond its limit
  EXPECT_THROW(StateProfile({0.0, 0.0, 0.0}, 0.1, 0.01, l), InputError);  // target velocity at the limit
  EXPECT_THROW(StateProfile({std::nan(""), 0.0, 0.0}, 0.1, 0.0, l), InputError);
  EXPECT_THROW(StateProfile({0.0, 0.0, 0.0}, std::numeric_limits<double>::infinity(), 0.0, l), InputError);
  EXPECT_THROW(StateProfile({0.0, 0.0, 0.0}, 0.1, 0.0, Limits{0.0, 0.01, 0.05}), InputError);
  const State s{};
  const double t = 0.0;
  EXPECT_THROW(Retarget(0, &s, &t, nullptr, &l), InputError);
  EXPECT_THROW(Retarget(kMaxAxes + 1, &s, &t, nullptr, &l), InputError);
}

TEST(Retarget, TheNewtonStepsDerivativesMatchFiniteDifferences) {
  // dT/dvc and dD/dvc of the two velocity changes, and their second derivatives (Halley's steps), against
  // central differences, over random states and cruise velocities in every regime (reaching the
  // acceleration limit or not, either direction, infinite jerk), away from the kinks where a regime changes.
  std::mt19937_64 rng(31);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int checked = 0;
  for (int k = 0; k < 20000; ++k) {
    const Limits l{0.014, 0.05, k % 10 == 0 ? std::numeric_limits<double>::infinity() : 0.5};
    const State from{0.0, 0.012 * u(rng), std::isinf(l.jerk) ? 0.0 : 0.045 * u(rng)};
    const double tv = 0.004 * u(rng), vc = 0.02 * u(rng);
    struct At {
      double t, d, dt, dd, d2t, d2d;
    };
    auto at = [&](double x) {
      At a;
      dishmotion::motion::detail::change_pair(from, tv, l, x, a.t, a.d, a.dt, a.dd, a.d2t, a.d2d);
      return a;
    };
    const double h = 1e-7;
    const At c = at(vc), p = at(vc + h), m = at(vc - h), pp = at(vc + 2 * h), mm = at(vc - 2 * h);
    // Skip the kinks (a regime boundary within ±2h): there the one-sided slopes differ.
    if (std::abs((pp.t - p.t) - (m.t - mm.t)) > 1e-3 * std::abs(p.t - m.t) + 1e-12) continue;
    if (std::abs((pp.dt - p.dt) - (m.dt - mm.dt)) > 1e-2 * std::abs(p.dt - m.dt) + 1e-9) continue;
    ++checked;
    const double fdt = (p.t - m.t) / (2 * h), fdd = (p.d - m.d) / (2 * h);
    EXPECT_NEAR(c.dt, fdt, 1e-4 * (1 + std::abs(fdt)))
        << "vc " << vc << " v " << from.velocity << " a " << from.acceleration;
    EXPECT_NEAR(c.dd, fdd, 1e-4 * (1 + std::abs(fdd))) << "vc " << vc;
    const double f2t = (p.dt - m.dt) / (2 * h), f2d = (p.dd - m.dd) / (2 * h);
    EXPECT_NEAR(c.d2t, f2t, 1e-4 * (1 + std::abs(f2t)))
        << "vc " << vc << " v " << from.velocity << " a " << from.acceleration;
    EXPECT_NEAR(c.d2d, f2d, 1e-4 * (1 + std::abs(f2d))) << "vc " << vc;
  }
  EXPECT_GT(checked, 15000);
}

TEST(Retarget, ClosedFormsAgreeWithRootFinding) {
  // Two ways to the same plan: the closed forms (quadratics on the piece where both velocity changes reach
  // A; fixed peak accelerations below it) against Newton/Halley root finding on the bang-bang equations,
  // over random states, limits and targets, time-optimal and stretched to a longer duration. The closed
  // piece gives the bang-bang cruise itself; fixed peaks a profile a little softer, whose cruise differs
  // from the bang-bang's by a small fraction of the velocity limit. Every stretched profile is also sampled
  // against the limits, for continuity and for its arrival (check()).
  using dishmotion::motion::detail::Method;
  using dishmotion::motion::detail::plan_axis;
  std::mt19937_64 rng(41);
  std::uniform_real_distribution<double> u(-1.0, 1.0), stretch(0.02, 3.0);
  int counts[5] = {0, 0, 0, 0, 0};
  const int cases = DISHMOTION_RANDOM_CASES;
  for (int i = 0; i < cases; ++i) {
    const Limits l = random_limits(rng, false);
    const State from = random_state(rng, l, false);
    const double target = 0.25 * u(rng), vf = i % 2 ? 0.0 : 0.5 * l.velocity * u(rng);
    const auto fast = plan_axis(from, target, vf, l, 0.0, true);
    const auto slow = plan_axis(from, target, vf, l, 0.0, false);
    ASSERT_NEAR(fast.duration, slow.duration, 1e-9 * (1 + slow.duration)) << "case " << i;
    if (fast.method == Method::closed) {
      ASSERT_NEAR(fast.cruise_velocity, slow.cruise_velocity, 1e-9 * l.velocity) << "case " << i;
    }
    const double T = slow.duration * (1 + stretch(rng));
    const auto fs = plan_axis(from, target, vf, l, T, true);
    const auto ss = plan_axis(from, target, vf, l, T, false);
    ++counts[static_cast<int>(fs.method)];
    ASSERT_EQ(fs.method == Method::none, ss.method == Method::none) << "case " << i;
    if (ss.method == Method::none) continue;
    const double rel = std::abs(fs.cruise_velocity - ss.cruise_velocity) / l.velocity;
    const double tol = fs.method == Method::closed     ? 1e-9
                       : fs.method == Method::fixed_up ? 1e-3
                                                       : 2e-2;  // fixed_down; root finding: the same solve
    ASSERT_LE(rel, tol) << "case " << i << " method " << static_cast<int>(fs.method);
    const StateProfile p(from, target, vf, l, T);
    ASSERT_TRUE(p.arrives()) << "case " << i;
    ASSERT_NEAR(p.duration(), T, 1e-12 * (1 + T)) << "case " << i;
    ASSERT_NO_FATAL_FAILURE(check(p, from, target, vf, l)) << "case " << i;
  }
  // Every way is taken, most often a closed one (so that this test compares something).
  RecordProperty("closed", counts[1]);
  RecordProperty("fixed_up", counts[2]);
  RecordProperty("fixed_down", counts[3]);
  RecordProperty("root_finding", counts[4]);
  for (int m = 1; m <= 4; ++m) EXPECT_GT(counts[m], cases / 100) << "method " << m;
  EXPECT_GT(counts[1] + counts[2] + counts[3], cases * 9 / 10);
}

namespace {
// The instruction set of Retarget's lanes for one test, the one in use restored after it.
struct LanesIsaGuard {
  detail::LanesIsa saved = detail::lanes_isa();
  ~LanesIsaGuard() { detail::use_lanes_isa(saved); }
};
}  // namespace

TEST(Retarget, EveryInstructionSetAgreesWithTheAxisByAxisPath) {
  // Retarget plans its axes in vectorised lanes (the closed forms' first steps, compiled for SSE2, AVX2 and
  // AVX-512) and the rest one by one; a single StateProfile takes the one-by-one path only. Under every
  // instruction set this processor has: the unsynchronised plan of each axis takes the single profile's time
  // (to 1e-12), and the synchronised one arrives together, within the limits (sampled), with the same common
  // time under every instruction set. Wide cases: the Medicina limits and random ones (V 2–50 mm/s, V/A
  // 0.05–2 s, A/J 0.01–1 s), states anywhere the limits allow, targets at rest or moving, and states that
  // must pass V (compared on the times only: check() holds every sample within V).
  LanesIsaGuard guard;
  const detail::LanesIsa all[] = {detail::LanesIsa::baseline, detail::LanesIsa::avx2, detail::LanesIsa::avx512};
  std::vector<double> baseline_durations;
  int isas = 0;
  for (const detail::LanesIsa isa : all) {
    if (detail::use_lanes_isa(isa) != isa) continue;  // not on this processor
    ASSERT_EQ(detail::lanes_isa(), isa);
    ++isas;
    std::mt19937_64 rng(404);
    std::uniform_real_distribution<double> u(-1.0, 1.0), w(0.0, 1.0);
    auto logu = [&](double lo, double hi) { return lo * std::pow(hi / lo, w(rng)); };
    std::vector<double> durations;
    for (int c = 0; c < 8000; ++c) {
      State from[7];
      double target[7], vf[7];
      Limits l[7];
      const bool overshoot = c % 5 == 4;
      for (int k = 0; k < 7; ++k) {
        l[k] = Limits{0.014, 0.05, 0.5};
        if (c % 2 == 1) {
          l[k].velocity = logu(0.002, 0.05);
          l[k].acceleration = l[k].velocity / logu(0.05, 2.0);
          l[k].jerk = l[k].acceleration / logu(0.01, 1.0);
        }
        from[k] = overshoot ? State{0.1 * u(rng), l[k].velocity * u(rng), l[k].acceleration * u(rng)}
                            : random_state(rng, l[k], false);
        target[k] = 0.1 * u(rng);
        vf[k] = w(rng) < 0.5 ? 0.0 : 0.9 * l[k].velocity * u(rng);
      }
      const Retarget alone(7, from, target, vf, l, false), together(7, from, target, vf, l);
      double slowest = 0.0;
      for (int k = 0; k < 7; ++k) {
        const double single = StateProfile(from[k], target[k], vf[k], l[k]).duration();
        ASSERT_NEAR(alone.axis(k).duration(), single, 1e-12 * single + 1e-15) << "case " << c << " axis " << k;
        slowest = std::max(slowest, single);
      }
      ASSERT_GE(together.duration(), slowest * (1 - 1e-12)) << "case " << c;
      durations.push_back(together.duration());
      for (int k = 0; k < 7; ++k) {
        ASSERT_NEAR(together.axis(k).duration(), together.duration(), 1e-9 * together.duration())
            << "case " << c << " axis " << k;
        if (!overshoot) {
          ASSERT_NO_FATAL_FAILURE(check(together.axis(k), from[k], target[k], vf[k], l[k]))
              << "case " << c << " axis " << k;
        }
      }
    }
    if (baseline_durations.empty()) {
      baseline_durations = durations;
    } else {
      for (std::size_t c = 0; c < durations.size(); ++c)
        ASSERT_NEAR(durations[c], baseline_durations[c], 1e-12 * baseline_durations[c]) << "case " << c;
    }
  }
  RecordProperty("instruction_sets", isas);
  EXPECT_GE(isas, 1);
}
