#pragma once
/// @file
/// An XY mount driven by two linear actuators (spec xy-mount.md §2-3; D. Bock 2000, eqs. 3-4).
///
/// Sky angles: azimuth A from North through East, elevation E, in [rad]; the pointing vector in
/// (East, North, Up) is (cos E·sin A, cos E·cos A, sin E).
///
/// Axes: the lower axis angle α tilts the pointing in the vertical plane through u₁, the upper axis angle β
/// towards u₂, so the pointing is u₂·sin β + u₁·cos β·sin α + Up·cos β·cos α. With the lower axis E–W
/// (XYEW, the RPA's "pseudo-declination" lower axis) u₁ = North, u₂ = East: β = asin(sin A·cos E),
/// α = atan2(cos A·cos E, sin E). With the lower axis N–S (XYNS) u₁ = East, u₂ = North. `alpha_sign` and
/// `beta_sign` reverse an axis (observatories differ). The zenith is regular; the "keyholes" are the horizon
/// points ±u₂ (XYEW: A = 90°, 270°, E = 0), where α is undefined.
///
/// Each triangle admits only axis angles with angle + C in [θ_min, π] (RPA x axis: α in [−72.6°, 107.4°]);
/// directions beyond are outside the axes (PointStatus, LimitError), not folded back.
///
/// Everything is computed from the pointing vector: the lengths and all eight partials need only sin and cos
/// of A and E, square roots and divisions (no inverse trigonometry), which is what makes a full-sky map
/// cheap.

#include <array>
#include <cmath>
#include <cstdint>
#include <string>

#include "dishmotion/core/error.hpp"
#include "dishmotion/core/range.hpp"
#include "dishmotion/core/units.hpp"
#include "dishmotion/xy/actuator_triangle.hpp"

namespace dishmotion::xy {

/// Which way the lower axis runs.
enum class Orientation {
  kEastWest,    ///< XYEW: lower axis E–W, α tilts North–South, β East–West (the RPA)
  kNorthSouth,  ///< XYNS: lower axis N–S, α tilts East–West, β North–South
};

struct XyMountDescription {
  std::string name;
  std::string source;
  TriangleParameters lower;  ///< the x actuator, which sets α [m, rad]
  TriangleParameters upper;  ///< the y actuator, which sets β [m, rad]
  Orientation orientation = Orientation::kEastWest;
  int alpha_sign = +1;           ///< +1 or −1
  int beta_sign = +1;            ///< +1 or −1
  Range x_stroke;                ///< admissible x actuator lengths [m]
  Range y_stroke;                ///< admissible y actuator lengths [m]
  double max_speed_x = 0.0;      ///< [m/s]
  double max_speed_y = 0.0;      ///< [m/s]
  double elevation_limit = 0.0;  ///< lowest elevation for observing [rad]
  double keyhole_warning = 0.0;  ///< distance to a keyhole below which a track is flagged [rad]
  Origin origin;                 ///< file and lines of the parts ("axis:x", "axis:y", "limits"), for errors
};

/// Everything at one direction. Angles [rad], lengths [m], partials [rad/rad] and [m/rad].
struct XyPoint {
  double alpha = 0.0, beta = 0.0;  ///< axis angles (set only when asked for: they need atan2 and asin)
  double x = 0.0, y = 0.0;         ///< actuator lengths
  double dalpha_dA = 0.0, dalpha_dE = 0.0, dbeta_dA = 0.0, dbeta_dE = 0.0;
  double dx_dA = 0.0, dx_dE = 0.0, dy_dA = 0.0, dy_dE = 0.0;
  double dx_dalpha = 0.0, dy_dbeta = 0.0;  ///< actuator length per axis angle [m/rad]
  double cos_beta = 0.0;                   ///< cos β: the radius of the circle α turns the beam on
  double keyhole_distance = 0.0;           ///< angle to the nearest keyhole [rad] (set only with the angles)
};

/// Outcome of XyMount::evaluate at one direction.
enum class PointStatus : std::uint8_t {
  kOk = 0,
  kKeyhole,       ///< at a keyhole: α and the partials do not exist
  kOutsideAxisX,  ///< α outside the x triangle's range: no actuator length
  kOutsideAxisY,  ///< β outside the y triangle's range
};

class XyMount {
 public:
  /// Throws ConfigError, at the file and line of d.origin, for a triangle that cannot exist, signs not ±1, an
  /// empty stroke range, a speed ≤ 0 or limits outside [0, 90°].
  explicit XyMount(XyMountDescription d);

  const XyMountDescription& description() const { return d_; }
  const ActuatorTriangle& x_axis() const { return x_; }
  const ActuatorTriangle& y_axis() const { return y_; }

