#pragma once
/// @file
/// The exact kinematic model of a positioner as it is built (spec subreflector.md §4): a chain of prismatic
/// stages carrying a carriage, and on the carriage a parallel stage of straight legs, each between a pivot on
/// the carriage and a ball joint on the mirror. Guides hold the degrees of freedom that no leg fixes.
///
/// - Medicina: stages AX along x and AY along (0, cos δ, −sin δ); three Z legs to the triangle; guides hold
/// the
///   mirror origin's x and y relative to the carriage; θz is not free.
/// - Hexapod: no stages, no guides, six legs, θx, θy, θz all free.
///
/// Conventions. The carriage frame is the alignment frame translated by Σ qₖ·uₖ (qₖ the stage strokes, uₖ the
/// stage directions). A leg's stroke is the change of its length from the alignment position. The mirror's
/// rotation is R = Rx(θx)·Ry(θy)·Rz(θz). A guide holds one coordinate (x, y or z of the alignment frame) of a
/// point fixed in the mirror, relative to the carriage, at its value in the alignment position.
///
/// Actuator order: stages, then legs. Degree-of-freedom order: x, y, z, then the free rotations in the order
/// θx, θy, θz. Counts: stages = guides, and legs = 3 − guides + free rotations, so actuators = degrees of
/// freedom.
///
/// The model is constant after construction; strokes() and solve() allocate nothing (all vectors and matrices
/// are at most 6×6 and stored inline), so they can run inside a control loop.

#include <Eigen/Core>
#include <array>
#include <string>
#include <vector>

#include "dishmotion/core/error.hpp"
#include "dishmotion/subreflector/pose.hpp"

namespace dishmotion::subreflector {

/// A prismatic stage: the carriage moves by the stroke along `direction`.
struct Stage {
  std::string name;
  Eigen::Vector3d direction{1, 0, 0};  ///< unit vector in the alignment frame; positive stroke moves along it
};

/// A leg of variable length between a carriage pivot and a mirror joint.
struct Leg {
  std::string name;
  Eigen::Vector3d pivot{0, 0, -1};  ///< pivot on the carriage, carriage frame [m]
  Eigen::Vector3d joint{0, 0, 0};   ///< ball joint on the mirror, mirror frame [m]
};

/// A guide: holds coordinate `axis` (0 = x, 1 = y, 2 = z, alignment frame) of the mirror point `point`
/// relative to the carriage.
struct Guide {
  int axis = 0;
  Eigen::Vector3d point{0, 0, 0};  ///< mirror frame [m]
};

/// What a mechanism is made of. Lengths in [m].
struct MechanismDescription {
  std::string name;
  std::vector<Stage> stages;
  std::vector<Guide> guides;
  std::vector<Leg> legs;
  std::array<bool, 3> free_rotations{true, true, false};  ///< θx, θy, θz
  Origin origin;  ///< file and lines of the parts ("stage:AX", "guide:1", "leg:Z1"), for errors
};

/// Options of the forward solver.
struct SolverOptions {
  /// Largest admissible stroke residual [m]: 1e-13 m = 1e-10 mm, which holds the pose error of the presets'
  /// mechanisms (|J⁻¹| ≲ 2) below 1e-9 mm and 1e-12 rad. Newton converges quadratically, so a tighter
  /// tolerance costs at most one more step.
  double tolerance = 1e-13;
  int max_iterations = 30;
};
/// Throws InputError unless 0 < tolerance ≤ 1e-3 m (a looser "convergence" would be no answer) and
/// 1 ≤ max_iterations ≤ 1000, naming the value and the range.
void check(const SolverOptions& options);

/// Outcome of the forward solve: the caller must look at `converged`.
struct [[nodiscard]] ForwardSolution {
  Pose pose;               ///< the last iterate (the answer when converged)
  int iterations = 0;      ///< Newton steps taken
  double residual = 0.0;   ///< max |strokes(pose) − strokes given| [m]
  bool converged = false;  ///< residual ≤ tolerance within max_iterations
};

class ExactModel {
 public:
  /// Validates the description; throws ConfigError (at the file and line of description.origin) naming what
  /// is inconsistent (counts, a stage direction that is not a unit vector, guides that the stages cannot
  /// satisfy, a leg of zero length, a mechanism that is singular in the alignment position).
  explicit ExactModel(MechanismDescription description);

