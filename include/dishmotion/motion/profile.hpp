#pragma once
/// @file
/// Rest-to-rest motion profiles (spec operations.md, Motion): trapezoidal velocity (triangular when the move
/// is short) and jerk-limited (seven segments of constant jerk), time-optimal within the limits; and
/// multi-axis moves synchronised so that every axis starts and arrives together.
///
/// Synchronisation is exact and cheap: all axes follow one normalised profile s(t) from 0 to 1, axis i at
/// start_i + (target_i − start_i)·s(t), so the move is the straight line in actuator space; s's limits are
/// the tightest of V_i/|Δ_i|, A_i/|Δ_i|, J_i/|Δ_i|, so no axis exceeds its own. Units are the caller's (SI:
/// m, m/s, m/s², m/s³, s). Profiles are plain values, stored inline (no heap), and sampled in a few ns.

#include <array>
#include <limits>

namespace dishmotion::motion {

/// The most axes a synchronised move takes.
inline constexpr int kMaxAxes = 8;

namespace detail {
// 1/6 and 1/3 as constants: `x / 6` is a division (about 13 cycles of latency on the test machine's EPYC,
// on the planners' critical paths); `x * kSixth` a multiplication (rounded once more, ~1e-16 relative).
inline constexpr double kSixth = 1.0 / 6, kThird = 1.0 / 3;
}  // namespace detail

struct Limits {
  double velocity = 0.0;                                  ///< > 0
  double acceleration = 0.0;                              ///< > 0
  double jerk = std::numeric_limits<double>::infinity();  ///< > 0; infinite: trapezoidal
};

namespace detail {
[[noreturn]] void throw_bad_limits(const Limits& l);
}
/// Throws InputError unless the limits are positive and finite (the jerk may be infinite). Inline: the
/// planners check every axis's limits at every call.
inline void check_limits(const Limits& l) {
  // x − x == 0 is false for ±inf and NaN (no <cmath> here); the jerk may be +inf, never NaN.
  if (!(l.velocity > 0 && l.velocity - l.velocity == 0 && l.acceleration > 0 &&
        l.acceleration - l.acceleration == 0 && l.jerk > 0))
    detail::throw_bad_limits(l);
}

/// Position, velocity and acceleration at an instant.
struct State {
  double position = 0.0;
  double velocity = 0.0;
  double acceleration = 0.0;
};

/// A time-optimal rest-to-rest profile from 0 to `distance` ≥ 0 within `limits`.
class ScalarProfile {
 public:
  ScalarProfile() = default;
  /// Throws InputError unless distance ≥ 0 and the limits are positive (jerk may be infinite), all finite
  /// but the jerk.
  ScalarProfile(double distance, const Limits& limits);

  double distance() const { return distance_; }
  double duration() const { return t_[static_cast<std::size_t>(n_)]; }
  double peak_velocity() const { return peak_v_; }
  double peak_acceleration() const { return peak_a_; }
  /// At time t: before 0 the start, after duration() exactly `distance` at rest.
  State at(double t) const;

 private:
  double distance_ = 0.0, peak_v_ = 0.0, peak_a_ = 0.0;
  int n_ = 0;                  // segments
  std::array<double, 8> t_{};  // segment start times; t_[n_] = duration
  std::array<double, 7> j_{}, p0_{}, v0_{}, a0_{};
};

/// Several axes from `start` to `target`, synchronised (see the file comment).
class SynchronizedMove {
 public:
  SynchronizedMove() = default;
  /// `axes` ≤ kMaxAxes values in each array. Throws InputError for a non-finite position or bad limits.
  SynchronizedMove(int axes, const double* start, const double* target, const Limits* limits);

  int axes() const { return n_; }
  double duration() const { return s_.duration(); }
  /// Positions (and, if not null, velocities and accelerations) of every axis at time t; exactly the targets
  /// from duration() on.
  void sample(double t, double* position, double* velocity = nullptr, double* acceleration = nullptr) const;
  const ScalarProfile& normalized() const { return s_; }

 private:
  int n_ = 0;
  std::array<double, kMaxAxes> start_{}, target_{}, delta_{};
  ScalarProfile s_;
};

}  // namespace dishmotion::motion
