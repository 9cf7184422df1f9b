#pragma once
/// @file
/// Profiles from a moving state (spec service.md §2, "supersede without a jump"): one axis from any position,
/// velocity and acceleration to a target that is at rest or moving at a constant velocity (a program-track
/// point), jerk-limited, within the velocity, acceleration and jerk limits; and several axes retargeted
/// together so that they arrive at the same time.
///
/// Method. A moving target x(t) = p_f + v_f·t is a target at rest in the frame that moves with it; there the
/// axis's velocity limits are the asymmetric [−V − v_f, V − v_f]. In that frame the time-optimal profile is,
/// in order:
///
/// 1. **The forced braking**, for a state that must pass a velocity limit: its velocity is beyond it, or will
///    be once its acceleration is brought to zero at the jerk limit (v_z = v + a·|a|/2J beyond it; a program
///    track's frame gives such states when the target's velocity changes). The jerk goes towards the limit's
///    inside (the acceleration held at ∓A once there) until the velocity is back at the limit: the one
///    profile that is above the limit for no longer than the jerk and acceleration force, since every other
///    is farther above it at every instant. (A jerk limit too small for the acceleration, A²/2J beyond the
///    velocity range, can make the braked state pass the other limit: it is braked again, at most 8 times.)
///    From then on the velocity stays within the limits.
/// 2. **Through a cruise velocity v_c**: a velocity change to (v_c, 0) (at most three segments of constant
///    jerk ±J, the middle one at ±A), a cruise only at a velocity limit, and the change from (v_c, 0) to rest
///    (three more). The distance covered without a cruise, D(v_c), increases in v_c outside the band below;
///    the profile solves D(v_c) = Δ, or cruises at the limit when Δ is beyond D(±V).
/// 3. **The band**: from a decelerating state (acceleration against the velocity, v_z of the velocity's sign)
///    to a target between its nearest stop and the stop after the acceleration first reaches zero, the
///    optimum never reaches zero acceleration before it stops: a pulse of jerk towards zero acceleration for
///    τ ≤ |a|/J, then the nearest stop from there (τ solved so that it ends on the target).
///
/// The per-axis time is the optimum: `test_retarget_reference.cpp` checks it to 1e-9 relative on a million
/// random problems over wide limits against a reference that enumerates the jerk structures of a
/// time-optimal profile and solves each for its switching times, sharing none of this case analysis.
///
/// Synchronisation: every axis arrives at a common time T, the longest of their minimum times unless that
/// falls in an axis's gap. A faster axis cruises at the x where D(x) + x·(T − t(x)) = Δ (t(x) the time of
/// its two velocity changes), between its time-optimal v_c and zero. An axis in the band has no such profile
/// between its optimum and the duration of the profile through the x* where D(x*) = Δ (its gap): T is moved
/// to the end of the gap (and past another axis's gap that it then falls into). When no profile of T exists
/// for an axis even so, it takes its time-optimal profile and waits, moving with the target, and
/// `synchronized()` says so (none in the tests' 50 000 seven-axis cases over wide limits).
///
/// Solving (retarget.cpp). Where both velocity changes reach A (a cruise fast enough), t is linear and D
/// quadratic in v_c, so both equations are quadratics: the time-optimal plan of nearly every axis and the
/// stretched one of about 40 % are closed forms. A stretched cruise too slow for that is solved with the
/// peak accelerations fixed, again a quadratic, from peaks just below the bang-bang's at an estimate of the
/// solution: a profile a little softer than the bang-bang's, within the limits, arriving at T (its cruise
/// differs from the bang-bang's by at most 0.02 % of the velocity limit, 1 % when the first change slows
/// the axis, in the tests' 100 000 random cases).
/// The rest (about 2 %, and every infinite-jerk case) is root finding: Newton's method with D's analytic
/// derivative for the time-optimal plan, Halley's with the second derivative for the stretched one, kept
/// inside a bracket; the band's τ by regula falsi (Illinois). The target is met to 1e-13 m, or to 1e-10 of
/// the move's scale (|Δ| + v²/A) for short moves, then exactly.
///
/// Several axes (Retarget) are planned in eight lanes at once where the closed forms settle them: the
/// time-optimal plan (after one phase of the forced braking where needed) on the closed piece or cruising at
/// the velocity limit, and the stretch's closed piece or first fixed-peaks solve (also for an axis whose
/// time-optimal plan was found one by one), in loops the compiler vectorises, built for AVX2 and AVX-512 and
/// chosen at run time by what the processor supports (`detail::lanes_isa`; without AVX2, one axis at a time).
/// The other axes go on one by one, through the same functions and the same decisions as a single
/// StateProfile (`test_retarget.cpp` checks both, under every instruction set the processor has).
///
/// A state whose acceleration is beyond its limit (|a_0| > A) or target velocity at or beyond it
/// (|v_f| ≥ V) is an InputError; a velocity beyond the limit is allowed (step 1). Profiles are plain values
/// (no heap). Times for seven axes: README, "Performance" (bench_motion.cpp). Units are the caller's (SI:
/// m, m/s, m/s², m/s³, s).
#include <array>

