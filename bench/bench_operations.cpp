// Operations: planning a setup (receiver polynomials, inverse model, synchronised move), a focus change and
// a beam switch with its S5 checks of the three Z motors, as an operator's request would.

#include <benchmark/benchmark.h>

#include "dishmotion/operations/plans.hpp"
#include "dishmotion/presets.hpp"

namespace {

using namespace dishmotion;

const operations::Positioner& positioner() {
  static const operations::Positioner p = presets::medicina_positioner();
  return p;
}

void BM_PlanSetup_KQW(benchmark::State& state) {
  const auto& p = positioner();
  const auto from = p.rest_at_secondary();
  double el = 0.1;
  for (auto _ : state) {
    benchmark::DoNotOptimize(operations::plan_setup(p, from, "KQW", el));
    el = el > 1.5 ? 0.1 : el + 0.01;
  }
}
BENCHMARK(BM_PlanSetup_KQW);

void BM_PlanFocusChange_ToPrimary(benchmark::State& state) {
  const auto& p = positioner();
  const auto from = p.positions_for(p.receiver("KQW"), 0.785);
  for (auto _ : state)
    benchmark::DoNotOptimize(operations::plan_focus_change(p, from, operations::Focus::kPrimary, 0.785));
}
BENCHMARK(BM_PlanFocusChange_ToPrimary);

void BM_PlanBeamSwitch_WithS5Checks(benchmark::State& state) {
  const auto& p = positioner();
  for (auto _ : state)
    benchmark::DoNotOptimize(operations::plan_beam_switch(p, "KQW", 0.785, 0.001745, 5.0, 10));
}
BENCHMARK(BM_PlanBeamSwitch_WithS5Checks);

}  // namespace
