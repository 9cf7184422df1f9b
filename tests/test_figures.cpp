// The figures of the report's §3.4-3.5 (spec subreflector.md §4-5), each with a stated tolerance.

#include <gtest/gtest.h>

#include <cmath>
#include <map>

#include "dishmotion/core/rotation.hpp"
#include "dishmotion/core/units.hpp"
#include "dishmotion/presets.hpp"
#include "dishmotion/subreflector/arc.hpp"
#include "dishmotion/subreflector/feed_table.hpp"
#include "dishmotion/subreflector/figures.hpp"
#include "dishmotion/subreflector/pivot.hpp"
#include "test_support.hpp"

using namespace dishmotion;
using namespace dishmotion::subreflector;
using units::deg_to_rad;
using units::m_to_mm;

namespace {
const Subreflector& medicina() { return test::medicina_subreflector(); }
}  // namespace

TEST(Arc, ReportFiguresForAZ1At80mm) {
  const double r = medicina().linear().r(), f = medicina().linear().f();
  const Pose p = arc_z1_alone(r, 0.080);
  // Spec §4: y = 0.596 mm (report 0.6); z differs from the linear value by 0.0067 mm (report 0.007).
  EXPECT_NEAR(m_to_mm(std::abs(p.y)), 0.596, 0.0005);
  EXPECT_LT(p.y, 0.0) << "O swings towards −y (North) about the Z2–Z3 line";
  EXPECT_NEAR(m_to_mm(0.080 * f / r - p.z), 0.0067, 0.00005);
  EXPECT_NEAR(p.theta_x, 2 * std::asin(0.080 / (2 * r)), 1e-15);
}

TEST(Arc, Z2AndZ3StayFixedAndZ1MovesByTheChord) {
  const Subreflector& s = medicina();
  const auto& legs = s.exact().description().legs;
  for (double stroke : {-0.125, -0.08, 0.01, 0.08, 0.125}) {
    const Pose p = arc_z1_alone(s.linear().r(), stroke);
    const Eigen::Matrix3d R = rotation_xyz(p.theta_x, p.theta_y, p.theta_z);
    for (int i : {1, 2}) EXPECT_LT((p.position() + R * legs[i].joint - legs[i].joint).norm(), 1e-15);
    EXPECT_NEAR((p.position() + R * legs[0].joint - legs[0].joint).norm(), std::abs(stroke), 1e-15);
  }
  EXPECT_THROW((void)arc_z1_alone(1.791, 4.0), InputError);
}

TEST(Pivot, ExactRotationAboutTheFocus) {
  const double D = 0.3107;
  const Eigen::Vector3d F(0, 0, D);
  for (double tx : {-0.07, 0.0, 0.03})
    for (double ty : {-0.05, 0.0, 0.07}) {
      const Pose p = rotate_about(Pose{0, 0, 0, tx, ty, 0}, F);
      // Spec §5: O moves to (−D·sin θy, D·sin θx·cos θy, D·(1 − cos θx·cos θy)).
      EXPECT_NEAR(p.x, -D * std::sin(ty), 1e-16);
      EXPECT_NEAR(p.y, D * std::sin(tx) * std::cos(ty), 1e-16);
      EXPECT_NEAR(p.z, D * (1 - std::cos(tx) * std::cos(ty)), 1e-16);
      // The focus is a fixed point of the motion.
      const Eigen::Matrix3d R = rotation_xyz(tx, ty, 0);
      EXPECT_LT((p.position() + R * F - F).norm(), 1e-16);
    }
  // z of O for a simple 4° rotation: 0.757 mm (report: 0.76 mm).
  EXPECT_NEAR(m_to_mm(rotate_about(Pose{0, 0, 0, deg_to_rad(4), 0, 0}, F).z), 0.757, 0.0005);
}

TEST(Pivot, ReportFormulaAndItsDifferenceFromTheExactRotation) {
  const double D = 0.3107, t = deg_to_rad(4);
  const Pose rep = report_rotate_about_focus(Pose{0, 0, 0, t, t, 0}, D);
  EXPECT_DOUBLE_EQ(rep.x, -D * std::tan(t));
  EXPECT_DOUBLE_EQ(rep.y, D * std::tan(t));
  EXPECT_EQ(rep.z, 0.0);
  // The corrected Y line of §3.5: AY − AY0 = D·tan θx / cos δ (the report prints ·cos 8°).
  const ActuatorVector a = medicina().linear().strokes(report_rotate_about_focus(Pose{0, 0, 0, t, 0, 0}, D));
  EXPECT_NEAR(a[1], D * std::tan(t) / std::cos(deg_to_rad(8)), 1e-15);
  // Offsets add: a translation requested with --pivot focus is kept.
  const Pose off = rotate_about(Pose{0.01, 0.02, 0.03, t, 0, 0}, Eigen::Vector3d(0, 0, D));
  EXPECT_NEAR(off.x, 0.01, 1e-16);
  EXPECT_NEAR(off.z, 0.03 + D * (1 - std::cos(t)), 1e-16);
}

