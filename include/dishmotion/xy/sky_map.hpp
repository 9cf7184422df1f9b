#pragma once
/// @file
/// The XY mount over the whole sky (spec xy-mount.md §3): lengths and partials on a grid of directions
/// (memo figures 2-4), the encoder resolution a pointing specification needs, and the sky reachable within
/// the actuators' strokes.

#include <cmath>
#include <vector>

#include "dishmotion/core/units.hpp"
#include "dishmotion/xy/xy_mount.hpp"

namespace dishmotion::xy {

/// A grid of directions: azimuth 0, step, … < 360°; elevation from `el_min` to `el_max` inclusive [rad].
struct SkyGrid {
  double az_step = units::deg_to_rad(1.0);
  double el_step = units::deg_to_rad(1.0);
  double el_min = 0.0;
  double el_max = units::kPi / 2;

  int az_count() const { return static_cast<int>(std::floor(2.0 * units::kPi / az_step + 1e-9)); }
  int el_count() const { return static_cast<int>(std::floor((el_max - el_min) / el_step + 1e-9)) + 1; }
};

/// Throws InputError unless the steps are positive and the elevations within [0, 90°], min ≤ max, and the
/// grid has at most 10 million directions.
void check_grid(const SkyGrid& grid);

/// One point of the memo's figure 3 (Bock 2000): the axis angle and the sky angle per unit actuator length at
/// an actuator length, for one triangle.
struct AxisRateSample {
  double length = 0.0;            ///< actuator length [m]
  double angle = 0.0;             ///< axis angle [rad]
  double angle_per_length = 0.0;  ///< dα/dx (or dβ/dy) [rad/m]
};
/// `samples` points (2 to 100 000) strictly inside the triangle's angle range, evenly in angle.
std::vector<AxisRateSample> axis_rate_curve(const ActuatorTriangle& t, int samples = 399);

/// Calls f(azimuth, elevation, status, point) for every direction of the grid, elevation outer, azimuth
/// inner. sin and cos of the grid angles are computed once per row and column, so the loop itself makes no
/// trigonometric call unless `with_angles`.
template <class F>
void for_each_direction(const XyMount& mount, const SkyGrid& grid, bool with_angles, F&& f) {
  check_grid(grid);
  const int na = grid.az_count(), ne = grid.el_count();
  std::vector<double> sin_a(static_cast<std::size_t>(na)), cos_a(static_cast<std::size_t>(na));
  for (int i = 0; i < na; ++i) {
    sin_a[static_cast<std::size_t>(i)] = std::sin(i * grid.az_step);
    cos_a[static_cast<std::size_t>(i)] = std::cos(i * grid.az_step);
  }
  XyPoint p;
  for (int j = 0; j < ne; ++j) {
    const double el = std::min(grid.el_min + j * grid.el_step, grid.el_max);
    const double se = std::sin(el), ce = std::cos(el);
    for (int i = 0; i < na; ++i) {
      const std::size_t k = static_cast<std::size_t>(i);
      const PointStatus st = mount.evaluate(sin_a[k], cos_a[k], se, ce, with_angles, p);
      f(i * grid.az_step, el, st, p);
    }
  }
}

/// The encoder resolution needed so that one count of either actuator moves the beam by at most `spec` [rad]
/// on the sky, everywhere on the grid (above its el_min). One count δx of the x actuator moves the beam by
/// cos β·δx/|dx/dα| (α turns the beam on a circle of radius cos β), one count δy by δy/|dy/dβ|.
struct EncoderRequirement {
  double x_resolution = 0.0;                              ///< largest admissible count of the x actuator [m]
  double y_resolution = 0.0;                              ///< [m]
  double x_worst_azimuth = 0.0, x_worst_elevation = 0.0;  ///< where the x requirement is set [rad]
  double y_worst_azimuth = 0.0, y_worst_elevation = 0.0;
};
/// Over the directions reachable within the strokes (elsewhere the mount cannot point). Throws InputError
/// unless spec > 0. Both are infinite when no direction of the grid is reachable.
EncoderRequirement encoder_resolution(const XyMount& mount, double spec, const SkyGrid& grid);

/// The sky reachable within the stroke limits.
struct ReachableSky {
  double fraction = 0.0;  ///< of the solid angle above the grid's el_min
  /// Every direction above this elevation is reachable [rad] (the grid's el_min when all of it is).
  double full_coverage_elevation = 0.0;
  std::vector<float> reachable;  ///< 1 or 0 per grid direction, elevation outer, azimuth inner
};
ReachableSky reachable_sky(const XyMount& mount, const SkyGrid& grid);

}  // namespace dishmotion::xy
