// The exact model (spec subreflector.md §4): closed-form inverse, Newton forward with analytic Jacobian.

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "dishmotion/core/error.hpp"
#include "dishmotion/core/rotation.hpp"
#include "dishmotion/core/units.hpp"
#include "dishmotion/presets.hpp"
#include "dishmotion/subreflector/mechanism.hpp"
#include "dishmotion/subreflector/pivot.hpp"
#include "test_support.hpp"

using namespace dishmotion;
using namespace dishmotion::subreflector;

namespace {

const Subreflector& medicina() { return test::medicina_subreflector(); }
const Subreflector& hexapod() { return test::hexapod(); }

// Central finite differences of the closed-form inverse; step 1e-6 m or rad gives ~1e-10 truncation error.
Jacobian numeric_jacobian(const ExactModel& m, const Pose& p) {
  const int n = m.axis_count();
  Jacobian J(n, n);
  const double h = 1e-6;
  for (int j = 0; j < n; ++j) {
    Pose a = p, b = p;
    a[m.dofs()[j]] += h;
    b[m.dofs()[j]] -= h;
    J.col(j) = (m.strokes(a) - m.strokes(b)) / (2 * h);
  }
  return J;
}

struct RoundTripStats {
  double worst_position = 0, worst_angle = 0;
  int worst_iterations = 0;
  double mean_iterations = 0;
  int failures = 0;
};

RoundTripStats round_trip(const Subreflector& s, std::uint64_t seed, int cases) {
  std::mt19937_64 rng(seed);
  RoundTripStats st;
  const ExactModel& m = s.exact();
  for (int k = 0; k < cases; ++k) {
    const Pose p = test::random_pose(s, rng);
    const ForwardSolution sol = m.solve(m.strokes(p));
    if (!sol.converged) {
      ++st.failures;
      continue;
    }
    st.worst_position =
        std::max(st.worst_position, (sol.pose.position() - p.position()).cwiseAbs().maxCoeff());
    st.worst_angle =
        std::max({st.worst_angle, std::abs(sol.pose.theta_x - p.theta_x),
                  std::abs(sol.pose.theta_y - p.theta_y), std::abs(sol.pose.theta_z - p.theta_z)});
    st.worst_iterations = std::max(st.worst_iterations, sol.iterations);
    st.mean_iterations += sol.iterations;
  }
  st.mean_iterations /= cases;
  return st;
}

}  // namespace

TEST(ExactModel, MedicinaLayoutIsFiveAxis) {
  const ExactModel& m = medicina().exact();
  ASSERT_EQ(m.axis_count(), 5);
  EXPECT_EQ(m.actuator_names(), (std::vector<std::string>{"AX", "AY", "AZ1", "AZ2", "AZ3"}));
  EXPECT_EQ(m.dofs().back(), Dof::kThetaY);
  // AY inclined 8° towards −z.
  const Eigen::Vector3d ay = m.description().stages[1].direction;
  EXPECT_NEAR(ay.y(), std::cos(units::deg_to_rad(8)), 1e-15);
  EXPECT_NEAR(ay.z(), -std::sin(units::deg_to_rad(8)), 1e-15);
}

TEST(ExactModel, AlignmentPositionHasZeroStrokes) {
  EXPECT_LT(medicina().exact().strokes(Pose{}).cwiseAbs().maxCoeff(), 1e-15);
  EXPECT_LT(hexapod().exact().strokes(Pose{}).cwiseAbs().maxCoeff(), 1e-15);
}

TEST(ExactModel, LinearisedAtAlignmentEqualsTheLinearModel) {
  const Jacobian J = medicina().exact().jacobian(Pose{});
  const auto& M = medicina().linear().inverse_matrix();
  for (int j = 0; j < 5; ++j) {
    const double scale = M.col(j).cwiseAbs().maxCoeff();
    for (int i = 0; i < 5; ++i)
      EXPECT_LE(std::abs(J(i, j) - M(i, j)), 1e-9 * scale) << "row " << i << " column " << j;
  }
}

TEST(ExactModel, AnalyticJacobianMatchesFiniteDifferences) {
  for (const Subreflector* s : {&medicina(), &hexapod()}) {
    std::mt19937_64 rng(7);
    for (int k = 0; k < 2000; ++k) {
      const Pose p = test::random_pose(*s, rng);
      const Jacobian Ja = s->exact().jacobian(p), Jn = numeric_jacobian(s->exact(), p);
      // Central differences: error ~h²·|third derivative| plus 1e-16/h rounding, well below 1e-8.
      EXPECT_LT((Ja - Jn).cwiseAbs().maxCoeff(), 1e-8) << s->name() << " case " << k;
    }
  }
}

