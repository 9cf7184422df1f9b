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

/// [rad/s] per [rpm] (revolutions per minute).
inline constexpr double kRadPerSecondPerRpm = 2.0 * kPi / 60.0;
/// [s] per [min].
inline constexpr double kSecondsPerMinute = 60.0;
/// [kg·m²] per [kg·cm²].
inline constexpr double kKgM2PerKgCm2 = 1e-4;

/// [Pa] per [hPa].
inline constexpr double kPascalPerHectopascal = 100.0;
/// [K] at 0 °C.
inline constexpr double kZeroCelsius = 273.15;
/// [K]: the reference ambient of motor ratings and of the library's defaults (20 °C).
inline constexpr double kStandardAmbient = kZeroCelsius + 20.0;
/// [rad]: the reference elevation of the library's defaults (45°, where the report's figures are given).
inline constexpr double kReferenceElevation = kPi / 4.0;
/// [rad] per [arcsec] and per [mas].
inline constexpr double kRadianPerArcsec = kRadianPerDegree / 3600.0;
inline constexpr double kRadianPerMas = kRadianPerArcsec / 1000.0;
/// [s] in a Julian year and in a day.
inline constexpr double kSecondsPerJulianYear = 365.25 * 86400.0;
inline constexpr double kSecondsPerDay = 86400.0;

constexpr double mm_to_m(double mm) { return mm * kMetrePerMillimetre; }
constexpr double m_to_mm(double m) { return m / kMetrePerMillimetre; }
constexpr double in_to_m(double in) { return in * kMetrePerInch; }
constexpr double m_to_in(double m) { return m / kMetrePerInch; }
constexpr double deg_to_rad(double deg) { return deg * kRadianPerDegree; }
constexpr double rad_to_deg(double rad) { return rad / kRadianPerDegree; }
constexpr double hpa_to_pa(double hpa) { return hpa * kPascalPerHectopascal; }
constexpr double pa_to_hpa(double pa) { return pa / kPascalPerHectopascal; }
constexpr double celsius_to_kelvin(double c) { return c + kZeroCelsius; }
constexpr double kelvin_to_celsius(double k) { return k - kZeroCelsius; }
constexpr double rpm_to_rad_s(double rpm) { return rpm * kRadPerSecondPerRpm; }
constexpr double rad_s_to_rpm(double w) { return w / kRadPerSecondPerRpm; }
constexpr double min_to_s(double min) { return min * kSecondsPerMinute; }
constexpr double s_to_min(double s) { return s / kSecondsPerMinute; }
constexpr double mas_to_rad(double mas) { return mas * kRadianPerMas; }
constexpr double rad_to_mas(double rad) { return rad / kRadianPerMas; }
/// Proper motion [mas/yr] (Julian year) to [rad/s].
constexpr double mas_per_year_to_rad_per_s(double v) { return mas_to_rad(v) / kSecondsPerJulianYear; }

/// What kind of quantity a value is, so that a message or a table can show it in the unit of the edge.
enum class Quantity {
  kLength,      ///< SI [m], shown in [mm]
  kAngle,       ///< SI [rad], shown in [deg]
  kLengthInch,  ///< SI [m], shown in [in] (the RPA's XY mount is dimensioned in inches)
};

/// The unit in which a quantity is shown at the edges: "mm", "deg" or "in".
constexpr const char* display_unit(Quantity q) {
  return q == Quantity::kLength ? "mm" : q == Quantity::kAngle ? "deg" : "in";
}
/// SI value to the unit of the edge (m → mm or in, rad → deg).
constexpr double to_display(Quantity q, double si) {
  return q == Quantity::kLength ? m_to_mm(si) : q == Quantity::kAngle ? rad_to_deg(si) : m_to_in(si);
}
/// Value in the unit of the edge to SI (mm or in → m, deg → rad).
constexpr double from_display(Quantity q, double v) {
  return q == Quantity::kLength ? mm_to_m(v) : q == Quantity::kAngle ? deg_to_rad(v) : in_to_m(v);
}

}  // namespace dishmotion::units