  const MechanismDescription& description() const { return d_; }
  int axis_count() const { return n_; }
  /// Actuator names in order: stages, then legs.
  const std::vector<std::string>& actuator_names() const { return names_; }
  /// The free pose coordinates in order.
  const std::vector<Dof>& dofs() const { return dofs_; }
  /// Leg lengths in the alignment position [m], in leg order.
  const std::vector<double>& home_leg_lengths() const { return home_length_; }

  /// Inverse kinematics in closed form: strokes [m] from the pose. Coordinates that are not free (θz of a
  /// five-axis mechanism) are ignored. No checks: see Subreflector for the checked interface.
  ActuatorVector strokes(const Pose& pose) const;
  /// strokes() for `count` poses given as free coordinates in dofs() order (axis_count() values each),
  /// written to `strokes` (axis_count() each). The same equations as strokes(), laid out for a batch: for
  /// the layouts of the presets (two stages and three legs; six legs) a straight-line kernel with the
  /// mechanism's constants in flat arrays, about twice as fast per pose; other layouts fall back to
  /// strokes(). Agrees with strokes() to rounding (1e-16 m). No checks.
  void strokes_many(const double* poses, std::size_t count, double* strokes) const;
  /// ∂strokes/∂pose at `pose` (analytic): rows actuators, columns dofs(). Units [m/m], [m/rad].
  Jacobian jacobian(const Pose& pose) const;
  /// strokes() and jacobian() in one evaluation (what the solver uses).
  void evaluate(const Pose& pose, ActuatorVector& strokes, Jacobian& jacobian) const;

  /// Forward kinematics: the pose whose strokes are `strokes` [m], by Newton's method with the analytic
  /// Jacobian and a halving line search, started from `initial` (the alignment position by default, or the
  /// previous answer in a control loop). The stage strokes fix the carriage and, through the guides, the
  /// guided coordinates; Newton runs on the leg equations alone (3 × 3 for Medicina). From the alignment
  /// position the first step uses the precomputed Jacobian there. Converges in 3 to 5 steps from the
  /// alignment position over the whole stroke range of the presets.
  ForwardSolution solve(const ActuatorVector& strokes, const Pose& initial = {},
                        const SolverOptions& options = {}) const;

  /// Free pose coordinates as a vector, and back (the others are zero).
  PoseVector to_vector(const Pose& pose) const;
  Pose from_vector(const PoseVector& v) const;

 private:
  MechanismDescription d_;
  int n_ = 0;
  std::vector<std::string> names_;
  std::vector<Dof> dofs_;
  std::vector<double> home_length_;
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor, 3, 3> guide_solve_;  // (G·U)⁻¹
  Eigen::Matrix<double, 3, Eigen::Dynamic, Eigen::ColMajor, 3, 3> stage_dirs_;  // U (3 × stages)
  std::vector<double> guide_home_;  // guided coordinate of each guide point in the alignment position [m]
  Jacobian home_inverse_;  // J⁻¹ at the alignment position: Newton's first step from there is free

  // The kernel, for N free coordinates: strokes (and, if J is not null, the Jacobian, column-major N×N)
  // at the pose vector p. Fixed sizes let the compiler unroll everything.
  template <int N>
  void kernel(const double* p, double* strokes, double* J) const;
  // The forward solve works on the legs alone: the stage strokes fix the carriage, the guides then give the
  // guided position coordinates explicitly from the rotation, and the M = legs unknowns left (unguided
  // positions, then free rotations) are found by Newton on the M leg equations.
  template <int M>
  void leg_kernel(const double* u, const Eigen::Vector3d& carriage, double* leg_strokes, double* J) const;
  template <int M>
  ForwardSolution solve_m(const ActuatorVector& strokes, const Pose& initial,
                          const SolverOptions& options) const;
  std::vector<int> unguided_axes_;  // position axes (0, 1, 2) that no guide holds, in order

  // strokes_many's flat copy of the constants (stage directions, guides, legs).
  struct Flat {
    double dir[3][3] = {};   // stage k direction
    int guide_axis[3] = {};  // guide g's axis
    double guide_point[3][3] = {};
    double guide_home[3] = {};
    double solve[3][3] = {};  // guide_solve_(k, g)
    double joint[6][3] = {}, pivot[6][3] = {}, home[6] = {};
  } flat_;
  template <int NS, int NL, bool RZ>
  void batch(const double* poses, std::size_t count, double* strokes) const;
};

}  // namespace dishmotion::subreflector
