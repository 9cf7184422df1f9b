// Limits (spec subreflector.md §7) on every input and every result: errors name the value and the limit.

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "dishmotion/core/units.hpp"
#include "dishmotion/presets.hpp"
#include "test_support.hpp"

using namespace dishmotion;
using namespace dishmotion::subreflector;

namespace {
const Subreflector& medicina() {
  static const Subreflector s = presets::medicina_subreflector();
  return s;
}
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

TEST(Limits, CheckedRoundTripWithinTheLimits) {
  // Poses whose strokes are within the limits go both ways through the checked interface.
  std::mt19937_64 rng(99);
  int inside = 0;
  for (int k = 0; k < 20000; ++k) {
    const Pose p = test::random_pose(medicina(), rng);
    ActuatorVector a;
    try {
      a = medicina().inverse(p);
    } catch (const LimitError&) {
      continue;
    }
    ++inside;
    const ForwardSolution sol = medicina().forward(a);
    ASSERT_TRUE(sol.converged);
    EXPECT_LT((sol.pose.position() - p.position()).cwiseAbs().maxCoeff(), 1e-12);
  }
  EXPECT_GT(inside, 1000);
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
