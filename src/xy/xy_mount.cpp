#include "dishmotion/xy/xy_mount.hpp"

#include <fmt/format.h>

#include <algorithm>

#include "dishmotion/core/error.hpp"
#include "dishmotion/core/units.hpp"

namespace dishmotion::xy {
namespace {

const char* orientation_name(Orientation o) { return o == Orientation::kEastWest ? "XYEW" : "XYNS"; }

// A triangle that cannot exist is a configuration error at the line of its axis.
ActuatorTriangle triangle(const XyMountDescription& d, const TriangleParameters& p, const char* name) {
  try {
    return ActuatorTriangle(p, name);
  } catch (const Error& e) {
    d.origin.fail(std::string("axis:") + name, fmt::format("XY mount '{}': {}", d.name, e.what()));
  }
}

}  // namespace

XyMount::XyMount(XyMountDescription d)
    : d_(std::move(d)), x_(triangle(d_, d_.lower, "x")), y_(triangle(d_, d_.upper, "y")) {
  if (std::abs(d_.alpha_sign) != 1 || std::abs(d_.beta_sign) != 1)
    d_.origin.fail("", fmt::format("XY mount '{}': alpha_sign and beta_sign must be +1 or -1", d_.name));
  for (const auto& [name, r] : {std::pair{"x", d_.x_stroke}, std::pair{"y", d_.y_stroke}})
    if (!(std::isfinite(r.lower) && std::isfinite(r.upper) && r.lower <= r.upper))
      d_.origin.fail(std::string("axis:") + name,
                     fmt::format("XY mount '{}': {} stroke is not an interval", d_.name, name));
  for (const auto& [name, v] : {std::pair{"x", d_.max_speed_x}, std::pair{"y", d_.max_speed_y}})
    if (!(v > 0 && std::isfinite(v)))
      d_.origin.fail(std::string("axis:") + name, fmt::format("XY mount '{}': {} speed {} in/s must be > 0",
                                                              d_.name, name, units::m_to_in(v)));
  if (!(d_.elevation_limit >= 0 && d_.elevation_limit <= units::kPi / 2) ||
      !(d_.keyhole_warning >= 0 && d_.keyhole_warning <= units::kPi / 2))
    d_.origin.fail(
        "limits",
        fmt::format("XY mount '{}': elevation limit {} deg and keyhole warning {} deg must "
                    "lie in [0, 90] deg",
                    d_.name, units::rad_to_deg(d_.elevation_limit), units::rad_to_deg(d_.keyhole_warning)));
}

XyPoint XyMount::inverse(double azimuth, double elevation) const {
  require_finite("az", azimuth);
  require_within("el", elevation, Range{0.0, units::kPi / 2}, units::Quantity::kAngle,
                 "range (above the horizon)");
  XyPoint p;
  const PointStatus st =
      evaluate(std::sin(azimuth), std::cos(azimuth), std::sin(elevation), std::cos(elevation), true, p);
  switch (st) {
    case PointStatus::kOk:
      return p;
    case PointStatus::kKeyhole:
      throw SingularityError(fmt::format(
          "az = {:.6g} deg, el = {:.6g} deg is a keyhole of the {} mount: the lower axis angle "
          "α is undefined there",
          units::rad_to_deg(azimuth), units::rad_to_deg(elevation), orientation_name(d_.orientation)));
    case PointStatus::kOutsideAxisX:
    case PointStatus::kOutsideAxisY: {
      const bool is_x = st == PointStatus::kOutsideAxisX;
      const ActuatorTriangle& t = is_x ? x_ : y_;
      const double angle = is_x ? p.alpha : p.beta;
      throw LimitError(
          fmt::format("az = {:.6g} deg, el = {:.6g} deg needs {} = {:.6g} deg, outside the {} "
                      "triangle's range [{:.6g}, {:.6g}] deg",
                      units::rad_to_deg(azimuth), units::rad_to_deg(elevation), is_x ? "α" : "β",
                      units::rad_to_deg(angle), t.name(), units::rad_to_deg(t.angle_range().lower),
                      units::rad_to_deg(t.angle_range().upper)),
          is_x ? "alpha" : "beta", angle, t.angle_range().lower, t.angle_range().upper);
    }
  }
  return p;
}

XyMount::Sky XyMount::sky_from_axes(double alpha, double beta) const {
  require_finite("alpha", alpha);
  require_finite("beta", beta);
  const double a = d_.alpha_sign * alpha, b = d_.beta_sign * beta;
  const double n2 = std::sin(b), n1 = std::cos(b) * std::sin(a), nU = std::cos(b) * std::cos(a);
  const bool ew = d_.orientation == Orientation::kEastWest;
  const double nE = ew ? n2 : n1, nN = ew ? n1 : n2;
  Sky s;
  s.elevation = std::atan2(nU, std::hypot(nE, nN));  // accurate near the zenith too
  s.azimuth = (nE == 0.0 && nN == 0.0) ? 0.0 : std::atan2(nE, nN);
  if (s.azimuth < 0.0) s.azimuth += 2.0 * units::kPi;
  return s;
}

XyMount::Sky XyMount::forward(double x, double y) const { return sky_from_axes(x_.angle(x), y_.angle(y)); }

void XyMount::check_strokes(double x, double y) const {
  require_within("x actuator length", x, d_.x_stroke, units::Quantity::kLengthInch, "stroke");
  require_within("y actuator length", y, d_.y_stroke, units::Quantity::kLengthInch, "stroke");
}

}  // namespace dishmotion::xy
