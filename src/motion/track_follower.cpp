#include "dishmotion/motion/track_follower.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "dishmotion/core/error.hpp"
#include "dishmotion/core/range.hpp"

namespace dishmotion::motion {

TrackFollower::TrackFollower(int axes, const Limits* limits, const Range* strokes, const double* start,
                             double t0, double period, double tolerance)
    : n_(axes), t_(t0), dt_(period), tol_(tolerance) {
  if (axes < 1 || axes > kMaxAxes)
    throw InputError(fmt::format("{} axes: a follower takes 1 to {}", axes, kMaxAxes));
  if (!(period > 0) || !std::isfinite(period) || !(tolerance >= 0) || !std::isfinite(t0))
    throw InputError(
        fmt::format("track follower: period {} s must be > 0, tolerance {} m >= 0, start time finite", period,
                    tolerance));
  for (int i = 0; i < axes; ++i) {
    const auto I = static_cast<std::size_t>(i);
    if (!(std::isfinite(limits[i].velocity) && limits[i].velocity > 0 &&
          std::isfinite(limits[i].acceleration) && limits[i].acceleration > 0))
      throw InputError(fmt::format("axis {}: velocity {} and acceleration {} must be finite and > 0", i + 1,
                                   limits[i].velocity, limits[i].acceleration));
    lim_[I] = limits[i];
    stroke_[I] = strokes[i];
    require_within(fmt::format("axis {} start", i + 1), start[i], strokes[i], units::Quantity::kLength,
                   "stroke limit");
    p_[I] = r_[I] = start[i];
  }
  // The start is the first program point.
  pt_[0] = t0;
  for (int i = 0; i < axes; ++i) pq_[0][static_cast<std::size_t>(i)] = start[i];
  count_ = 1;
}

void TrackFollower::push(double t, const double* target) {
  const double last = pt_[static_cast<std::size_t>((head_ + count_ - 1) % kRing)];
  if (!std::isfinite(t) || !(t > last))
    throw InputError(
        fmt::format("program point at t = {} s: must come after the previous one ({} s)", t, last));
  for (int i = 0; i < n_; ++i) {
    require_finite("program target", target[i]);
    // The message is built only on failure: no allocation in the control loop.
    if (!stroke_[static_cast<std::size_t>(i)].contains(target[i]))
      require_within(fmt::format("axis {} program target", i + 1), target[i],
                     stroke_[static_cast<std::size_t>(i)], units::Quantity::kLength, "stroke limit");
  }
  if (count_ == kRing) {
    if (seg_ == 0)
      throw InputError(
          fmt::format("program track: more than {} points ahead of the current time", kRing - 1));
    head_ = (head_ + 1) % kRing;
    --count_;
    --seg_;
  }
  const auto slot = static_cast<std::size_t>((head_ + count_) % kRing);
  pt_[slot] = t;
  for (int i = 0; i < n_; ++i) pq_[slot][static_cast<std::size_t>(i)] = target[i];
  ++count_;
}

void TrackFollower::reference_at(double t, double* r, double* rv) {
  auto time = [&](int k) { return pt_[static_cast<std::size_t>((head_ + k) % kRing)]; };
  auto point = [&](int k) -> const std::array<double, kMaxAxes>& {
    return pq_[static_cast<std::size_t>((head_ + k) % kRing)];
  };
  while (seg_ + 1 < count_ && t >= time(seg_ + 1)) ++seg_;
  starved_ = seg_ + 1 >= count_;
  const auto& a = point(seg_);
  if (starved_) {
    for (int i = 0; i < n_; ++i) r[i] = a[static_cast<std::size_t>(i)], rv[i] = 0.0;
    return;
  }
  const auto& b = point(seg_ + 1);
  const double t0 = time(seg_), h = time(seg_ + 1) - t0, u = std::max(0.0, t - t0);
  for (int i = 0; i < n_; ++i) {
    const auto I = static_cast<std::size_t>(i);
    rv[i] = (b[I] - a[I]) / h;
    r[i] = a[I] + rv[i] * u;
  }
}

const double* TrackFollower::step() {
  std::array<double, kMaxAxes> r{}, rv{};
  reference_at(t_, r.data(), rv.data());
  for (int i = 0; i < n_; ++i) {
    const auto I = static_cast<std::size_t>(i);
    const double A = lim_[I].acceleration, V = lim_[I].velocity;
    const double e = r[I] - p_[I], ae = std::abs(e);
    // The fastest closing speed from which the axis can still brake onto the reference in whole periods.
    const double half = 0.5 * A * dt_;
    const double closing = std::min(std::sqrt(half * half + 2.0 * A * ae) - half, ae / dt_);
    const double want = std::clamp(rv[I] + std::copysign(closing, e), -V, V);
    const double v = std::clamp(want, v_[I] - A * dt_, v_[I] + A * dt_);
    a_[I] = (v - v_[I]) / dt_;
    v_[I] = v;
    p_[I] += v * dt_;  // the speed is held over the period
    if (std::abs(v) >= V * (1 - 1e-12)) lag_[I].velocity_limited_time += dt_;
  }
  t_ += dt_;
  reference_at(t_, r_.data(), rv.data());
  for (int i = 0; i < n_; ++i) {
    const auto I = static_cast<std::size_t>(i);
    AxisLag& l = lag_[I];
    const double lag = std::abs(r_[I] - p_[I]);
    if (lag > l.max_lag) l.max_lag = lag, l.time_of_max_lag = t_;
    if (lag > tol_) {
      l.time_beyond_tolerance += dt_;
      if (l.first_beyond_tolerance < 0) l.first_beyond_tolerance = t_;
    }
    l.final_lag = lag;
  }
  return p_.data();
}

FollowResult follow(int axes, const std::vector<double>& times, const std::vector<double>& targets,
                    const Limits* limits, const Range* strokes, double period, double tolerance,
                    double settle) {
  if (times.empty() || targets.size() != times.size() * static_cast<std::size_t>(axes))
    throw InputError(fmt::format("program track: {} times and {} targets for {} axes", times.size(),
                                 targets.size(), axes));
  if (!(settle >= 0) || !std::isfinite(settle))
    throw InputError(fmt::format("settle = {} s: must be >= 0", settle));
  // Every point is checked before anything moves.
  for (std::size_t k = 0; k < times.size(); ++k)
    for (int i = 0; i < axes; ++i) {
      const double q = targets[k * static_cast<std::size_t>(axes) + static_cast<std::size_t>(i)];
      if (!strokes[i].contains(q))  // the name is built only for the message
        require_within(fmt::format("axis {} program target at t = {} s", i + 1, times[k]), q, strokes[i],
                       units::Quantity::kLength, "stroke limit");
    }
  TrackFollower f(axes, limits, strokes, targets.data(), times[0], period, tolerance);
  FollowResult out;
  const double end = times.back() + settle;
  const std::size_t steps =
      checked_count("follower periods", std::ceil((end - times[0]) / period) + 1, 1'000'000,
                    "the track's duration over the control period, plus one") -
      1;
  out.samples.reserve(steps + 1);
  std::size_t next = 1;
  auto record = [&] {
    FollowSample s;
    s.time = f.time();
    for (int i = 0; i < axes; ++i) {
      const auto I = static_cast<std::size_t>(i);
      s.reference[I] = f.reference(i);
      s.position[I] = f.position()[i];
      s.velocity[I] = f.velocity()[i];
      s.lag[I] = f.lag(i);
    }
    out.samples.push_back(s);
  };
  record();
  for (std::size_t k = 0; k < steps; ++k) {
    // Stream the points as a controller receives them: each once the one before it is within a period.
    while (next < times.size() && times[next - 1] <= f.time() + period) {
      f.push(times[next], &targets[next * static_cast<std::size_t>(axes)]);
      ++next;
    }
    f.step();
    record();
  }
  for (int i = 0; i < axes; ++i) {
    out.lag.push_back(f.report(i));
    if (f.report(i).first_beyond_tolerance >= 0) out.within_tolerance = false;
  }
  return out;
}

}  // namespace dishmotion::motion