TEST(Figures, ErrorsCommandFiguresMatchTheSpec) {
  std::map<std::string, Figure> f;
  for (auto& x : section5_figures(medicina())) f[x.name] = x;
  EXPECT_NEAR(f.at("arc_y_mm").value, 0.596, 0.0005);
  EXPECT_NEAR(f.at("arc_z_difference_mm").value, 0.0067, 0.00005);
  EXPECT_NEAR(f.at("pivot_z_4deg_mm").value, 0.757, 0.0005);
  EXPECT_NEAR(f.at("tan_minus_theta_4deg_deg").value, 0.0065, 0.00005);
  EXPECT_NEAR(f.at("feed_position_error_mm").value, 1.14, 0.005);
  EXPECT_NEAR(f.at("feed_circle_radius_theta_mm").value, 607.9, 0.05);
  EXPECT_NEAR(f.at("feed_circle_radius_tan_mm").value, 608.9, 0.05);
  EXPECT_DOUBLE_EQ(f.at("arc_y_mm").report.value(), 0.6);
  // Sign of the determinant: + for the computed, − as printed by the report.
  EXPECT_GT(f.at("determinant_direct_per_mm2").value, 0);
  EXPECT_NEAR(f.at("determinant_direct_per_mm2").value, -*f.at("determinant_direct_per_mm2").report, 1e-18);
  // Spec §3: with the rounded constants a round trip drifts by more than 10 µm.
  EXPECT_GT(f.at("rounded_coefficients_round_trip_mm").value, 0.010);
  EXPECT_LT(f.at("linearised_exact_vs_linear_relative").value, 1e-9);
}

TEST(FeedTable, HasThirtySixRowsAndTablesOneAndTwoAgree) {
  const FeedTable t = feed_table(medicina());
  ASSERT_EQ(t.rows.size(), 36u);
  EXPECT_LT(t.position_disagreement, 1e-15);  // m
  EXPECT_LT(t.angle_disagreement, 1e-15);     // rad
  for (const FeedRow& r : t.rows) {
    // Superposition: the combined move is the sum of the simple rotations (homes are zero in the preset).
    EXPECT_LT((r.combined - (r.simple_x + r.simple_y)).cwiseAbs().maxCoeff(), 1e-15);
    // The rotation imposed is Θ in size.
    EXPECT_NEAR(std::hypot(r.theta_x, r.theta_y), deg_to_rad(4), 1e-15);
    // The exact strokes take the mirror to the exact rotation about F.
    const ForwardSolution sol = medicina().forward(r.exact);
    ASSERT_TRUE(sol.converged);
    EXPECT_LT((sol.pose.position() - r.exact_pose.position()).cwiseAbs().maxCoeff(), 1e-12);
  }
  // A simple θx rotation: AZ2 and AZ3 move together, AX does not.
  EXPECT_EQ(t.rows[0].simple_x[0], 0.0);
  EXPECT_DOUBLE_EQ(t.rows[0].simple_x[3], t.rows[0].simple_x[4]);
  // The exact method differs from the report's mostly by the neglected z = D(1 − cos Θ) = 0.757 mm.
  EXPECT_GT(m_to_mm(t.max_exact_difference), 0.7);
  EXPECT_LT(m_to_mm(t.max_exact_difference), 1.0);
}

TEST(FeedTable, RefusesACircleOutsideTheLimits) {
  EXPECT_THROW((void)feed_table(medicina(), {deg_to_rad(6), deg_to_rad(10)}), LimitError);
  EXPECT_THROW((void)feed_table(medicina(), {deg_to_rad(4), 0.0}), InputError);
  EXPECT_THROW((void)feed_table(medicina(), {std::nan(""), deg_to_rad(10)}), InputError);
  EXPECT_THROW((void)feed_table(presets::hexapod_example()), Error);  // no linear model
}
