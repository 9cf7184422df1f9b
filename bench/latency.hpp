#pragma once
// Per-call latency in a benchmark: each call timed on its own with steady_clock, the clock's own cost (the
// median of empty timings, taken first) subtracted, and the mean, 99.9th percentile and worst reported as
// counters beside Google Benchmark's own mean. The worst case includes whatever the OS does to the thread
// (interrupts, preemption) during the run: it is what a control loop on this machine would see.

#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <vector>

namespace dishmotion::bench {

inline double clock_overhead_ns() {
  using clk = std::chrono::steady_clock;
  std::vector<double> t(10001);
  for (double& x : t) {
    const auto a = clk::now();
    const auto b = clk::now();
    x = std::chrono::duration<double, std::nano>(b - a).count();
  }
  std::nth_element(t.begin(), t.begin() + 5000, t.end());
  return t[5000];
}

/// Runs `f()` once per benchmark iteration, timing each call.
template <class F>
void latency(benchmark::State& state, F&& f) {
  using clk = std::chrono::steady_clock;
  static const double overhead = clock_overhead_ns();
  std::vector<double> t;
  t.reserve(1 << 20);
  for (auto _ : state) {
    const auto a = clk::now();
    f();
    const auto b = clk::now();
    if (t.size() < t.capacity())
      t.push_back(std::chrono::duration<double, std::nano>(b - a).count() - overhead);
  }
  if (t.empty()) return;
  double sum = 0;
  for (double x : t) sum += x;
  const std::size_t k = static_cast<std::size_t>(0.999 * static_cast<double>(t.size() - 1));
  std::nth_element(t.begin(), t.begin() + static_cast<std::ptrdiff_t>(k), t.end());
  const double p999 = t[k];
  state.counters["mean_ns"] = sum / static_cast<double>(t.size());
  state.counters["p99.9_ns"] = p999;
  state.counters["worst_ns"] = *std::max_element(t.begin(), t.end());
}

}  // namespace dishmotion::bench
