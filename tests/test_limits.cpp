// Limits (spec subreflector.md §7) on every input and every result: errors name the value and the limit.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <tuple>

#include "dishmotion/core/units.hpp"
#include "dishmotion/presets.hpp"
#include "test_support.hpp"

using namespace dishmotion;
using namespace dishmotion::subreflector;

namespace {
const Subreflector& medicina() { return test::medicina_subreflector(); }
std::string message_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "(no error)";
}
}  // namespace

TEST(Limits, PresetHasTheMedicinaLimits) {
  const auto& a = medicina().description().actuators;
  EXPECT_DOUBLE_EQ(a[0].stroke.upper, 0.080);
  EXPECT_DOUBLE_EQ(a[1].stroke.lower, -0.080);
  EXPECT_DOUBLE_EQ(a[2].stroke.upper, 0.125);
  const auto& v = medicina().description().pose_limits;
  EXPECT_DOUBLE_EQ(v[0].upper, 0.070);
  EXPECT_DOUBLE_EQ(v[3].upper, units::deg_to_rad(5));
}

TEST(Limits, NonFiniteInputIsAnInputError) {
  for (double bad :
       {std::nan(""), std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity()}) {
    Pose p;
    p.theta_y = bad;
    EXPECT_THROW((void)medicina().inverse(p), InputError);
    ActuatorVector a = ActuatorVector::Zero(5);
    a[2] = bad;
    EXPECT_THROW((void)medicina().forward(a), InputError);
  }
  Pose p;
  p.z = std::nan("");
  EXPECT_EQ(message_of([&] { (void)medicina().inverse(p); }), "z = nan: not a finite number");
}

TEST(Limits, PoseOutsideTheVirtualAxesNamesValueAndLimit) {
  Pose p;
  p.x = 0.0705;
  try {
    (void)medicina().inverse(p);
    FAIL() << "no error";
  } catch (const LimitError& e) {
    EXPECT_EQ(std::string(e.what()), "x = 70.5 mm is outside its virtual-axis limit [-70, 70] mm");
    EXPECT_EQ(e.quantity(), "x");
    EXPECT_DOUBLE_EQ(e.value(), 0.0705);
    EXPECT_DOUBLE_EQ(e.upper(), 0.070);
  }
  p = Pose{};
  p.theta_x = units::deg_to_rad(5.5);
  EXPECT_EQ(message_of([&] { (void)medicina().inverse(p); }),
            "theta_x = 5.5 deg is outside its virtual-axis limit [-5, 5] deg");
}

TEST(Limits, StrokeOutsideItsLimitIsRefusedNotClamped) {
  // Within the virtual axes but beyond AZ1's 125 mm: y tan δ + z + (r − f)·θx.
  const Pose p{0, 0.06, 0.07, units::deg_to_rad(4), 0, 0};
  for (Model m : {Model::kLinear, Model::kExact}) {
    const std::string msg = message_of([&] { (void)medicina().inverse(p, m); });
    EXPECT_NE(msg.find("AZ1 = "), std::string::npos) << msg;
    EXPECT_NE(msg.find("outside its stroke limit [-125, 125] mm"), std::string::npos) << msg;
  }
  ActuatorVector a = ActuatorVector::Zero(5);
  a[2] = 0.1250001;
  EXPECT_THROW((void)medicina().forward(a), LimitError);
  a[2] = 0.125;  // the limit itself is admissible
  EXPECT_NO_THROW((void)medicina().forward(a, Model::kLinear));
}

TEST(Limits, ForwardResultOutsideTheVirtualAxesIsAnError) {
  // All readings within their strokes, but z = 100 mm beyond the 70 mm virtual axis.
  ActuatorVector a = ActuatorVector::Zero(5);
  a[2] = a[3] = a[4] = 0.100;
  EXPECT_THROW((void)medicina().forward(a), LimitError);
  EXPECT_THROW((void)medicina().forward(a, Model::kLinear), LimitError);
}

TEST(Limits, CoordinatesTheMechanismDoesNotHaveAreRefused) {
  Pose p;
  p.theta_z = 0.001;
  EXPECT_THROW((void)medicina().inverse(p), InputError);
  EXPECT_THROW((void)medicina().forward(ActuatorVector::Zero(6)), InputError);
}

