// The C++ loops that the Python module's vectorised calls are compared with (bench/bench_python.py): the
// checked calls a user makes, over a million inputs, one per iteration, written into an output array as the
// module does. Per-call times.

#include <benchmark/benchmark.h>

#include <cmath>
#include <random>
#include <vector>

#include "dishmotion/presets.hpp"
#include "dishmotion/subreflector/subreflector.hpp"
#include "dishmotion/xy/xy_mount.hpp"

namespace {

using namespace dishmotion;
using namespace dishmotion::subreflector;

constexpr std::size_t kCount = 1'000'000;

// Poses within 40 % of the virtual-axis limits, where every stroke is reachable (as bench_python.py makes
// them).
const std::vector<Pose>& poses() {
  static const std::vector<Pose> p = [] {
    const double lim[5] = {0.07, 0.07, 0.07, 0.0872664625997165, 0.0872664625997165};
    std::mt19937_64 rng(1);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    std::vector<Pose> out(kCount);
    for (Pose& q : out) {
      q.x = 0.4 * lim[0] * u(rng);
      q.y = 0.4 * lim[1] * u(rng);
      q.z = 0.4 * lim[2] * u(rng);
      q.theta_x = 0.4 * lim[3] * u(rng);
      q.theta_y = 0.4 * lim[4] * u(rng);
    }
    return out;
  }();
  return p;
}

void loop_inverse(benchmark::State& state, Model model) {
  static const Subreflector s = presets::medicina_subreflector();
  const auto& p = poses();
  std::vector<double> out(kCount * 5);
  std::size_t i = 0;
  for (auto _ : state) {
    const ActuatorVector a = s.inverse(p[i], model);
    for (int j = 0; j < 5; ++j) out[i * 5 + static_cast<std::size_t>(j)] = a[j];
    if (++i == kCount) i = 0;
  }
  benchmark::DoNotOptimize(out.data());
}
void BM_Loop_CheckedInverse_Exact(benchmark::State& s) { loop_inverse(s, Model::kExact); }
void BM_Loop_CheckedInverse_Linear(benchmark::State& s) { loop_inverse(s, Model::kLinear); }
BENCHMARK(BM_Loop_CheckedInverse_Exact);
BENCHMARK(BM_Loop_CheckedInverse_Linear);

// The batch form (Subreflector::inverse_many, what the Python module calls), 1024 poses a call; per pose.
void BM_Loop_InverseMany_Exact(benchmark::State& state) {
  static const Subreflector s = presets::medicina_subreflector();
  const auto& p = poses();
  std::vector<double> in(kCount * 5), out(kCount * 5);
  for (std::size_t i = 0; i < kCount; ++i)
    for (std::size_t k = 0; k < 5; ++k) in[i * 5 + k] = p[i][s.dofs()[k]];
  std::size_t i = 0;
  constexpr std::size_t kChunk = 1024;
  for (auto _ : state) {
    s.inverse_many(in.data() + i * 5, kChunk, out.data() + i * 5);
    i = i + 2 * kChunk > kCount ? 0 : i + kChunk;
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations() * kChunk));
  state.counters["ns_per_pose"] =
      benchmark::Counter(static_cast<double>(state.iterations() * kChunk),
                         benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
  benchmark::DoNotOptimize(out.data());
}
BENCHMARK(BM_Loop_InverseMany_Exact);

void BM_Loop_XyEvaluate_WithAngles(benchmark::State& state) {
  static const xy::XyMount m = presets::rpa_xy_mount();
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> ua(0.0, 6.283185307179586), ue(0.4, 1.5);
  std::vector<double> az(kCount), el(kCount), out(kCount * 13);
  for (std::size_t k = 0; k < kCount; ++k) az[k] = ua(rng), el[k] = ue(rng);
  std::size_t i = 0;
  xy::XyPoint p;
  for (auto _ : state) {
    const auto st = m.evaluate(std::sin(az[i]), std::cos(az[i]), std::sin(el[i]), std::cos(el[i]), true, p);
    out[i * 13] = p.x;
    out[i * 13 + 1] = p.y;
    out[i * 13 + 2] = p.alpha;
    out[i * 13 + 3] = static_cast<double>(st);
    if (++i == kCount) i = 0;
  }
  benchmark::DoNotOptimize(out.data());
}
BENCHMARK(BM_Loop_XyEvaluate_WithAngles);

}  // namespace
