// Drives: one actuator's ten checks (target ≤ 2 µs) and selection over a catalogue of 10 000 motors for the
// seven Medicina actuators (target ≤ 0.2 s on one core).

#include <benchmark/benchmark.h>

#include <fmt/format.h>

#include <random>

#include "dishmotion/config/drives_config.hpp"
#include "dishmotion/core/units.hpp"
#include "dishmotion/drives/selection.hpp"
#include "dishmotion/presets.hpp"

using namespace dishmotion;

namespace {

const drives::DriveSet& medicina() {
  static const drives::DriveSet s = presets::medicina_drives();
  return s;
}

void BM_TenChecks_Z1(benchmark::State& state) {
  const auto& da = medicina().actuators[0];
  for (auto _ : state)
    benchmark::DoNotOptimize(
        drives::verify_with_motor(da.actuator, da.actuator.motor, da.cycle, units::kStandardAmbient));
}
BENCHMARK(BM_TenChecks_Z1);

void BM_TenChecks_Z1_Validated(benchmark::State& state) {
  const auto& da = medicina().actuators[0];
  for (auto _ : state)
    benchmark::DoNotOptimize(drives::verify(da.actuator, da.cycle, units::kStandardAmbient));
}
BENCHMARK(BM_TenChecks_Z1_Validated);

// 10 000 motors: the example catalogue's 24, each scaled by a random size factor (constants kept consistent).
std::vector<drives::Motor> big_catalog() {
  const auto base = presets::motor_catalog();
  std::mt19937_64 rng(10000);
  std::uniform_real_distribution<double> f(0.7, 1.4);
  std::vector<drives::Motor> out;
  for (int k = 0; k < 10000; ++k) {
    drives::Motor m = base[static_cast<std::size_t>(k) % base.size()];
    const double s = f(rng);
    m.name = fmt::format("{}-{}", m.name, k);
    m.continuous_torque *= s;
    m.peak_torque *= s;
    m.continuous_current *= s;
    m.peak_current *= s;
    m.rotor_inertia *= s;
    out.push_back(m);
  }
  return out;
}

void BM_Selection_10000Motors_7Actuators(benchmark::State& state) {
  const auto catalog = big_catalog();
  std::size_t passing = 0;
  for (auto _ : state) {
    passing = 0;
    for (const auto& da : medicina().actuators)
      passing +=
          drives::select_motors(da.actuator, da.cycle, units::kStandardAmbient, catalog).passing.size();
    benchmark::DoNotOptimize(passing);
  }
  state.counters["passing"] = static_cast<double>(passing);
  state.counters["checks_runs"] = 70000;
}
BENCHMARK(BM_Selection_10000Motors_7Actuators)->Unit(benchmark::kMillisecond);

}  // namespace
