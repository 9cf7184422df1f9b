#include "dishmotion/xy/sky_map.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <limits>

#include "dishmotion/core/error.hpp"

namespace dishmotion::xy {

void check_grid(const SkyGrid& g) {
  for (double v : {g.az_step, g.el_step, g.el_min, g.el_max}) require_finite("sky grid", v);
  if (!(g.az_step > 0 && g.el_step > 0))
    throw InputError(fmt::format("sky grid: steps must be > 0 (az {} deg, el {} deg)",
                                 units::rad_to_deg(g.az_step), units::rad_to_deg(g.el_step)));
  const Range sky{0.0, units::kPi / 2};
  require_within("el_min", g.el_min, sky, units::Quantity::kAngle, "range");
  require_within("el_max", g.el_max, sky, units::Quantity::kAngle, "range");
  if (g.el_min > g.el_max) throw InputError("sky grid: el_min must not exceed el_max");
  // 10 million directions (0.03° over the hemisphere) is a 0.3 GB map: the most a map is allowed to be.
  const double na = static_cast<double>(checked_count(
      "sky grid azimuths", 2.0 * units::kPi / g.az_step + 1e-9, 360000, "360° over the azimuth step"));
  const double ne =
      static_cast<double>(checked_count("sky grid elevations", (g.el_max - g.el_min) / g.el_step + 1e-9 + 1,
                                        90001, "the elevation span over its step, plus one"));
  (void)checked_count("sky grid directions", na * ne, 10'000'000, "azimuths times elevations");
}

std::vector<AxisRateSample> axis_rate_curve(const ActuatorTriangle& t, int samples) {
  if (samples < 2 || samples > 100000)
    throw InputError(fmt::format("axis rate curve: {} samples must lie in [2, 100000]", samples));
  const Range r = t.angle_range();
  std::vector<AxisRateSample> out;
  out.reserve(static_cast<std::size_t>(samples));
  for (int k = 1; k <= samples; ++k) {
    const double a = r.lower + (r.upper - r.lower) * k / (samples + 1.0);
    out.push_back({t.length(a), a, 1.0 / t.rate(a)});
  }
  return out;
}

EncoderRequirement encoder_resolution(const XyMount& mount, double spec, const SkyGrid& grid) {
  require_finite("pointing specification", spec);
  if (!(spec > 0)) throw InputError("pointing specification must be > 0");
  EncoderRequirement r;
  r.x_resolution = r.y_resolution = std::numeric_limits<double>::infinity();
  const auto& d = mount.description();
  for_each_direction(mount, grid, false, [&](double az, double el, PointStatus st, const XyPoint& p) {
    if (st != PointStatus::kOk || !d.x_stroke.contains(p.x) || !d.y_stroke.contains(p.y)) return;
    const double rx = spec * std::abs(p.dx_dalpha) / p.cos_beta;
    const double ry = spec * std::abs(p.dy_dbeta);
    if (rx < r.x_resolution) {
      r.x_resolution = rx;
      r.x_worst_azimuth = az;
      r.x_worst_elevation = el;
    }
    if (ry < r.y_resolution) {
      r.y_resolution = ry;
      r.y_worst_azimuth = az;
      r.y_worst_elevation = el;
    }
  });
  return r;
}

ReachableSky reachable_sky(const XyMount& mount, const SkyGrid& grid) {
  ReachableSky out;
  const auto& d = mount.description();
  double total = 0.0, reached = 0.0;
  out.full_coverage_elevation = grid.el_min;
  out.reachable.reserve(static_cast<std::size_t>(grid.az_count()) *
                        static_cast<std::size_t>(grid.el_count()));
  for_each_direction(mount, grid, false, [&](double, double el, PointStatus st, const XyPoint& p) {
    // A keyhole (two points of the horizon) has no α: it is not reachable, and is left out of the coverage.
    bool ok = false;
    if (st == PointStatus::kOk) ok = d.x_stroke.contains(p.x) && d.y_stroke.contains(p.y);
    const double w = std::cos(el);  // solid-angle weight of the row
    total += w;
    if (ok)
      reached += w;
    else if (st != PointStatus::kKeyhole)
      out.full_coverage_elevation = std::max(out.full_coverage_elevation, el);
    out.reachable.push_back(ok ? 1.0f : 0.0f);
  });
  out.fraction = total > 0 ? reached / total : 0.0;
  return out;
}

}  // namespace dishmotion::xy
