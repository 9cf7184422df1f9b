#include "dishmotion/subreflector/figures.hpp"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>

#include "dishmotion/core/units.hpp"
#include "dishmotion/subreflector/arc.hpp"
#include "dishmotion/subreflector/feed_table.hpp"
#include "dishmotion/subreflector/pivot.hpp"

namespace dishmotion::subreflector {
namespace {

using units::deg_to_rad;
using units::m_to_mm;
using units::rad_to_deg;

// The report's test cases.
constexpr double kArcStroke = 0.080;                          // §3.4: worst case ΔAZ1 = 80 mm [m]
constexpr double kFeedTheta = 4.0 * units::kRadianPerDegree;  // §3.5: worst case Θ = 4°
constexpr double kMeasuredCircleDistance =
    8.7071;  // §3.5 (ref. 7 ch. 5): 4° circle measured at 8707.1 mm [m]

// The report's rounded constants (§3.2, §3.3) in its units (mm, rad), for the drift figure.
Eigen::Matrix<double, 5, 5> rounded_direct() {
  Eigen::Matrix<double, 5, 5> m;
  m << 1, 0, 0, 0, 0, 0, 0.9903, 0, 0, 0, 0, -0.1392, 0.3333, 0.3333, 0.3333, 0, 0, 1.0 / 1791, -1.0 / 3582,
      -1.0 / 3582, 0, 0, 0, 1.0 / 2068, -1.0 / 2068;
  return m;
}
Eigen::Matrix<double, 5, 5> rounded_inverse() {
  Eigen::Matrix<double, 5, 5> m;
  m << 1, 0, 0, 0, 0, 0, 1.0098, 0, 0, 0, 0, 0.1405, 1, 1194, 0, 0, 0.1405, 1, -597, 1034, 0, 0.1405, 1, -597,
      -1034;
  return m;
}

// The 32 corners of the virtual-axis box (x, y, z, θx, θy).
std::vector<Pose> corners(const Subreflector& s) {
  const auto& lim = s.description().pose_limits;
  std::vector<Pose> out;
  for (int mask = 0; mask < 32; ++mask) {
    Pose p;
    for (int k = 0; k < 5; ++k) p[static_cast<Dof>(k)] = (mask >> k) & 1 ? lim[k].upper : lim[k].lower;
    out.push_back(p);
  }
  return out;
}

}  // namespace

std::vector<Figure> section5_figures(const Subreflector& s) {
  const LinearModel& lin = s.linear();
  const double r = lin.r(), f = lin.f(), delta = lin.delta();
  const double D = s.description().focus_distance, Lv = s.description().vertex_circle_distance;
  std::vector<Figure> out;

  // §3.4: AZ1 alone on its arc.
  const Pose arc = arc_z1_alone(r, kArcStroke);
  out.push_back(
      {"arc_theta_x_deg", "§3.4 AZ1 = 80 mm alone: θx = 2·asin(ΔAZ1/2r)", rad_to_deg(arc.theta_x), {}});
  out.push_back({"arc_y_mm", "§3.4 AZ1 = 80 mm alone: |y| = f·(1 − cos θx), the shift the linear model omits",
                 m_to_mm(std::abs(arc.y)), 0.6});
  out.push_back({"arc_z_difference_mm", "§3.4 AZ1 = 80 mm alone: linear z (ΔAZ1·f/r) − arc z (f·sin θx)",
                 m_to_mm(kArcStroke * f / r - arc.z), 0.007});

  // §3.5: rotation about the focus.
  const Pose rot4 = rotate_about(Pose{0, 0, 0, kFeedTheta, 0, 0}, s.focus());
  out.push_back({"pivot_z_4deg_mm", "§3.5 z of O after an exact 4° rotation about F: D·(1 − cos θ)",
                 m_to_mm(rot4.z), 0.76});
  const Pose rep4 = report_rotate_about_focus(Pose{0, 0, 0, kFeedTheta, 0, 0}, D);
  out.push_back({"pivot_y_difference_4deg_mm",
                 "§3.5 y of O for 4° about F: report D·tan θ − exact D·sin θ",
                 m_to_mm(rep4.y - rot4.y),
                 {}});
  const double tan_minus = std::tan(kFeedTheta) - kFeedTheta;
  out.push_back({"tan_minus_theta_4deg_deg", "§3.5 tan Θ − Θ at Θ = 4°", rad_to_deg(tan_minus), 0.0065});
  out.push_back({"feed_position_error_mm", "§3.5 (tan Θ − Θ)·L_v: feed position error on the vertex circle",
                 m_to_mm(tan_minus * Lv), 1.1});
  out.push_back({"feed_circle_radius_theta_mm", "§3.5 radius of the 4° circle at 8707.1 mm, Θ·8707.1",
                 m_to_mm(kFeedTheta * kMeasuredCircleDistance), 607.7});
  out.push_back({"feed_circle_radius_tan_mm", "§3.5 the same with tan Θ (the report measured 609 mm)",
                 m_to_mm(std::tan(kFeedTheta) * kMeasuredCircleDistance), 609.0});

  // §3.3: the determinant of the direct matrix, in 1/mm² (the report prints −cos δ/(r·l): wrong sign).
  out.push_back(
      {"determinant_direct_per_mm2", "§3.3 det of the direct matrix = +cos δ/(r·l); report: −cos δ/(r·l)",
       lin.direct_matrix().determinant() * 1e-6, -std::cos(delta) / (m_to_mm(r) * m_to_mm(lin.l()))});

  // Rounded coefficients: pose → rounded inverse → rounded direct, over the corners of the virtual axes.
  double drift = 0.0, exact_vs_linear = 0.0;
  const auto rd = rounded_direct(), ri = rounded_inverse();
  for (const Pose& p : corners(s)) {
    Eigen::Matrix<double, 5, 1> q;
    q << m_to_mm(p.x), m_to_mm(p.y), m_to_mm(p.z), p.theta_x, p.theta_y;
    const Eigen::Matrix<double, 5, 1> back = rd * (ri * q);
    drift = std::max(drift, (back.head<3>() - q.head<3>()).cwiseAbs().maxCoeff());
    exact_vs_linear =
        std::max(exact_vs_linear, (s.exact().strokes(p) - lin.strokes(p)).cwiseAbs().maxCoeff());
  }
  out.push_back(
      {"rounded_coefficients_round_trip_mm",
       "§3.2–3.3 position drift of a round trip with the report's rounded constants (virtual-axis corners)",
       drift,
       {}});
  out.push_back(
      {"exact_minus_linear_strokes_max_mm",
       "exact mechanism − linear model, largest stroke difference at the corners of the virtual axes",
       m_to_mm(exact_vs_linear),
       {}});

  // The exact model linearised at the alignment position against the linear model.
  const Jacobian J = s.exact().jacobian(Pose{});
  const auto& M = lin.inverse_matrix();
  double rel = 0.0;
  for (int j = 0; j < 5; ++j) {
    const double scale = M.col(j).cwiseAbs().maxCoeff();
    for (int i = 0; i < 5; ++i) rel = std::max(rel, std::abs(J(i, j) - M(i, j)) / scale);
  }
  out.push_back(
      {"linearised_exact_vs_linear_relative",
       "largest relative difference, exact model's Jacobian at alignment vs the linear inverse matrix",
       rel,
       {}});

  const FeedTable table = feed_table(s, FeedTableOptions{kFeedTheta, deg_to_rad(10.0)});
  out.push_back({"feed_tables_position_disagreement_mm",
                 "tables 1 and 2 (4°, every 10°): largest position disagreement",
                 m_to_mm(table.position_disagreement),
                 {}});
  out.push_back({"feed_tables_angle_disagreement_deg",
                 "tables 1 and 2 (4°, every 10°): largest angle disagreement",
                 rad_to_deg(table.angle_disagreement),
                 {}});
  out.push_back(
      {"feed_table_exact_minus_report_max_mm",
       "4° feed circle: exact rotation and mechanism − report's formula and linear model, largest stroke",
       m_to_mm(table.max_exact_difference),
       {}});
  return out;
}

}  // namespace dishmotion::subreflector