  /// Sky → axes, lengths and partials. Checked: throws InputError (not finite), LimitError (E outside
  /// [0, 90°], or a direction the triangles cannot reach) or SingularityError at a keyhole (never a NaN).
  /// Stroke limits are not applied here: see check_strokes().
  XyPoint inverse(double azimuth, double elevation) const;

  /// Actuator lengths [m] → (azimuth, elevation) [rad]. Azimuth in [0, 2π) (0 at the zenith, where it is
  /// undefined). Throws LimitError for a length outside its triangle's range.
  struct Sky {
    double azimuth = 0.0, elevation = 0.0;
  };
  Sky forward(double x, double y) const;

  /// Axes (α, β) [rad] → sky, and back.
  Sky sky_from_axes(double alpha, double beta) const;

  /// The two keyholes, the horizon points ±u₂ where α is undefined (see the file comment): XYEW azimuths
  /// 90° and 270°, XYNS 0° and 180°, elevation 0 [rad].
  std::array<Sky, 2> keyholes() const {
    const double a = d_.orientation == Orientation::kEastWest ? units::kPi / 2 : 0.0;
    return {Sky{a, 0.0}, Sky{a + units::kPi, 0.0}};
  }

  /// Throws LimitError naming the value and the limit if x or y is outside its stroke.
  void check_strokes(double x, double y) const;

  /// The unchecked kernel, from sin and cos of A and E. `with_angles` also computes α and β (atan2, asin).
  /// Fills `out` and returns kOk, or returns why it could not.
  PointStatus evaluate(double sin_A, double cos_A, double sin_E, double cos_E, bool with_angles,
                       XyPoint& out) const {
    const double nE = cos_E * sin_A, nN = cos_E * cos_A, nU = sin_E;
    const bool ew = d_.orientation == Orientation::kEastWest;
    const double n1 = ew ? nN : nE, n2 = ew ? nE : nN;
    // ∂n/∂A = (cos E·cos A, −cos E·sin A, 0), ∂n/∂E = (−sin E·sin A, −sin E·cos A, cos E) in (E, N, U).
    const double dnE_dA = nN, dnN_dA = -nE, dnE_dE = -sin_E * sin_A, dnN_dE = -sin_E * cos_A, dnU_dE = cos_E;
    const double dn1_dA = ew ? dnN_dA : dnE_dA, dn2_dA = ew ? dnE_dA : dnN_dA;
    const double dn1_dE = ew ? dnN_dE : dnE_dE, dn2_dE = ew ? dnE_dE : dnN_dE;
    const double cb2 = n1 * n1 + nU * nU;  // cos² β
    if (!(cb2 > kKeyholeCos2)) return PointStatus::kKeyhole;
    const double cb = std::sqrt(cb2);
    const double sa_s = n1 / cb, ca_s = nU / cb;  // sin, cos of the unsigned α
    const double sa = d_.alpha_sign * sa_s, sb = d_.beta_sign * n2;
    out.cos_beta = cb;
    if (with_angles) {
      out.alpha = std::atan2(sa, ca_s);
      out.beta = std::asin(sb);
      out.keyhole_distance = std::atan2(cb, std::abs(n2));
    }
    // β = s_b·asin(n₂): ∂β = s_b·∂n₂/cos β.  α = s_a·atan2(n₁, n_U): ∂α = s_a·(n_U·∂n₁ − n₁·∂n_U)/cos² β.
    out.dbeta_dA = d_.beta_sign * dn2_dA / cb;
    out.dbeta_dE = d_.beta_sign * dn2_dE / cb;
    out.dalpha_dA = d_.alpha_sign * (nU * dn1_dA) / cb2;
    out.dalpha_dE = d_.alpha_sign * (nU * dn1_dE - n1 * dnU_dE) / cb2;
    if (!x_.length_and_rate(ca_s, sa, out.x, out.dx_dalpha)) return PointStatus::kOutsideAxisX;
    if (!y_.length_and_rate(cb, sb, out.y, out.dy_dbeta)) return PointStatus::kOutsideAxisY;
    out.dx_dA = out.dx_dalpha * out.dalpha_dA;
    out.dx_dE = out.dx_dalpha * out.dalpha_dE;
    out.dy_dA = out.dy_dbeta * out.dbeta_dA;
    out.dy_dE = out.dy_dbeta * out.dbeta_dE;
    return PointStatus::kOk;
  }

 private:
  /// cos² β below which a direction counts as the keyhole (|β| within 1e-8 rad of 90°).
  static constexpr double kKeyholeCos2 = 1e-16;
  XyMountDescription d_;
  ActuatorTriangle x_, y_;
};

}  // namespace dishmotion::xy
