// The control-rate calls allocate nothing: inverse, Jacobian and forward solve of the exact model, and the
// linear model. Counted by replacing the global operator new.

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cstdlib>
#include <new>
#include <string>
#include <thread>

#include "dishmotion/hal/hal_hardware.hpp"
#include "dishmotion/motion/profile.hpp"
#include "dishmotion/motion/track_follower.hpp"
#include "dishmotion/presets.hpp"
#include "dishmotion/service/controller.hpp"
#include "scripted_hardware.hpp"

namespace {
std::atomic<long> g_allocations{0};
}  // namespace

void* operator new(std::size_t n) {
  ++g_allocations;
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }

using namespace dishmotion::subreflector;

TEST(NoAllocation, ExactAndLinearModelCalls) {
  const Subreflector medicina = dishmotion::presets::medicina_subreflector();
  const Subreflector hexapod = dishmotion::presets::hexapod_example();
  const Pose p{0.01, -0.02, 0.03, 0.02, -0.03, 0}, ph{0.01, -0.02, 0.03, 0.02, -0.03, 0.01};
  const ActuatorVector a = medicina.exact().strokes(p), ah = hexapod.exact().strokes(ph);
  double sink = 0;
  const long before = g_allocations.load();
  for (int k = 0; k < 100; ++k) {
    sink += medicina.exact().strokes(p)[2];
    sink += medicina.exact().jacobian(p)(2, 3);
    const ForwardSolution s = medicina.exact().solve(a);
    sink += s.pose.z;
    const ForwardSolution sh = hexapod.exact().solve(ah);
    sink += sh.pose.theta_z;
    sink += medicina.linear().strokes(p)[4] + medicina.linear().pose(a).theta_y;
    sink += medicina.inverse(p)[0];  // the checked interface, when nothing is wrong
    const ForwardSolution c = medicina.forward(a);
    sink += c.pose.x;
  }
  EXPECT_EQ(g_allocations.load() - before, 0);
  EXPECT_TRUE(std::isfinite(sink));
}

TEST(NoAllocation, MotionPlanningSamplingAndFollowing) {
  using namespace dishmotion::motion;
  Limits l[5];
  for (auto& x : l) x = Limits{0.014, 0.05, 0.5};
  dishmotion::Range r[5];
  for (auto& x : r) x = dishmotion::Range{-0.125, 0.125};
  const double a[5] = {0, 0.01, -0.02, 0.03, 0.0}, b[5] = {0.05, -0.01, 0.02, 0.0, 0.001};
  double p[5];
  TrackFollower f(5, l, r, a, 0.0, 0.01, 5e-5);
  const long before = g_allocations.load();
  const SynchronizedMove m(5, a, b, l);
  m.sample(0.5 * m.duration(), p);
  for (int k = 1; k <= 200; ++k) {
    if (k % 20 == 0) f.push(0.01 * k, b);
    f.step();
  }
  EXPECT_EQ(g_allocations.load() - before, 0);
  EXPECT_GT(p[0], 0.0);
}

// The service's control loop (spec service.md §1: nothing in the loop allocates): periods of a setup, of
// elevation tracking with the elevation changing, of a beam switch and of a fault and its braking. The
// commands are submitted (and planned, which allocates) outside the counted periods.
namespace {
// Periods of a setup, of elevation tracking with the elevation changing, of a beam switch and of a fault
// (`fault()` sets it) and its braking, on controller `c`; returns the allocations counted in them.
// `paced`: each period at its time on the wall clock (real drives, whose plant moves in real time).
template <class Fault>
long loop_periods(dishmotion::service::Controller& c, const dishmotion::service::ControllerConfig& cfg,
                  Fault&& fault, bool paced = false) {
  using namespace dishmotion::service;
  double t = 1.8e9;
  std::uint64_t id = 1;
  Event e;
  Sample q;
  long counted = 0;
  auto periods = [&](int n) {
    // The recorder's side drains the queues outside the count, as its own thread would.
    for (int k = 0; k < n; ++k) {
      if (paced) std::this_thread::sleep_for(std::chrono::duration<double>(cfg.period));
      const long before = g_allocations.load();
      c.step(t);
      counted += g_allocations.load() - before;
      t += cfg.period;
      while (c.next_event(e)) {
      }
      while (c.next_sample(q)) {
      }
    }
  };
  auto send = [&](Command cmd) {
    const Answer a = c.submit(cmd, id++, t);
    EXPECT_TRUE(a.accepted) << to_string(cmd.kind()) << ": " << a.reason;
  };
  cmd::SetElevation el;
  el.elevation = 0.8;
  send(el);
  cmd::Enable en;
  send(en);
  periods(10);
  cmd::Setup setup;
  setup.receiver = "KQW";
  send(setup);
  periods(500);
  // Real drives in real time at 1 kHz: the setup takes longer than 500 periods; until it is done.
  for (int k = 0; paced && k < 500 && c.status().motion != MotionState::kReady; ++k) periods(10);
  cmd::ElevationTracking tr;
  tr.on = true;
  send(tr);
  for (int k = 0; k < 20; ++k) {
    el.elevation = 0.8 + 0.001 * k;
    send(el);
    periods(10);
  }
  cmd::BeamSwitch bs;
  bs.throw_angle = 0.001;
  bs.dwell = 0.5;
  bs.cycles = 2;
  send(bs);
  periods(600);
  fault(send);
  periods(300);
  EXPECT_EQ(c.status().summary, SummaryState::kFault);
  return counted;
}
}  // namespace

