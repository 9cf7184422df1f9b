#pragma once
/// @file
/// Following a program track (spec operations.md, Motion): the controller streams timestamped targets, one
/// every few hundred milliseconds, and the axes follow them within their speed and acceleration limits. Where
/// the limits do not allow it, the axes lag; the follower says where and by how much.
///
/// The reference between two program points is their straight line (position and its constant slope);
/// before the first point it is the first point, after the last the last (held, not extrapolated). Each
/// control period the follower advances every axis by the time-optimal rule for a double integrator: it
/// steers towards the speed that would close the gap to the moving reference while it can still brake,
/// v* = v_ref + sign(e)·min(√(2·A·|e|), |e|/dt), limits v* to ±V, and reaches it with at most A. Once locked
/// on a reference within the limits the lag is zero (to rounding); a step or a ramp faster than V shows as a
/// lag that the report records. Units are the caller's (SI: m, m/s, m/s², s). No heap: the program points
/// are kept in a fixed ring (the last kRing), as a controller does.

#include <array>
#include <vector>

#include "dishmotion/core/range.hpp"
#include "dishmotion/motion/profile.hpp"

namespace dishmotion::motion {

/// Per-axis lag figures over a run.
struct AxisLag {
  double max_lag = 0.0;                  ///< largest |reference − position| [m]
  double time_of_max_lag = 0.0;          ///< [s]
  double time_beyond_tolerance = 0.0;    ///< total time with |lag| > tolerance [s]
  double first_beyond_tolerance = -1.0;  ///< first such instant [s]; −1 if never
  double final_lag = 0.0;                ///< |lag| at the end [m]
  double velocity_limited_time = 0.0;    ///< time spent at the speed limit [s]
};

class TrackFollower {
 public:
  static constexpr int kRing = 16;

  TrackFollower() = default;
  /// `axes` ≤ kMaxAxes; `limits` (jerk unused) and `strokes` per axis; `start` positions at rest at time
  /// `t0`; control period `period` [s] > 0; `tolerance` [m] ≥ 0 for the lag report. Throws InputError for bad
  /// limits or a non-finite value, LimitError for a start outside its stroke.
  TrackFollower(int axes, const Limits* limits, const Range* strokes, const double* start, double t0,
                double period, double tolerance);

  /// A program point: targets for every axis at time t (after the previous point's). Checked before it is
  /// used: a target outside its stroke is a LimitError naming the value and the limit, a time not after the
  /// last point an InputError. The oldest point is dropped when the ring is full.
  void push(double t, const double* target);

  /// Advances one control period; returns the positions at the new time.
  const double* step();

  int axes() const { return n_; }
  double time() const { return t_; }
  const double* position() const { return p_.data(); }
  const double* velocity() const { return v_.data(); }
  const double* acceleration() const { return a_.data(); }
  /// The reference at the current time, and reference − position.
  double reference(int axis) const { return r_[static_cast<std::size_t>(axis)]; }
  double lag(int axis) const {
    return r_[static_cast<std::size_t>(axis)] - p_[static_cast<std::size_t>(axis)];
  }
  /// Lag figures since construction.
  const AxisLag& report(int axis) const { return lag_[static_cast<std::size_t>(axis)]; }
  /// True when the current time is past the last program point (the reference is being held).
  bool starved() const { return starved_; }

 private:
  void reference_at(double t, double* r, double* rv);

  int n_ = 0;
  double t_ = 0.0, dt_ = 0.0, tol_ = 0.0;
  std::array<Limits, kMaxAxes> lim_{};
  std::array<Range, kMaxAxes> stroke_{};
  std::array<double, kMaxAxes> p_{}, v_{}, a_{}, r_{};
  std::array<AxisLag, kMaxAxes> lag_{};
  // Ring of program points.
  std::array<double, kRing> pt_{};
  std::array<std::array<double, kMaxAxes>, kRing> pq_{};
  int head_ = 0, count_ = 0, seg_ = 0;  // seg_: index (0..count_-1, oldest first) of the current segment
  bool starved_ = false;
};

/// One instant of a followed track.
struct FollowSample {
  double time = 0.0;
  std::array<double, kMaxAxes> reference{}, position{}, velocity{}, lag{};
};

struct FollowResult {
  std::vector<FollowSample> samples;  ///< every control period
  std::vector<AxisLag> lag;           ///< per axis
  bool within_tolerance = true;       ///< no axis lagged beyond the tolerance
};

/// Follows a whole program track: `times` (increasing) and `targets` (times.size() × axes, row-major), from
/// rest at the first point, until `settle` seconds after the last one.
FollowResult follow(int axes, const std::vector<double>& times, const std::vector<double>& targets,
                    const Limits* limits, const Range* strokes, double period, double tolerance,
                    double settle = 0.0);

}  // namespace dishmotion::motion
