// Motion: planning a five-axis rest-to-rest move (targets within ±0.1 m; 0.014 m/s, 0.05 m/s², 0.5 m/s³;
// synchronised), trapezoidal (target ≤ 0.5 µs) and jerk-limited (≤ 1 µs), and sampling it (≤ 15 ns). A general
// library measured side by side on the same problems (outside the repository): README, "Performance".

#include <benchmark/benchmark.h>

#include <cmath>
#include <random>
#include <vector>

#include "bench_support.hpp"
#include "dishmotion/motion/profile.hpp"
#include "dishmotion/motion/retarget.hpp"
#include "dishmotion/motion/track_follower.hpp"
#include "latency.hpp"

using namespace dishmotion::motion;
namespace bench = dishmotion::bench;

namespace {

constexpr int kCases = 1024;
struct Case {
  double a[5], b[5];
};
const std::vector<Case>& cases() {
  static const std::vector<Case> c = [] {
    std::vector<Case> out(kCases);
    std::mt19937_64 rng(1);
    std::uniform_real_distribution<double> u(-0.1, 0.1);
    for (auto& k : out)
      for (int i = 0; i < 5; ++i) k.a[i] = u(rng), k.b[i] = u(rng);
    return out;
  }();
  return c;
}

void plan(benchmark::State& state, double jerk) {
  Limits l[5];
  for (auto& x : l) x = Limits{0.014, 0.05, jerk};
  std::size_t k = 0;
  for (auto _ : state) {
    const Case& c = cases()[k++ & (kCases - 1)];
    benchmark::DoNotOptimize(SynchronizedMove(5, c.a, c.b, l));
  }
}
void BM_Plan5Axes_Trapezoidal(benchmark::State& s) { plan(s, std::numeric_limits<double>::infinity()); }
void BM_Plan5Axes_JerkLimited(benchmark::State& s) { plan(s, 0.5); }
BENCHMARK(BM_Plan5Axes_Trapezoidal);
BENCHMARK(BM_Plan5Axes_JerkLimited);

void BM_Sample5Axes_JerkLimited(benchmark::State& state) {
  Limits l[5];
  for (auto& x : l) x = Limits{0.014, 0.05, 0.5};
  const SynchronizedMove m(5, cases()[0].a, cases()[0].b, l);
  double p[5], v[5], a[5];
  double t = 0, dt = m.duration() / 997;
  for (auto _ : state) {
    m.sample(t, p, v, a);
    benchmark::DoNotOptimize(p);
    benchmark::DoNotOptimize(v);
    t += dt;
    if (t > m.duration()) t = 0;
  }
}
BENCHMARK(BM_Sample5Axes_JerkLimited);

// Baseline in the same run: the generic way to synchronise, as general trajectory libraries do it for
// arbitrary profiles: plan every axis time-optimally, then slow each faster axis down by a search on its
// speed limit until it takes as long as the slowest (bisection to 1e-9 of the duration).
void BM_Plan5Axes_Trapezoidal_PerAxisThenSearch(benchmark::State& state) {
  const Limits l{0.014, 0.05, std::numeric_limits<double>::infinity()};
  std::size_t k = 0;
  for (auto _ : state) {
    const Case& c = cases()[k++ & (kCases - 1)];
    ScalarProfile p[5];
    double T = 0;
    for (int i = 0; i < 5; ++i) {
      p[i] = ScalarProfile(std::abs(c.b[i] - c.a[i]), l);
      T = std::max(T, p[i].duration());
    }
    for (int i = 0; i < 5; ++i) {
      if (p[i].duration() >= T * (1 - 1e-9) || p[i].distance() == 0) continue;
      double lo = 1e-9, hi = l.velocity;
      while (hi - lo > 1e-9 * l.velocity) {
        const double mid = 0.5 * (lo + hi);
        (ScalarProfile(p[i].distance(), Limits{mid, l.acceleration, l.jerk}).duration() > T ? lo : hi) = mid;
      }
      p[i] = ScalarProfile(p[i].distance(), Limits{hi, l.acceleration, l.jerk});
    }
    benchmark::DoNotOptimize(p);
  }
}
BENCHMARK(BM_Plan5Axes_Trapezoidal_PerAxisThenSearch);

// Worst cases: each call timed on its own.
void plan_latency(benchmark::State& state, double jerk) {
  Limits l[5];
  for (auto& x : l) x = Limits{0.014, 0.05, jerk};
  std::size_t k = 0;
  bench::latency(state, [&] {
    const Case& c = cases()[k++ & (kCases - 1)];
    benchmark::DoNotOptimize(SynchronizedMove(5, c.a, c.b, l));
  });
}
void BM_Plan5Axes_JerkLimited_Latency(benchmark::State& s) { plan_latency(s, 0.5); }
void BM_Plan5Axes_Trapezoidal_Latency(benchmark::State& s) {
  plan_latency(s, std::numeric_limits<double>::infinity());
}
BENCHMARK(BM_Plan5Axes_JerkLimited_Latency);
BENCHMARK(BM_Plan5Axes_Trapezoidal_Latency);

void BM_Sample5Axes_JerkLimited_Latency(benchmark::State& state) {
  Limits l[5];
  for (auto& x : l) x = Limits{0.014, 0.05, 0.5};
  const SynchronizedMove m(5, cases()[0].a, cases()[0].b, l);
  double p[5], v[5], a[5];
  double t = 0;
  const double dt = m.duration() / 997;
  bench::latency(state, [&] {
    m.sample(t, p, v, a);
    benchmark::DoNotOptimize(p);
    benchmark::DoNotOptimize(v);
    t = t + dt > m.duration() ? 0 : t + dt;
  });
}
BENCHMARK(BM_Sample5Axes_JerkLimited_Latency);

// One program-track update of five axes: a control period of the follower, with a new point every 20
// periods (0.2 s at 10 ms), as the controllers stream them.
struct FollowerBench {
  Limits l[5];
  dishmotion::Range r[5];
  TrackFollower f;
  std::mt19937_64 rng{3};
  double next = 0.2, q[5] = {0, 0, 0, 0, 0};
  int count = 0;
  FollowerBench() {
    for (auto& x : l) x = Limits{0.014, 0.05};
    for (auto& x : r) x = dishmotion::Range{-0.125, 0.125};
    f = TrackFollower(5, l, r, q, 0.0, 0.01, 5e-5);
  }
  void update() {
    if (++count == 20) {
      count = 0;
      std::uniform_real_distribution<double> u(-0.001, 0.001);  // up to 5 mm/s
      for (double& x : q) x = std::clamp(x + u(rng), -0.1, 0.1);
      f.push(next, q);
      next += 0.2;
    }
    benchmark::DoNotOptimize(f.step());
  }
};

void BM_ProgramTrackUpdate5Axes(benchmark::State& state) {
  FollowerBench b;
  const long before = bench::allocations();
  for (auto _ : state) b.update();
  state.counters["allocs"] = static_cast<double>(bench::allocations() - before);
}
BENCHMARK(BM_ProgramTrackUpdate5Axes);

void BM_ProgramTrackUpdate5Axes_Latency(benchmark::State& state) {
  FollowerBench b;
  bench::latency(state, [&] { b.update(); });
}
BENCHMARK(BM_ProgramTrackUpdate5Axes_Latency);

const bool registered = [] {
  bench::compare("BM_Plan5Axes_Trapezoidal", "BM_Plan5Axes_Trapezoidal_PerAxisThenSearch");
  return true;
}();

}  // namespace

