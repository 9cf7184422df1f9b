// Benchmark driver: Google Benchmark, plus a count of heap allocations and the ratios between benchmarks that
// were run together (the comparisons are declared by the benchmarks with bench::compare).

#include <benchmark/benchmark.h>
#include <fmt/format.h>

#include <cstdlib>
#include <map>
#include <new>
#include <utility>
#include <vector>

#include "bench_support.hpp"

namespace {
std::atomic<long> g_allocations{0};
std::vector<std::pair<std::string, std::string>>& comparisons() {
  static std::vector<std::pair<std::string, std::string>> c;
  return c;
}

// Records each run's time per iteration (ns) by name, and prints as the console reporter does.
class RecordingReporter : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    for (const Run& r : runs)
      if (r.run_type == Run::RT_Iteration || r.aggregate_name == "mean")
        times[r.run_name.str()] = r.GetAdjustedRealTime() * multiplier(r.time_unit);
    ConsoleReporter::ReportRuns(runs);
  }
  static double multiplier(benchmark::TimeUnit u) {
    switch (u) {
      case benchmark::kNanosecond:
        return 1.0;
      case benchmark::kMicrosecond:
        return 1e3;
      case benchmark::kMillisecond:
        return 1e6;
      case benchmark::kSecond:
        return 1e9;
    }
    return 1.0;
  }
  std::map<std::string, double> times;
};
}  // namespace

void* operator new(std::size_t n) {
  ++g_allocations;
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }

namespace dishmotion::bench {
long allocations() { return g_allocations.load(); }
void compare(const std::string& name, const std::string& baseline) {
  comparisons().emplace_back(name, baseline);
}
}  // namespace dishmotion::bench

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  RecordingReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  bool header = false;
  for (const auto& [name, baseline] : comparisons()) {
    const auto a = reporter.times.find(name), b = reporter.times.find(baseline);
    if (a == reporter.times.end() || b == reporter.times.end()) continue;
    if (!header)
      fmt::print("\nRatios in this run (baseline time / time; > 1 means faster than the baseline):\n");
    header = true;
    fmt::print("  {:<52} vs {:<44} {:8.2f}x\n", name, baseline, b->second / a->second);
  }
  benchmark::Shutdown();
  return 0;
}
