// The control-rate calls allocate nothing: inverse, Jacobian and forward solve of the exact model, and the
// linear model. Counted by replacing the global operator new.

#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <new>

#include "dishmotion/presets.hpp"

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