// Superseding a motion (service.md §2): seven axes retargeted from states near the middle of the range
// (|v| ≤ V/2, |a| ≤ A/2, one limit set) to targets at rest, and to moving program-track points, all arriving
// together; then from arbitrary states (below). The baseline in the same run: the seven-axis rest-to-rest
// synchronised move above.
namespace {
struct RetargetCase {
  State from[7];
  double target[7], velocity[7];
};
const std::vector<RetargetCase>& retarget_cases() {
  static const std::vector<RetargetCase> c = [] {
    std::vector<RetargetCase> out(kCases);
    std::mt19937_64 rng(2);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    for (auto& k : out)
      for (int i = 0; i < 7; ++i) {
        // Brakeable states of the Medicina-size limits below: |v| ≤ 0.5 V, |a| ≤ 0.5 A.
        k.from[i] = State{0.1 * u(rng), 0.007 * u(rng), 0.025 * u(rng)};
        k.target[i] = 0.1 * u(rng);
        k.velocity[i] = 0.005 * u(rng);
      }
    return out;
  }();
  return c;
}
void retarget(benchmark::State& state, bool moving) {
  Limits l[7];
  for (auto& x : l) x = Limits{0.014, 0.05, 0.5};
  std::size_t k = 0;
  for (auto _ : state) {
    const RetargetCase& c = retarget_cases()[k++ & (kCases - 1)];
    benchmark::DoNotOptimize(Retarget(7, c.from, c.target, moving ? c.velocity : nullptr, l));
  }
}
void BM_Retarget7Axes_ToRest(benchmark::State& s) { retarget(s, false); }
void BM_Retarget7Axes_ToMovingPoint(benchmark::State& s) { retarget(s, true); }
void BM_Plan7Axes_RestToRest(benchmark::State& state) {
  Limits l[7];
  for (auto& x : l) x = Limits{0.014, 0.05, 0.5};
  std::size_t k = 0;
  for (auto _ : state) {
    const RetargetCase& c = retarget_cases()[k++ & (kCases - 1)];
    double a[7];
    for (int i = 0; i < 7; ++i) a[i] = c.from[i].position;
    benchmark::DoNotOptimize(SynchronizedMove(7, a, c.target, l));
  }
}
BENCHMARK(BM_Plan7Axes_RestToRest);
BENCHMARK(BM_Retarget7Axes_ToRest);
BENCHMARK(BM_Retarget7Axes_ToMovingPoint);

// Seven axes from arbitrary states, as real use gives them (issue 23): positions and targets within ±0.1 m,
// velocities within ±V and accelerations within ±A (states that must pass V among them: a program track's
// frame), targets at rest or moving within ±0.9 V; the Medicina-size limits on every axis, or random limits
// per axis over wide ranges (V 2–50 mm/s, V/A 0.05–2 s, A/J 0.01–1 s, log-uniform). Each call timed on its
// own (latency.hpp): p50 and p99. Target ≤ 0.5 µs p50 for seven axes.
struct ArbitraryCase {
  State from[7];
  double target[7], velocity[7];
  Limits limits[7];
};
const std::vector<ArbitraryCase>& arbitrary_cases(bool random_limits) {
  auto make = [](bool random) {
    std::vector<ArbitraryCase> out(kCases * 16);
    std::mt19937_64 rng(random ? 4 : 3);
    std::uniform_real_distribution<double> u(-1.0, 1.0), w(0.0, 1.0);
    auto logu = [&](double lo, double hi) { return lo * std::pow(hi / lo, w(rng)); };
    for (auto& k : out)
      for (int i = 0; i < 7; ++i) {
        Limits l{0.014, 0.05, 0.5};
        if (random) {
          l.velocity = logu(0.002, 0.05);
          l.acceleration = l.velocity / logu(0.05, 2.0);
          l.jerk = l.acceleration / logu(0.01, 1.0);
        }
        k.limits[i] = l;
        k.from[i] = State{0.1 * u(rng), l.velocity * u(rng), l.acceleration * u(rng)};
        k.target[i] = 0.1 * u(rng);
        k.velocity[i] = w(rng) < 0.5 ? 0.0 : 0.9 * l.velocity * u(rng);
      }
    return out;
  };
  static const std::vector<ArbitraryCase> fixed = make(false), random = make(true);
  return random_limits ? random : fixed;
}
void retarget_arbitrary(benchmark::State& state, bool random_limits) {
  const auto& cases = arbitrary_cases(random_limits);
  std::size_t k = 0;
  bench::latency(state, [&] {
    const ArbitraryCase& c = cases[k++ % cases.size()];
    benchmark::DoNotOptimize(Retarget(7, c.from, c.target, c.velocity, c.limits));
  });
}
void BM_Retarget7Axes_Arbitrary(benchmark::State& s) { retarget_arbitrary(s, false); }
void BM_Retarget7Axes_Arbitrary_RandomLimits(benchmark::State& s) { retarget_arbitrary(s, true); }
BENCHMARK(BM_Retarget7Axes_Arbitrary);
BENCHMARK(BM_Retarget7Axes_Arbitrary_RandomLimits);
// The same with the lanes compiled for a lower instruction set than the processor's best (the default
// above): SSE2 (any x86-64) and AVX2. Skipped where the processor lacks it.
void retarget_arbitrary_isa(benchmark::State& state, detail::LanesIsa isa) {
  const detail::LanesIsa saved = detail::lanes_isa();
  if (detail::use_lanes_isa(isa) != isa) {
    detail::use_lanes_isa(saved);
    state.SkipWithError("instruction set not supported here");
    return;
  }
  retarget_arbitrary(state, state.range(0) != 0);
  detail::use_lanes_isa(saved);
}
void BM_Retarget7Axes_Arbitrary_SSE2(benchmark::State& s) {
  retarget_arbitrary_isa(s, detail::LanesIsa::baseline);
}
void BM_Retarget7Axes_Arbitrary_AVX2(benchmark::State& s) {
  retarget_arbitrary_isa(s, detail::LanesIsa::avx2);
}
BENCHMARK(BM_Retarget7Axes_Arbitrary_SSE2)->ArgName("random_limits")->Arg(0)->Arg(1);
BENCHMARK(BM_Retarget7Axes_Arbitrary_AVX2)->ArgName("random_limits")->Arg(0)->Arg(1);
const bool retarget_registered = [] {
  bench::compare("BM_Retarget7Axes_Arbitrary", "BM_Plan7Axes_RestToRest");
  bench::compare("BM_Retarget7Axes_Arbitrary_RandomLimits", "BM_Plan7Axes_RestToRest");
  return true;
}();
}  // namespace
