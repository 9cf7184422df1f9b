// The report's linear model (IRA 260/98 vol. 4 §3.2-3.3; spec subreflector.md §3).

#include <gtest/gtest.h>

#include <Eigen/LU>
#include <cmath>

#include "dishmotion/core/units.hpp"
#include "dishmotion/presets.hpp"
#include "dishmotion/subreflector/linear_model.hpp"
#include "test_support.hpp"

using namespace dishmotion;
using namespace dishmotion::subreflector;

namespace {

const Subreflector& medicina() { return test::medicina_subreflector(); }

// Relative agreement to four significant figures: |a − b| ≤ 0.5 unit of the 4th figure of b.
void expect_4sf(double computed, double printed, const char* what) {
  const double unit = std::pow(10.0, std::floor(std::log10(std::abs(printed))) - 3);
  EXPECT_LE(std::abs(computed - printed), 0.5 * unit)
      << what << ": computed " << computed << ", printed " << printed;
}

}  // namespace

TEST(LinearModel, DirectCoefficientsMatchTheReportToFourFigures) {
  const auto& M =
      medicina().linear().direct_matrix();  // per m; the report's per mm: same for dimensionless rows
  expect_4sf(M(1, 1), 0.9903, "y/ΔAY = cos 8°");
  expect_4sf(M(2, 1), -0.1392, "z/ΔAY = −sin 8°");
  expect_4sf(M(2, 2), 0.3333, "z/ΔAZ1 = f/r");
  expect_4sf(M(2, 3), 0.3333, "z/ΔAZ2 = (r−f)/2r");
  expect_4sf(M(2, 4), 0.3333, "z/ΔAZ3");
  // θ rows: rad per m → the report's rad per mm is 1/1791, 1/3582, 1/2068.
  expect_4sf(1.0 / (M(3, 2) * 1e-3), 1791, "θx/ΔAZ1 = 1/r");
  expect_4sf(-1.0 / (M(3, 3) * 1e-3), 3582, "θx/ΔAZ2 = −1/2r");
  expect_4sf(-1.0 / (M(3, 4) * 1e-3), 3582, "θx/ΔAZ3 = −1/2r");
  expect_4sf(1.0 / (M(4, 3) * 1e-3), 2068, "θy/ΔAZ2 = 1/l");
  expect_4sf(-1.0 / (M(4, 4) * 1e-3), 2068, "θy/ΔAZ3 = −1/l");
}

TEST(LinearModel, InverseCoefficientsMatchTheReportToFourFigures) {
  const auto& N =
      medicina().linear().inverse_matrix();  // m per rad for the θ columns; the report's mm per rad
  expect_4sf(N(1, 1), 1.0098, "ΔAY/y = 1/cos 8°");
  expect_4sf(N(2, 1), 0.1405, "ΔAZ/y = tan 8°");
  expect_4sf(N(2, 3) * 1e3, 1194, "ΔAZ1/θx = r − f");
  expect_4sf(-N(3, 3) * 1e3, 597.0, "ΔAZ2/θx = −f");
  expect_4sf(N(3, 4) * 1e3, 1034, "ΔAZ2/θy = l/2");
  expect_4sf(-N(4, 4) * 1e3, 1034, "ΔAZ3/θy = −l/2");
  for (int i = 2; i < 5; ++i) EXPECT_DOUBLE_EQ(N(i, 2), 1.0) << "ΔAZ/z = 1";
}

TEST(LinearModel, TheTwoMatricesAreInverses) {
  const auto& lin = medicina().linear();
  const Eigen::Matrix<double, 5, 5> I = lin.direct_matrix() * lin.inverse_matrix();
  EXPECT_LT((I - Eigen::Matrix<double, 5, 5>::Identity()).cwiseAbs().maxCoeff(), 1e-15);
}

TEST(LinearModel, DeterminantIsPositiveCosDeltaOverRL) {
  // The report prints det = −cos δ/(r·l); for its ordering the sign is + (spec §3).
  const auto& lin = medicina().linear();
  EXPECT_NEAR(lin.direct_matrix().determinant(), std::cos(lin.delta()) / (lin.r() * lin.l()), 1e-12);
}

TEST(LinearModel, SingleActuatorEffectsAreTheReportsEquations) {
  const auto& lin = medicina().linear();
  const double r = lin.r(), f = lin.f(), l = lin.l(), d = lin.delta();
  ActuatorVector s = ActuatorVector::Zero(5);
  s[1] = 0.05;  // AY alone: y = AY·cos δ, z = −AY·sin δ
  Pose p = lin.pose(s);
  EXPECT_DOUBLE_EQ(p.y, 0.05 * std::cos(d));
  EXPECT_DOUBLE_EQ(p.z, -0.05 * std::sin(d));
  s.setZero();
  s[2] = 0.08;  // AZ1 alone
  p = lin.pose(s);
  EXPECT_NEAR(p.z, 0.08 * f / r, 1e-15);
  EXPECT_NEAR(p.theta_x, 0.08 / r, 1e-15);
  EXPECT_EQ(p.theta_y, 0.0);
  s.setZero();
  s[3] = 0.08;  // AZ2 alone
  p = lin.pose(s);
  EXPECT_NEAR(p.z, 0.08 * (r - f) / (2 * r), 1e-15);
  EXPECT_NEAR(p.theta_x, -0.08 / (2 * r), 1e-15);
  EXPECT_NEAR(p.theta_y, 0.08 / l, 1e-15);
}

TEST(LinearModel, PurePistonGivesNoTilt) {
  const auto& lin = medicina().linear();
  ActuatorVector s = ActuatorVector::Zero(5);
  s[2] = s[3] = s[4] = 0.1;
  const Pose p = lin.pose(s);
  EXPECT_NEAR(p.theta_x, 0.0, 1e-18);
  EXPECT_NEAR(p.theta_y, 0.0, 1e-18);
  EXPECT_NEAR(p.z, 0.1, 1e-15);
}

TEST(LinearModel, RoundTripOverRandomPoses) {
  const auto& s = medicina();
  std::mt19937_64 rng(20261213);
  double worst_pos = 0, worst_ang = 0;
  for (int k = 0; k < test::kRandomCases; ++k) {
    const Pose p = test::random_pose(s, rng);
    const Pose q = s.linear().pose(s.linear().strokes(p));
    worst_pos = std::max(worst_pos, (q.position() - p.position()).cwiseAbs().maxCoeff());
    worst_ang = std::max({worst_ang, std::abs(q.theta_x - p.theta_x), std::abs(q.theta_y - p.theta_y)});
  }
  EXPECT_LT(units::m_to_mm(worst_pos), 1e-9) << "position, mm";
  EXPECT_LT(worst_ang, 1e-12) << "angle, rad";
}

TEST(LinearModel, RejectsBadParameters) {
  EXPECT_THROW(LinearModel({0.0, 0.1}), InputError);
  EXPECT_THROW(LinearModel({std::nan(""), 0.1}), InputError);
  EXPECT_THROW(LinearModel({1.0, units::deg_to_rad(90)}), InputError);
  EXPECT_THROW((void)medicina().linear().pose(ActuatorVector::Zero(4)), InputError);
}
