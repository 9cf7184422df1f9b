#pragma once
/// @file
/// The one place where the units of the edges (millimetres, degrees, inches in configuration files, flags and
/// printed tables) are converted to the library's SI units (metres, radians) and back. Every key or flag that
/// carries a unit names it (`stroke_mm`, `--el-deg`); the library itself never sees anything but SI.

#include <numbers>

namespace dishmotion::units {

inline constexpr double kPi = std::numbers::pi;

/// [m] per [mm].
inline constexpr double kMetrePerMillimetre = 1e-3;
/// [m] per [in] (exact, by the 1959 international yard).
inline constexpr double kMetrePerInch = 0.0254;
/// [rad] per [deg].
inline constexpr double kRadianPerDegree = kPi / 180.0;

constexpr double mm_to_m(double mm) {
  return mm * kMetrePerMillimetre;
}
constexpr double m_to_mm(double m) {
  return m / kMetrePerMillimetre;
}
constexpr double in_to_m(double in) {
  return in * kMetrePerInch;
}
constexpr double m_to_in(double m) {
  return m / kMetrePerInch;
}
constexpr double deg_to_rad(double deg) {
  return deg * kRadianPerDegree;
}
constexpr double rad_to_deg(double rad) {
  return rad / kRadianPerDegree;
}

/// What kind of quantity a value is, so that a message or a table can show it in the unit of the edge.
enum class Quantity {
  kLength,  ///< SI [m], shown in [mm]
  kAngle,   ///< SI [rad], shown in [deg]
};

/// The unit in which a quantity is shown at the edges: "mm" or "deg".
constexpr const char* display_unit(Quantity q) {
  return q == Quantity::kLength ? "mm" : "deg";
}
/// SI value to the unit of the edge (m → mm, rad → deg).
constexpr double to_display(Quantity q, double si) {
  return q == Quantity::kLength ? m_to_mm(si) : rad_to_deg(si);
}
/// Value in the unit of the edge to SI (mm → m, deg → rad).
constexpr double from_display(Quantity q, double v) {
  return q == Quantity::kLength ? mm_to_m(v) : deg_to_rad(v);
}

}  // namespace dishmotion::units