TEST(ExactModel, HexapodStrokesAreTheLegLengthsByGeometry) {
  // A second model of the same legs, written here from the geometry alone: the mirror frame is turned by
  // R = Rx(θx)·Ry(θy)·Rz(θz) (Eigen's angle-axis, not the library's rotation code) and moved by (x, y, z);
  // each leg's stroke is its length |R·joint + t − pivot| less its length at the alignment position.
  // evaluate()'s strokes must equal it, and its Jacobian the finite differences of it.
  const auto& legs = hexapod().description().mechanism.legs;
  auto geometric = [&](const Pose& p) {
    const Eigen::Matrix3d R = (Eigen::AngleAxisd(p.theta_x, Eigen::Vector3d::UnitX()) *
                               Eigen::AngleAxisd(p.theta_y, Eigen::Vector3d::UnitY()) *
                               Eigen::AngleAxisd(p.theta_z, Eigen::Vector3d::UnitZ()))
                                  .toRotationMatrix();
    const Eigen::Vector3d t(p.x, p.y, p.z);
    Eigen::VectorXd out(static_cast<Eigen::Index>(legs.size()));
    for (std::size_t i = 0; i < legs.size(); ++i)
      out[static_cast<Eigen::Index>(i)] =
          (R * legs[i].joint + t - legs[i].pivot).norm() - (legs[i].joint - legs[i].pivot).norm();
    return out;
  };
  std::mt19937_64 rng(3);
  for (int k = 0; k < 1000; ++k) {
    const Pose p = test::random_pose(hexapod(), rng);
    ActuatorVector s;
    Jacobian J;
    hexapod().exact().evaluate(p, s, J);
    const Eigen::VectorXd g = geometric(p);
    for (int i = 0; i < s.size(); ++i) EXPECT_NEAR(s[i], g[i], 1e-14) << "leg " << i << " case " << k;
    // Columns in the pose order x, y, z, θx, θy, θz: central differences of the geometric lengths.
    const double h[6] = {1e-6, 1e-6, 1e-6, 1e-7, 1e-7, 1e-7};
    for (int c = 0; c < 6; ++c) {
      Pose a = p, b = p;
      a[static_cast<Dof>(c)] += h[c];
      b[static_cast<Dof>(c)] -= h[c];
      const Eigen::VectorXd d = (geometric(a) - geometric(b)) / (2 * h[c]);
      for (int i = 0; i < s.size(); ++i) EXPECT_NEAR(J(i, c), d[i], 1e-7) << "J(" << i << "," << c << ")";
    }
  }
}

TEST(ExactModel, MedicinaRoundTripOverRandomPoses) {
  const RoundTripStats st = round_trip(medicina(), 20261213, test::kRandomCases);
  EXPECT_EQ(st.failures, 0);
  EXPECT_LT(units::m_to_mm(st.worst_position), 1e-9) << "position, mm";
  EXPECT_LT(st.worst_angle, 1e-12) << "angle, rad";
  EXPECT_LE(st.worst_iterations, 5);
  RecordProperty("mean_iterations", std::to_string(st.mean_iterations));
  RecordProperty("worst_iterations", st.worst_iterations);
}

TEST(ExactModel, HexapodRoundTripOverRandomPoses) {
  const RoundTripStats st = round_trip(hexapod(), 42, test::kRandomCases);
  EXPECT_EQ(st.failures, 0);
  EXPECT_LT(units::m_to_mm(st.worst_position), 1e-9) << "position, mm";
  EXPECT_LT(st.worst_angle, 1e-12) << "angle, rad";
  EXPECT_LE(st.worst_iterations, 6);
}

TEST(ExactModel, ForwardConvergesFromAlignmentOverTheWholeStrokeRange) {
  // Random readings anywhere within the stroke limits (most such poses are outside the virtual axes).
  std::mt19937_64 rng(11);
  const ExactModel& m = medicina().exact();
  for (int k = 0; k < 20000; ++k) {
    const ActuatorVector a = test::random_readings(medicina(), rng);
    const ForwardSolution sol = m.solve(a);
    ASSERT_TRUE(sol.converged) << "case " << k << ": residual " << sol.residual;
    EXPECT_LT((m.strokes(sol.pose) - a).cwiseAbs().maxCoeff(), 1e-12);
  }
}

TEST(ExactModel, ForwardFromThePreviousAnswerTakesFewerSteps) {
  const ExactModel& m = medicina().exact();
  const Pose p{0.01, -0.02, 0.03, 0.02, -0.03, 0};
  Pose q = p;
  q.theta_x += 1e-6;  // the next control-loop sample
  const ForwardSolution cold = m.solve(m.strokes(q));
  const ForwardSolution warm = m.solve(m.strokes(q), p);
  ASSERT_TRUE(cold.converged && warm.converged);
  EXPECT_LT(warm.iterations, cold.iterations);
}

