#pragma once
// Per-call latency in a benchmark: each call timed on its own with steady_clock, the clock's own cost (the
// median of empty timings, taken first) subtracted, and the mean, median, 99th and 99.9th percentiles and worst reported as
// counters beside Google Benchmark's own mean, with the median and the 99th percentile. The worst case includes whatever the OS does to the thread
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
  auto quantile = [&](double q) {
    const auto k = static_cast<std::ptrdiff_t>(q * static_cast<double>(t.size() - 1));
    std::nth_element(t.begin(), t.begin() + k, t.end());
    return t[static_cast<std::size_t>(k)];
  };
  state.counters["p50_ns"] = quantile(0.5);
  state.counters["p99_ns"] = quantile(0.99);
  const double p999 = quantile(0.999);
  state.counters["mean_ns"] = sum / static_cast<double>(t.size());
  state.counters["p99.9_ns"] = p999;
  state.counters["worst_ns"] = *std::max_element(t.begin(), t.end());
}

}  // namespace dishmotion::bench