namespace {

// A random value of `r`, exactly on one of its ends a third of the time each (the boundaries are where a
// round trip once failed: 47.6 % of poses with a coordinate on a limit, exact model).
double on_or_within(const Range& r, std::mt19937_64& rng) {
  switch (std::uniform_int_distribution<int>(0, 2)(rng)) {
    case 0:
      return r.lower;
    case 1:
      return r.upper;
    default:
      return std::uniform_real_distribution<double>(r.lower, r.upper)(rng);
  }
}

// Poses with coordinates on their limits, through the checked inverse and back: every pose that was accepted
// must read back, to the solver's accuracy (positions 1e-12 m, angles 1e-12 rad). Returns how many were.
int round_trips_on_the_limits(const Subreflector& s, Model model, std::uint64_t seed, int cases) {
  std::mt19937_64 rng(seed);
  int accepted = 0;
  for (int k = 0; k < cases; ++k) {
    Pose p;
    for (Dof d : s.dofs()) p[d] = on_or_within(s.description().pose_limits[static_cast<int>(d)], rng);
    ActuatorVector a;
    try {
      a = s.inverse(p, model);
    } catch (const LimitError&) {
      continue;  // a pose whose readings are outside the strokes: refused, fine
    }
    ++accepted;
    ForwardSolution sol;
    try {
      sol = s.forward(a, model);
    } catch (const LimitError& e) {
      ADD_FAILURE() << "accepted pose did not read back: " << e.what();
      continue;
    }
    EXPECT_TRUE(sol.converged);
    for (Dof d : s.dofs()) EXPECT_NEAR(sol.pose[d], p[d], 1e-12) << dof_name(d);
    // And the readings of the pose read back are the readings (a second round).
    EXPECT_NO_THROW((void)s.inverse(sol.pose, model));
  }
  return accepted;
}

}  // namespace

TEST(Limits, PosesOnTheLimitsReadBack) {
  const int cases = std::max(2000, test::kRandomCases / 10);
  EXPECT_GT(round_trips_on_the_limits(medicina(), Model::kExact, 99, cases), cases / 20);
  EXPECT_GT(round_trips_on_the_limits(medicina(), Model::kLinear, 98, cases), cases / 20);
  EXPECT_GT(round_trips_on_the_limits(presets::hexapod_example(), Model::kExact, 97, cases), cases / 50);
}

TEST(Limits, ReadingsOnTheStrokeLimitsReadBack) {
  // The other way: readings on their stroke limits, forward and back through the checked inverse.
  static const Subreflector hexapod = presets::hexapod_example();
  // Few random readings on their limits make a pose within the virtual axes (1 % for Medicina, 0.02 % for the
  // hexapod): enough cases that some hundreds, and some tens, are.
  for (const auto& [s, cases, least] :
       {std::tuple{&medicina(), 40000, 200}, std::tuple{&hexapod, 200000, 10}}) {
    std::mt19937_64 rng(7);
    int accepted = 0;
    for (int k = 0; k < cases; ++k) {
      ActuatorVector a(s->axis_count());
      for (int i = 0; i < a.size(); ++i)
        a[i] = on_or_within(s->description().actuators[static_cast<std::size_t>(i)].stroke, rng);
      ForwardSolution sol;
      try {
        sol = s->forward(a);
      } catch (const LimitError&) {
        continue;  // a pose outside the virtual axes
      }
      if (!sol.converged) continue;
      ++accepted;
      ActuatorVector back;
      ASSERT_NO_THROW(back = s->inverse(sol.pose)) << "accepted readings did not read back";
      EXPECT_LT((back - a).cwiseAbs().maxCoeff(), 1e-11);
    }
    EXPECT_GT(accepted, least);
  }
}

TEST(Limits, TheAllowanceIsOneNanometreAndOneNanoradian) {
  // On the limit plus the allowance: accepted; beyond it by as much again: refused, naming the limit itself.
  const Subreflector& s = medicina();
  const Range y = s.description().pose_limits[static_cast<int>(Dof::kY)];
  Pose p;
  p.y = y.upper + 0.999 * kLengthAllowance;
  EXPECT_NO_THROW(s.check_pose(p));
  p.y = y.upper + 2 * kLengthAllowance;
  try {
    s.check_pose(p);
    FAIL();
  } catch (const LimitError& e) {
    EXPECT_EQ(e.upper(), y.upper);
  }
  const Range tx = s.description().pose_limits[static_cast<int>(Dof::kThetaX)];
  Pose q;
  q.theta_x = tx.lower - 0.999 * kAngleAllowance;
  EXPECT_NO_THROW(s.check_pose(q));
  q.theta_x = tx.lower - 2 * kAngleAllowance;
  EXPECT_THROW(s.check_pose(q), LimitError);
  ActuatorVector a = ActuatorVector::Zero(s.axis_count());
  a[0] = s.description().actuators[0].stroke.upper + 2 * kLengthAllowance;
  EXPECT_THROW(s.check_readings(a), LimitError);
  a[0] = s.description().actuators[0].stroke.upper + 0.5 * kLengthAllowance;
  EXPECT_NO_THROW(s.check_readings(a));
}

TEST(Limits, HomeReadingsOffsetTheStrokes) {
  SubreflectorDescription d = medicina().description();
  d.actuators[2].home = 0.010;  // AZ1 reads 10 mm in the alignment position
  const Subreflector s(d);
  const ActuatorVector a = s.inverse(Pose{});
  EXPECT_DOUBLE_EQ(a[2], 0.010);
  const ForwardSolution sol = s.forward(a);
  ASSERT_TRUE(sol.converged);
  EXPECT_LT(sol.pose.position().norm(), 1e-15);
}
