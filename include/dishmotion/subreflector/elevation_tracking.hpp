#pragma once
/// @file
/// Elevation tracking from measured data (spec subreflector.md §6): per receiver ("feed position"), each
/// actuator's position as a 4th-degree polynomial of the elevation, measured with a laser tracker; reading
/// the laser-tracker files; converting actuator polynomials to pose polynomials and back through the
/// kinematic model (by fitting, not by subtracting constants from coefficients); and the pivot distance that
/// the feed-to-feed differences imply.
///
/// Units: polynomials take the elevation in [rad] and give [m] (or [rad] for angles); the files' coefficients
/// (mm per degree^n) are converted on reading.

#include <array>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "dishmotion/subreflector/subreflector.hpp"

namespace dishmotion::subreflector {

/// p(E) = Σ c[n]·Eⁿ, E in [rad].
struct Polynomial {
  std::array<double, 5> c{};
  double operator()(double e) const { return c[0] + e * (c[1] + e * (c[2] + e * (c[3] + e * c[4]))); }
  /// dp/dE at E [rad] (per radian).
  double derivative(double e) const { return c[1] + e * (2 * c[2] + e * (3 * c[3] + e * 4 * c[4])); }
};

/// From coefficients in [mm/deg^n] (ascending) to SI [m/rad^n].
Polynomial polynomial_from_mm_per_deg(const std::array<double, 5>& mm_per_deg_n);
/// And back, for output.
std::array<double, 5> polynomial_to_mm_per_deg(const Polynomial& p);
/// A polynomial of a length [m/rad^n] or an angle [rad/rad^n] in the units of the edges: mm/deg^n or
/// deg/deg^n (the quantity says which).
std::array<double, 5> polynomial_to_display(const Polynomial& p, units::Quantity q);

/// One receiver's actuator positions as functions of elevation.
struct ReceiverTrack {
  std::string code;                 ///< "KQW", "P0", …
  std::string feed_position;        ///< "P0", … (Cassegrain) or empty
  std::string focus = "secondary";  ///< "secondary" (Cassegrain) or "primary"
  std::string description;
  std::vector<std::string> actuators;  ///< names, in the order of `polynomials`
  std::vector<Polynomial> polynomials;
};

/// Reads a laser-tracker file in the format of DISCOS's MedicinaAxisPositions.txt: a line with the feed
/// position ("P0"), then lines "Z1 = -0,0000000353*El°^4 + … + 10,478" (decimal commas; "El" with or without
/// the degree sign). Actuator names are mapped Z1 → AZ1, Z2 → AZ2, Z3 → AZ3, X → AX, Y → AY. Any line it
/// cannot read is a ConfigError "<source>:<line>: …".
std::vector<ReceiverTrack> parse_laser_tracker(std::string_view text, std::string_view source);
/// The same from a file (ConfigError "<path>:0: cannot open …" when it cannot be read).
std::vector<ReceiverTrack> load_laser_tracker_file(const std::string& path);

/// The inverse of parse_laser_tracker: the Cassegrain tracks in the laser-tracker format (decimal commas,
/// `El°^n`, highest power first, names AZ1 → Z1, AX → X), as other controllers read them. Coefficients are
/// written with 17 significant digits, so parsing the text gives back the same doubles to rounding.
std::string format_laser_tracker(const std::vector<ReceiverTrack>& tracks);

/// The readings of `track` at elevation `e` [rad], in the subreflector's actuator order. Throws InputError if
/// an actuator is missing, LimitError (via the Subreflector) for an elevation outside [0, 90°] or a reading
/// outside its stroke: refused, never clamped.
ActuatorVector readings_at(const Subreflector& s, const ReceiverTrack& track, double e);

/// Pose polynomials (x, y, z, θx, θy) fitted to the pose the model gives for the actuator polynomials at
/// `samples` elevations over [e_min, e_max]; `fit_error` is the largest misfit at the samples [m or rad].
/// The forward model may not converge at some elevation: an outcome, returned, that the caller must look at.
struct [[nodiscard]] PosePolynomials {
  std::array<Polynomial, 5> pose;   ///< x, y, z [m]; θx, θy [rad]
  double position_fit_error = 0.0;  ///< [m]
  double angle_fit_error = 0.0;     ///< [rad]
  bool converged = true;            ///< false: the forward model failed at `failed_elevation`; `pose` unset
  double failed_elevation = 0.0;    ///< [rad]
};
PosePolynomials to_pose_polynomials(const Subreflector& s, Model model, const ReceiverTrack& track,
                                    double e_min, double e_max, int samples = 91);

/// Back: actuator polynomials fitted to the inverse model of the pose polynomials; fit_error in [m].
ReceiverTrack to_actuator_polynomials(const Subreflector& s, Model model, const PosePolynomials& pose,
                                      const std::string& code, double e_min, double e_max, double* fit_error,
                                      int samples = 91);

/// The pivot distance D [m] implied by the differences between receivers at elevation `e`: pointing a feed by
/// rotating about a point on the axis at D shifts O by (−D·Δθy, D·Δθx). Least squares over all receivers
/// relative to their mean: jointly (both tilts), and per rotation axis (Δy against Δθx alone, Δx against Δθy
/// alone). If the feeds were placed by rotations about one point, the three agree within their residuals; a
/// difference between the θx and θy fits says that the two rotations have different pivots (or that the
/// feeds were placed by measurement, not by rotation).
struct PivotAxisFit {
  double distance = 0.0;     ///< [m]
  double residual = 0.0;     ///< rms misfit of the fitted component [m]
  double tilt_spread = 0.0;  ///< rms of the tilts about their mean [rad]
  /// One-sigma uncertainty of `distance` from the misfit: residual / tilt_spread [m].
  double uncertainty() const { return residual / tilt_spread; }
};
struct [[nodiscard]] PivotFit {
  PivotAxisFit joint;                   ///< both tilts
  std::optional<PivotAxisFit> theta_x;  ///< from Δy = D·Δθx; none when the receivers do not differ in θx
  std::optional<PivotAxisFit> theta_y;  ///< from Δx = −D·Δθy; none when they do not differ in θy
  int receivers = 0;
  bool converged = true;  ///< false: the forward model failed for `failed_receiver`
  std::string failed_receiver;
  /// The θx and θy fits agree within three times their combined uncertainty (false when either is missing):
  /// one pivot explains both tilts.
  bool per_axis_agree() const;
};
/// InputError with fewer than two receivers, or receivers that do not differ in tilt at all.
PivotFit fit_pivot_distance(const Subreflector& s, Model model, const std::vector<ReceiverTrack>& tracks,
                            double e);

}  // namespace dishmotion::subreflector
