// Motion: planning a five-axis rest-to-rest move (targets within ±0.1 m; 0.014 m/s, 0.05 m/s², 0.5 m/s³;
// synchronised), trapezoidal (target ≤ 0.5 µs) and jerk-limited (≤ 1 µs), and sampling it (≤ 15 ns).
// For reference, on this machine a general jerk-limited trajectory library takes about 1.1 µs (0.64 µs
// without the jerk limit) to plan and 17 ns to sample the same problem (the figures, not measured
// here).

#include <benchmark/benchmark.h>

#include <random>
#include <vector>

#include "dishmotion/motion/profile.hpp"

using namespace dishmotion::motion;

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

}  // namespace