#include "dishmotion/motion/profile.hpp"

namespace dishmotion::motion {
namespace detail {
struct Problem;
struct Change;
/// The forced braking's segments at most (two per limit passed: a jerk phase and a hold), and a profile's:
/// the braking, seven segments, and one waiting on the target.
inline constexpr int kMaxBrakeSegments = 16, kMaxSegments = kMaxBrakeSegments + 8;
/// For the tests: the time and distance of the two velocity changes from `from` (relative to a target moving
/// at `target_velocity`) through the relative cruise velocity vc and back to rest, and their first and
/// second derivatives in vc, which the planner's Newton and Halley steps use.
void change_pair(const State& from, double target_velocity, const Limits& limits, double vc, double& time,
                 double& distance, double& dtime, double& ddistance, double& d2time, double& d2distance);
/// How a cruise velocity was found (see the file comment).
enum class Method { none, closed, fixed_up, fixed_down, root_finding };
struct AxisPlan {
  double cruise_velocity = 0.0, duration = 0.0;  // relative to the target
  Method method = Method::none;                  // none: no profile of that duration (the optimum kept)
};
/// For the tests: one axis's time-optimal plan, or the one stretched to `duration` when that is longer, by
/// the closed forms where they apply (`closed_forms`) or by root finding alone.
AxisPlan plan_axis(const State& from, double target, double target_velocity, const Limits& limits,
                   double duration, bool closed_forms);
/// The instruction set Retarget's vectorised pass runs with (retarget.cpp): the best the processor supports
/// unless the tests chose another. `use_lanes_isa` takes the one asked for, or the best supported if that is
/// lower, and returns it.
enum class LanesIsa { baseline, avx2, avx512 };
LanesIsa lanes_isa();
LanesIsa use_lanes_isa(LanesIsa isa);
}  // namespace detail

/// One axis's profile: up to seven segments of constant jerk, then the target's constant velocity.
class Retarget;

class StateProfile {
 public:
  StateProfile() { t_[0] = 0.0; }
  /// Copies the segments in use only: the rest of the arrays is neither initialised nor read (a planner
  /// builds eight profiles per call, and zeroing their 3.6 KB took a quarter of its time).
  StateProfile(const StateProfile& o) { *this = o; }
  StateProfile& operator=(const StateProfile& o);
  /// Time-optimal from `from` to the moving target p(t) = target + target_velocity·t (t from now), within
  /// `limits` (jerk finite or infinite). Throws InputError for a non-finite value, bad limits,
  /// |from.acceleration| > limits.acceleration or |target_velocity| ≥ limits.velocity.
  StateProfile(const State& from, double target, double target_velocity, const Limits& limits);
  /// The same, arriving at `duration` (≥ the minimum: otherwise the minimum). `arrives()` false when no
  /// profile of that duration exists (the time-optimal one is taken).
  StateProfile(const State& from, double target, double target_velocity, const Limits& limits,
               double duration);
  double duration() const { return t_[static_cast<std::size_t>(n_)]; }
  /// Cruise velocity [relative to the target].
  double cruise_velocity() const { return cruise_; }
  bool arrives() const { return arrives_; }
  /// At time t from the start: the start state before 0; exactly on the moving target from duration() on.
  State at(double t) const;
  /// The time-optimal stop from `from`: to rest where the jerk and acceleration limits first allow.
  static StateProfile stop(const State& from, const Limits& limits);
  /// The same motion stretched to arrive at `duration` (see the second constructor).
  void retime(double duration);

