#include "dishmotion/subreflector/feed_table.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "dishmotion/core/error.hpp"
#include "dishmotion/core/units.hpp"
#include "dishmotion/subreflector/pivot.hpp"

namespace dishmotion::subreflector {

FeedTable feed_table(const Subreflector& s, const FeedTableOptions& options) {
  require_finite("theta", options.theta);
  require_finite("step", options.step);
  if (!(options.step > 0.0) || options.step > 2.0 * units::kPi)
    throw InputError(fmt::format("step = {} deg: must lie in (0, 360] deg", units::rad_to_deg(options.step)));
  (void)s.linear();  // throws if there is none
  const double D = s.description().focus_distance;
  const Eigen::Vector3d F = s.focus();

  FeedTable table;
  table.options = options;
  // 0.01° over the circle is already finer than any table a report prints.
  const auto count = static_cast<int>(
      checked_count("feed table rows", 2.0 * units::kPi / options.step + 1e-9, 36000, "360° over the step"));
  for (int i = 0; i < count; ++i) {
    FeedRow row;
    row.phi = i * options.step;
    row.theta_x = options.theta * std::cos(row.phi);
    row.theta_y = options.theta * std::sin(row.phi);
    const Pose about_x{0, 0, 0, row.theta_x, 0, 0}, about_y{0, 0, 0, 0, row.theta_y, 0};
    const Pose about_xy{0, 0, 0, row.theta_x, row.theta_y, 0};
    // Table 2: the report's §3.5 pose through the linear inverse.
    const Pose report_pose = report_rotate_about_focus(about_xy, D);
    row.simple_x = s.inverse(report_rotate_about_focus(about_x, D), Model::kLinear);
    row.simple_y = s.inverse(report_rotate_about_focus(about_y, D), Model::kLinear);
    row.combined = s.inverse(report_pose, Model::kLinear);
    // Table 1: back through the direct equations.
    row.direct_pose = s.forward(row.combined, Model::kLinear).pose;
    row.simple_theta_x = s.forward(row.simple_x, Model::kLinear).pose.theta_x;
    row.simple_theta_y = s.forward(row.simple_y, Model::kLinear).pose.theta_y;
    // The exact method.
    row.exact_pose = rotate_about(about_xy, F);
    row.exact = s.inverse(row.exact_pose, Model::kExact);

    const double dp = (row.direct_pose.position() - report_pose.position()).cwiseAbs().maxCoeff();
    const double da = std::max(
        {std::abs(row.direct_pose.theta_x - row.theta_x), std::abs(row.direct_pose.theta_y - row.theta_y),
         std::abs(row.simple_theta_x - row.theta_x), std::abs(row.simple_theta_y - row.theta_y)});
    table.position_disagreement = std::max(table.position_disagreement, dp);
    table.angle_disagreement = std::max(table.angle_disagreement, da);
    table.max_exact_difference =
        std::max(table.max_exact_difference, (row.exact - row.combined).cwiseAbs().maxCoeff());
    table.rows.push_back(std::move(row));
  }
  return table;
}

}  // namespace dishmotion::subreflector