TEST(ExactModel, NonConvergenceIsReportedNotHidden) {
  const ExactModel& m = medicina().exact();
  const Pose p{0.05, 0.05, 0.05, 0.08, 0.08, 0};
  const ForwardSolution sol = m.solve(m.strokes(p), Pose{}, SolverOptions{1e-12, 1});
  EXPECT_FALSE(sol.converged);
  EXPECT_EQ(sol.iterations, 1);
  EXPECT_GT(sol.residual, 1e-12);
}

TEST(ExactModel, GuidesHoldTheMirrorOriginOverTheCarriage) {
  // Medicina: the carriage follows AX, AY; the mirror origin's x, y stay over it, whatever the tilt.
  const ExactModel& m = medicina().exact();
  const Pose p{0.02, 0.03, -0.01, 0.04, -0.05, 0};
  const ActuatorVector s = m.strokes(p);
  const Eigen::Vector3d carriage =
      s[0] * m.description().stages[0].direction + s[1] * m.description().stages[1].direction;
  EXPECT_NEAR(carriage.x(), p.x, 1e-15);
  EXPECT_NEAR(carriage.y(), p.y, 1e-15);
}

TEST(ExactModel, LegStrokeIsTheChangeOfLegLength) {
  const ExactModel& m = hexapod().exact();
  const Pose p{0.01, -0.02, 0.03, 0.01, 0.02, -0.015};
  const ActuatorVector s = m.strokes(p);
  const Eigen::Matrix3d R = rotation_xyz(p.theta_x, p.theta_y, p.theta_z);
  for (int i = 0; i < 6; ++i) {
    const Leg& l = m.description().legs[i];
    const double len = (p.position() + R * l.joint - l.pivot).norm();
    EXPECT_NEAR(s[i], len - m.home_leg_lengths()[i], 1e-15);
  }
}

TEST(ExactModel, InconsistentMechanismsAreRejected) {
  MechanismDescription d = medicina().exact().description();
  d.legs.pop_back();
  EXPECT_THROW(ExactModel{d}, Error);  // 4 actuators for 5 degrees of freedom
  d = medicina().exact().description();
  d.guides.pop_back();
  EXPECT_THROW(ExactModel{d}, Error);  // 2 stages, 1 guide
  d = medicina().exact().description();
  d.stages[1].direction = {1, 0, 0};
  EXPECT_THROW(ExactModel{d}, Error);  // both stages along x: y cannot be guided
  d = medicina().exact().description();
  d.stages[0].direction = {2, 0, 0};
  EXPECT_THROW(ExactModel{d}, Error);  // not a unit vector
  d = medicina().exact().description();
  d.legs[0].pivot = d.legs[0].joint;
  EXPECT_THROW(ExactModel{d}, Error);  // zero-length leg
  d = medicina().exact().description();
  d.legs[1].pivot = d.legs[1].joint - 1.2 * Eigen::Vector3d(1, 0, 0);
  d.legs[2].pivot = d.legs[2].joint - 1.2 * Eigen::Vector3d(1, 0, 0);
  d.legs[0].pivot = d.legs[0].joint - 1.2 * Eigen::Vector3d(1, 0, 0);
  EXPECT_THROW(ExactModel{d}, Error);  // all legs along x: z and tilts are not fixed
}

