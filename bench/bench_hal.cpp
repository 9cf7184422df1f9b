// The drives' read + write cost per control period (issue 22, docs/hardware.md): seven Medicina axes on
// LinuxCNC's HAL (shared memory: pins read and written) beside the simulated back-end, in the same run,
// interleaved period by period, at 1 kHz on the wall clock. Needs a running HAL session on
// packaging/hal/sim-medicina.hal (scripts/bench.sh starts one). Reports p50, p99 and max of each.
// Usage: dishmotion_bench_hal [--periods N] (default 20000)

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cstring>
#include <string>
#include <thread>
#include <vector>

#include "dishmotion/hal/hal_hardware.hpp"
#include "dishmotion/presets.hpp"
#include "dishmotion/service/hardware.hpp"

using namespace dishmotion;
using Clock = std::chrono::steady_clock;

namespace {

double pct(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1))];
}

// One period's read and write on `hw`, its axes holding `x` [m]; the time it took [µs].
double period(service::Hardware& hw, double now, std::vector<service::DriveReading>& r,
              std::vector<service::SetPoint>& sp) {
  const auto t0 = Clock::now();
  hw.read(now, r.data());
  hw.write(sp.data());
  return std::chrono::duration<double, std::micro>(Clock::now() - t0).count();
}

}  // namespace

int main(int argc, char** argv) {
  int periods = 20000;
  for (int k = 1; k + 1 < argc; ++k)
    if (std::strcmp(argv[k], "--periods") == 0) periods = std::stoi(argv[k + 1]);
  const operations::Positioner p = presets::medicina_positioner();
  const std::vector<double> rest = p.rest_at_secondary();
  std::unique_ptr<service::Hardware> hal;
  try {
    hal = hal::make_hal_hardware(p, hal::HalOptions{"dishmotion-bench", 0, true});
  } catch (const std::exception& e) {
    fmt::print(stderr, "dishmotion_bench_hal: {}\n", e.what());
    return 2;
  }
  service::SimulatedHardware sim(p, rest, units::kStandardAmbient, 0.0);
  const std::size_t n = rest.size();
  std::vector<service::DriveReading> r(n);
  std::vector<service::SetPoint> sp(n);
  for (std::size_t i = 0; i < n; ++i) sp[i].position = rest[i];
  sim.activate();  // the HAL axes stay off: their command follows the feedback, the pins are read and written
  std::vector<double> on_hal, on_sim;
  on_hal.reserve(static_cast<std::size_t>(periods));
  on_sim.reserve(static_cast<std::size_t>(periods));
  const auto start = Clock::now();
  for (int k = 0; k < periods; ++k) {
    std::this_thread::sleep_until(start + std::chrono::microseconds(1000 * (k + 1)));
    const double now = 1e-3 * (k + 1);
    // Which goes first alternates, so that neither is always the one with a warm cache.
    if (k % 2 == 0) {
      on_hal.push_back(period(*hal, now, r, sp));
      on_sim.push_back(period(sim, now, r, sp));
    } else {
      on_sim.push_back(period(sim, now, r, sp));
      on_hal.push_back(period(*hal, now, r, sp));
    }
  }
  for (const auto& [name, v] : {std::pair{"HAL (pins)", &on_hal}, std::pair{"simulated (baseline)", &on_sim}})
    fmt::print("read + write, 7 axes, 1 kHz, {} periods, {:<22} p50 {:.3f} µs, p99 {:.3f} µs, max {:.1f} µs\n",
               periods, name, pct(*v, 0.5), pct(*v, 0.99), pct(*v, 1.0));
  return 0;
}