 private:
  friend class Retarget;
  void init(const State& from, double target, double target_velocity, const Limits& limits) {
    from_ = from, target_ = target, target_velocity_ = target_velocity, limits_ = limits;
  }
  /// `closed`: vc lies on the problem's closed-form piece (the changes are written down, not solved);
  /// `changes`: the two velocity changes given.
  void build(const detail::Problem& p, double vc, double cruise_time, bool closed = false,
             const detail::Change* changes = nullptr);
  /// The band's profile (the problem's τ): a pulse, then the nearest stop.
  void build_band(const detail::Problem& p);
  /// The time-optimal profile: the band's, or through cruise velocity vc.
  void build_optimal(const detail::Problem& p, double vc, double cruise_time, bool closed);
  /// The segments of a plan (see retarget.cpp): the forced braking, then N segments.
  template <int N>
  void emit(const detail::Problem& p, const double* dur, const double* jerk, const double* acc, int junction,
            double junction_v);
  std::size_t emit_braking(const detail::Problem& p, double& x, double& v, double& t);
  /// The profile of a stretched cruise x found by `m` (not none), its cruise time and, for fixed peaks, its
  /// two velocity changes.
  void build_stretched(const detail::Problem& p, detail::Method m, double x, double cruise,
                       const detail::Change* changes);
  /// No profile of `duration` exists: the time-optimal one (built, of duration tmin), then waiting on the
  /// target until `duration`. arrives() false.
  void wait_on_target(double tmin, double duration);
  State from_{};
  Limits limits_{};
  int n_ = 0;
  struct Start {  // as State, without default member initialisers (see the copy constructor)
    double position, velocity, acceleration;
  };
  // The forced braking, seven segments, and one more (at rest on the target) for a profile that arrives
  // early and waits.
  std::array<double, detail::kMaxSegments + 1> t_;  // segment start times; t_[n_] = duration
  std::array<double, detail::kMaxSegments> j_;
  std::array<Start, detail::kMaxSegments> s_;  // state at the start of each segment, in the target's frame
  double target_ = 0.0, target_velocity_ = 0.0, cruise_ = 0.0;
  bool arrives_ = true, band_ = false;
};

/// Several axes retargeted together (see the file comment). ≤ kMaxAxes axes.
class Retarget {
 public:
  Retarget() = default;
  /// `target_velocity` may be null (targets at rest). Throws InputError as StateProfile does, naming the axis
  /// index. `synchronize` false: each axis on its own time-optimal profile (following a track, where every
  /// period brings a new target, arriving together buys nothing).
  Retarget(int axes, const State* from, const double* target, const double* target_velocity,
           const Limits* limits, bool synchronize = true);
  int axes() const { return n_; }
  double duration() const { return duration_; }
  /// Whether every axis arrives at duration(), not only the slowest.
  bool synchronized() const { return synchronized_; }
  const StateProfile& axis(int i) const { return p_[static_cast<std::size_t>(i)]; }
  void sample(double t, double* position, double* velocity = nullptr, double* acceleration = nullptr) const;

 private:
  int n_ = 0;
  double duration_ = 0.0;
  bool synchronized_ = true;
  std::array<StateProfile, kMaxAxes> p_;
};

}  // namespace dishmotion::motion
