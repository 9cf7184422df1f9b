#pragma once
/// @file
/// Viscous friction of an actuator (report IRA 260/98 vol. 4 §2.2-2.3; spec drives.md §1): the torque at the
/// motor shaft as the second-degree polynomial of best fit to a measured curve, T_v(ω) = c0 + c1·ω + c2·ω²,
/// and its change with the oil temperature through a viscosity–temperature law.
///
/// The measured curve is motor current against motor speed at a known oil temperature; the torque is K_t·I.
/// Temperature: ASTM D341 (Walther): log10(log10(ν + 0.7)) = A − B·log10(T), T in kelvin, ν in mm²/s, fitted
/// from two viscosities (for example 200 mm²/s at 40 °C and 2200 mm²/s at 0 °C, report §2.2). ASSUMPTION,
/// adjustable: the speed-dependent terms (c1, c2) scale as (ν(T)/ν(T_ref))^n with n = `viscosity_exponent`
/// (1: friction follows viscosity); c0, the breakaway and Coulomb part, does not change.

#include <string>
#include <vector>

#include "dishmotion/core/units.hpp"

namespace dishmotion::drives {

/// ASTM D341 viscosity–temperature law. Viscosities in [m²/s], temperatures in [K].
class ViscosityLaw {
 public:
  /// Fitted through two points; throws InputError unless both are positive, finite and distinct, and the
  /// viscosity falls as the temperature rises.
  ViscosityLaw(double t1, double nu1, double t2, double nu2);
  double viscosity(double temperature) const;  ///< [m²/s]
  double A() const { return A_; }
  double B() const { return B_; }

 private:
  double A_ = 0.0, B_ = 0.0;
};

/// T_v(ω) = c0 + c1·ω + c2·ω² [N·m], ω the motor speed [rad/s] (|ω|: friction opposes the motion).
struct ViscousFriction {
  double c0 = 0.0;                                         ///< [N·m]
  double c1 = 0.0;                                         ///< [N·m·s/rad]
  double c2 = 0.0;                                         ///< [N·m·s²/rad²]
  double reference_temperature = units::kStandardAmbient;  ///< oil temperature of the measurement [K]

  double torque(double speed) const {
    const double w = speed < 0 ? -speed : speed;
    return c0 + (c1 + c2 * w) * w;
  }
};

/// How friction changes with the oil temperature.
struct FrictionTemperatureModel {
  ViscosityLaw viscosity{
      units::celsius_to_kelvin(40.0), 200e-6, units::celsius_to_kelvin(0.0),
      2200e-6};  ///< the report's worm-gear oil by default (200 mm²/s at 40 °C, 2200 at 0 °C)
  double viscosity_exponent = 1.0;  ///< n ≥ 0 (1: the speed terms follow viscosity)
};

/// The friction at oil temperature `temperature` [K].
ViscousFriction at_temperature(const ViscousFriction& f, const FrictionTemperatureModel& m,
                               double temperature);

/// A measured point: motor speed [rad/s] and motor current [A].
struct FrictionSample {
  double speed = 0.0;
  double current = 0.0;
};

/// The fit and its quality.
struct FrictionFit {
  ViscousFriction friction;
  int samples = 0;
  double rms_residual = 0.0;  ///< [N·m]
  double max_residual = 0.0;  ///< [N·m]
  double r_squared = 0.0;
  double condition = 0.0;  ///< condition number of the least-squares problem (large: speeds too few or alike)
};

/// Least squares of K_t·I against (1, |ω|, ω²). Throws InputError for fewer than 3 samples, a non-finite
/// value, K_t ≤ 0, or speeds that cannot determine three coefficients (fewer than 3 distinct |ω|).
FrictionFit fit_friction(const std::vector<FrictionSample>& samples, double torque_constant,
                         double oil_temperature);

/// Reads "speed_rpm,current_a" rows (a header line and '#' comments allowed); errors name the line.
std::vector<FrictionSample> parse_friction_csv(const std::string& text, const std::string& source);
std::vector<FrictionSample> read_friction_csv_file(const std::string& path);

}  // namespace dishmotion::drives