TEST(Rotation, ProductOfRightHandRotationsAboutTheFixedAxes) {
  const double a = 0.3, b = -0.2, c = 0.1;
  const Eigen::Matrix3d R = rotation_xyz(a, b, c);
  EXPECT_LT((R * R.transpose() - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-15);
  EXPECT_NEAR(R.determinant(), 1.0, 1e-15);
  const Eigen::Matrix3d expected =
      (Eigen::AngleAxisd(a, Eigen::Vector3d::UnitX()) * Eigen::AngleAxisd(b, Eigen::Vector3d::UnitY()) *
       Eigen::AngleAxisd(c, Eigen::Vector3d::UnitZ()))
          .toRotationMatrix();
  EXPECT_LT((R - expected).cwiseAbs().maxCoeff(), 1e-15);
  // +θx turns +y towards +z (spec §1: +θx raises Z1, which lies on +y).
  EXPECT_GT((rotation_xyz(0.1, 0, 0) * Eigen::Vector3d::UnitY()).z(), 0.0);
}

TEST(InverseMany, EqualsTheSingleCheckedInverseForBothModelsAndMechanisms) {
  std::mt19937_64 rng(77);
  for (const Subreflector& s :
       {dishmotion::presets::medicina_subreflector(), dishmotion::presets::hexapod_example()}) {
    const auto n = static_cast<std::size_t>(s.axis_count());
    std::vector<double> poses, out;
    std::vector<Pose> ref;
    while (ref.size() < 5000) {
      Pose p = test::random_pose(s, rng);
      for (Dof d : s.dofs()) p[d] *= 0.4;  // within reach of every stroke
      ref.push_back(p);
      for (Dof d : s.dofs()) poses.push_back(p[d]);
    }
    for (Model m : {Model::kExact, Model::kLinear}) {
      if (m == Model::kLinear && !s.has_linear()) continue;
      out.assign(poses.size(), 0.0);
      s.inverse_many(poses.data(), ref.size(), out.data(), m);
      for (std::size_t i = 0; i < ref.size(); ++i) {
        const ActuatorVector a = s.inverse(ref[i], m);
        for (std::size_t k = 0; k < n; ++k)
          ASSERT_NEAR(out[i * n + k], a[static_cast<int>(k)], 1e-15) << s.name() << " " << i;
      }
    }
    s.inverse_many(poses.data(), 0, out.data());  // nothing to do
  }
}

TEST(InverseMany, TheFirstFailingElementIsNamed) {
  const Subreflector s = dishmotion::presets::medicina_subreflector();
  std::vector<double> poses(5 * 600, 0.0);
  poses[5 * 400 + 0] = 0.075;   // element 400: x beyond its ±70 mm
  poses[5 * 300 + 3] = 0.0872;  // element 300: θx of 5° with z = 69 mm, both within their limits,
  poses[5 * 300 + 2] = 0.069;   //   but AZ1 beyond its ±125 mm stroke: the first failure, in block 2
  std::vector<double> out(poses.size());
  std::size_t first = 0;
  for (std::size_t i = 0; i < 600 && first == 0; ++i) {
    Pose p;
    for (std::size_t k = 0; k < 5; ++k) p[s.dofs()[k]] = poses[i * 5 + k];
    try {
      (void)s.inverse(p);
    } catch (const Error&) {
      first = i;
    }
  }
  ASSERT_EQ(first, 300u);
  try {
    s.inverse_many(poses.data(), 600, out.data());
    FAIL();
  } catch (const LimitError& e) {
    EXPECT_EQ(std::string(e.what()).rfind("element " + std::to_string(first) + ": ", 0), 0u) << e.what();
  }
  poses[5 * 10 + 1] = std::nan("");
  EXPECT_THROW(s.inverse_many(poses.data(), 600, out.data()), InputError);
}

TEST(Rotation, AnglesXyzInvertsRotationXyz) {
  std::mt19937_64 rng(9);
  std::uniform_real_distribution<double> u(-1.5, 1.5);
  for (int k = 0; k < 10000; ++k) {
    const double tx = u(rng), ty = u(rng), tz = u(rng);
    const Eigen::Vector3d a = angles_xyz(rotation_xyz(tx, ty, tz));
    ASSERT_NEAR(a.x(), tx, 1e-12);
    ASSERT_NEAR(a.y(), ty, 1e-12);
    ASSERT_NEAR(a.z(), tz, 1e-12);
  }
}

TEST(Rotation, RotatingAPoseAboutAPivotKeepsThePivotFixed) {
  std::mt19937_64 rng(10);
  std::uniform_real_distribution<double> u(-0.1, 0.1);
  const Eigen::Vector3d F(0, 0, 0.3107);
  for (int k = 0; k < 1000; ++k) {
    const Pose p0{u(rng), u(rng), u(rng), u(rng), u(rng), u(rng)};
    const Eigen::Matrix3d R = rotation_xyz(u(rng), u(rng), u(rng));
    const Pose p1 = rotate_pose_about(p0, R, F);
    // F in the mirror frame before, and where that mirror point is after: the same place.
    const Eigen::Vector3d f =
        rotation_xyz(p0.theta_x, p0.theta_y, p0.theta_z).transpose() * (F - p0.position());
    const Eigen::Vector3d after = p1.position() + rotation_xyz(p1.theta_x, p1.theta_y, p1.theta_z) * f;
    ASSERT_LT((after - F).norm(), 1e-14);
    // Orientation: R·R0.
    ASSERT_LT((rotation_xyz(p1.theta_x, p1.theta_y, p1.theta_z) -
               R * rotation_xyz(p0.theta_x, p0.theta_y, p0.theta_z))
                  .norm(),
              1e-14);
  }
}
