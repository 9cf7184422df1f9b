#pragma once
/// @file
/// A configured subreflector (or any parallel positioner): its exact mechanism, the report's linear model
/// where one applies, its limits and its pivots. This is the checked interface: every input and every result
/// is checked against the limits (spec subreflector.md §7), and a value outside them is a LimitError that
/// names the value and the limit. Nothing is clamped.
///
/// Actuator readings are A = A0 + ΔA: the stroke ΔA from the alignment position plus the reading A0 there
/// (the "home" reading, zero by default). Stroke limits apply to A.

#include <Eigen/Core>
#include <array>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "dishmotion/core/error.hpp"
#include "dishmotion/core/range.hpp"
#include "dishmotion/subreflector/linear_model.hpp"
#include "dishmotion/subreflector/mechanism.hpp"
#include "dishmotion/subreflector/pose.hpp"

namespace dishmotion::subreflector {

/// Which kinematic model to use.
enum class Model {
  kLinear,  ///< the report's superposition model (linear_model.hpp)
  kExact,   ///< the mechanism as built (mechanism.hpp)
};
std::string_view model_name(Model m);  ///< "linear" or "exact"

/// Where angles of a requested pose are taken about.
enum class PivotChoice {
  kOrigin,  ///< O, the centre of the triangle (the pose as given)
  kFocus,   ///< the primary focus F = (0, 0, D): exact rigid rotation, or the report's formula with kLinear
};

/// One actuator's limits and home reading.
struct Actuator {
  std::string name;
  Range stroke;       ///< admissible readings A [m]
  double home = 0.0;  ///< A0, the reading in the alignment position [m]
};

/// Everything a Subreflector is made of, in SI units. Built by the configuration loader (config/) or by hand.
struct SubreflectorDescription {
  std::string name;
  std::string source;                           ///< where the numbers come from
  std::optional<LinearModelParameters> linear;  ///< the report's linear model, where it applies (five axes)
  MechanismDescription mechanism;
  std::vector<Actuator> actuators;      ///< in the mechanism's actuator order (stages, then legs)
  std::array<Range, 6> pose_limits{};   ///< x, y, z [m]; θx, θy, θz [rad] (only free ones are used)
  double focus_distance = 0.0;          ///< D: the primary focus is at (0, 0, D) [m]
  double vertex_circle_distance = 0.0;  ///< L_v: distance to the vertex-room feed circle [m]
};

/// The rounding allowance of the limit checks: a pose coordinate or a reading is refused only beyond its
/// limit by more than 1 nm (lengths) or 1 nrad (0.2 mas, angles). A pose on a limit gives readings that the
/// forward model turns back into a pose a few ulp away; without the allowance that pose, accepted going in,
/// could be refused coming back. 1 nm and 1 nrad are 10⁴ times the solver's residual and 10⁻⁴ of any encoder
/// step, and the printed readings (9 decimals of a mm) round well within them. A refusal names the limit
/// itself.
inline constexpr double kLengthAllowance = 1e-9;  ///< [m]
inline constexpr double kAngleAllowance = 1e-9;   ///< [rad]

class Subreflector {
 public:
  /// Throws ConfigError (at the file and line of the part, mechanism.origin) when the parts disagree
  /// (actuator names or counts, a linear model on a mechanism that is not five-axis, an empty or inverted
  /// range).
  explicit Subreflector(SubreflectorDescription description);

  const SubreflectorDescription& description() const { return d_; }
  const std::string& name() const { return d_.name; }
  const ExactModel& exact() const { return exact_; }
  bool has_linear() const { return linear_.has_value(); }
  /// Throws ConfigError (at the file and line of the part, mechanism.origin) if the configuration has no
  /// linear model.
  const LinearModel& linear() const;
  int axis_count() const { return exact_.axis_count(); }
  const std::vector<std::string>& actuator_names() const { return exact_.actuator_names(); }
  const std::vector<Dof>& dofs() const { return exact_.dofs(); }
  Eigen::Vector3d focus() const { return {0.0, 0.0, d_.focus_distance}; }

  /// The pose that points the mirror's axis by `request`'s angles about `pivot`, offset by its position
  /// (pivot.hpp). With kFocus, the exact rotation for kExact and the report's formula for kLinear.
  Pose resolve(const Pose& request, PivotChoice pivot, Model model) const;

  /// Checked inverse: pose → actuator readings A [m]. Throws InputError (NaN, a coordinate the mechanism does
  /// not have) or LimitError (pose outside the virtual-axis limits, reading outside a stroke limit).
  ActuatorVector inverse(const Pose& pose, Model model = Model::kExact) const;

  /// Checked inverse of `count` poses, given as free coordinates in dofs() order (axis_count() values each),
  /// into `readings` (axis_count() each) [m]. The same checks and results as inverse() (the exact model by
  /// ExactModel::strokes_many, to rounding); the first pose that fails throws inverse()'s error for it with
  /// "element <first_index + i>: " in front. The loop the Python module's inverse_many runs (first_index:
  /// where this chunk starts in the caller's array).
  void inverse_many(const double* poses, std::size_t count, double* readings, Model model = Model::kExact,
                    std::size_t first_index = 0) const;

  /// Checked forward: readings A [m] → pose. Throws as inverse() for bad readings, and LimitError when the
  /// converged pose is outside the virtual-axis limits. Non-convergence (exact model) is returned, not
  /// thrown.
  ForwardSolution forward(const ActuatorVector& readings, Model model = Model::kExact,
                          const Pose& initial = {}, const SolverOptions& options = {}) const;

  /// Throws unless the pose is finite, within the virtual-axis limits, and zero in the coordinates the
  /// mechanism does not have.
  void check_pose(const Pose& pose) const;
  /// Throws unless there is one finite reading per actuator, each within its stroke limit.
  void check_readings(const ActuatorVector& readings) const;

  /// What a model assumes, in words, for the header of an output (spec §4: the assumptions are stated with
  /// the result): "exact model: 2 stages, 3 legs of fixed pivots, guides hold x, y, …".
  std::string assumptions(Model model) const;

  /// Readings from strokes and back: A = A0 + ΔA.
  ActuatorVector readings_from_strokes(const ActuatorVector& strokes) const;
  ActuatorVector strokes_from_readings(const ActuatorVector& readings) const;

 private:
  SubreflectorDescription d_;
  ExactModel exact_;
  std::optional<LinearModel> linear_;
  std::array<Range, 6> pose_checked_{};                // pose_limits widened by the allowance
  std::array<Range, kMaxActuators> stroke_checked_{};  // strokes widened by the allowance
};

}  // namespace dishmotion::subreflector