// The service's control loop (spec service.md §1: nothing in the loop allocates), on the simulated drives and
// on a scripted back-end (tests/scripted_hardware.hpp). The commands are submitted (and planned, which
// allocates) outside the counted periods.
TEST(NoAllocation, ServiceControlLoopPeriods) {
  using namespace dishmotion::service;
  ControllerConfig cfg;
  Controller c(dishmotion::presets::medicina_positioner(), cfg, 1.8e9);
  const long counted = loop_periods(c, cfg, [](auto& send) {
    cmd::SimulateFault f;
    f.fault = FaultKind::kDriveFault;
    f.axis = 2;
    f.on = true;
    send(f);
  });
  EXPECT_EQ(counted, 0) << "allocations in " << 10 + 500 + 200 + 600 + 300 << " control periods";
}

TEST(NoAllocation, ServiceControlLoopPeriodsOnAnotherBackEnd) {
  using namespace dishmotion::service;
  ControllerConfig cfg;
  const dishmotion::operations::Positioner p = dishmotion::presets::medicina_positioner();
  auto hw = std::make_unique<dishmotion::testing::ScriptedHardware>(p, p.rest_at_secondary());
  auto* h = hw.get();
  Controller c(p, cfg, 1.8e9, std::move(hw));
  const long counted = loop_periods(c, cfg, [h](auto&) { h->drive_fault(2, true); });
  EXPECT_EQ(counted, 0) << "allocations in " << 10 + 500 + 200 + 600 + 300 << " control periods";
  EXPECT_GT(h->writes, 1000);
}

// On LinuxCNC's HAL (docs/hardware.md): the loop reads and writes HAL pins in shared memory, with nothing
// allocated. Needs a running HAL session on packaging/hal/sim-medicina.hal: tests/hal/test_hal.py runs this test
// inside one (DISHMOTION_HAL_SIM names scripts/hal-sim.sh); elsewhere it is skipped. 1 kHz, paced in real time.
TEST(NoAllocation, ServiceControlLoopPeriodsOnHal) {
  using namespace dishmotion::service;
  const char* hal_sim = std::getenv("DISHMOTION_HAL_SIM");
  if (hal_sim == nullptr || !dishmotion::hal::hal_built())
    GTEST_SKIP() << "needs a running HAL session (tests/hal/test_hal.py runs this test inside one)";
  ControllerConfig cfg;
  cfg.period = 1e-3;
  const dishmotion::operations::Positioner p = dishmotion::presets::medicina_positioner();
  dishmotion::hal::HalOptions o;
  o.component = "dishmotion";
  // 0.5 s of a silent heartbeat before link_loss (not 10 ms): on a loaded 2-core CI machine neither HAL's
  // servo thread nor this loop runs in real time, and a link_loss would end the motions this test counts in.
  o.heartbeat_periods = 500;
  Controller c(p, cfg, 1.8e9, dishmotion::hal::make_hal_hardware(p, o));
  const std::string set = std::string(hal_sim) + " halcmd sets AZ2.amp-fault-in TRUE";
  const long counted = loop_periods(
      c, cfg, [&](auto&) { ASSERT_EQ(std::system(set.c_str()), 0); }, true);
  EXPECT_EQ(counted, 0) << "allocations in " << 10 + 500 + 200 + 600 + 300 << " control periods on HAL";
}
