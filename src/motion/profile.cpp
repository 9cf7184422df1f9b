#include "dishmotion/motion/profile.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "dishmotion/core/error.hpp"

namespace dishmotion::motion {
void detail::throw_bad_limits(const Limits& l) {
  throw InputError(
      fmt::format("motion limits: velocity {}, acceleration {} and jerk {} must be > 0 (jerk may "
                  "be infinite)",
                  l.velocity, l.acceleration, l.jerk));
}

ScalarProfile::ScalarProfile(double distance, const Limits& l) : distance_(distance) {
  if (!std::isfinite(distance) || distance < 0)
    throw InputError(fmt::format("profile distance = {}: must be finite and >= 0", distance));
  check_limits(l);
  // Phases (duration, jerk) from rest to rest; accelerations as constants when the jerk is infinite.
  std::array<double, 7> dur{}, jerk{}, acc{};
  int n = 0;
  auto add = [&](double d, double j, double a) {
    if (d > 0) {
      dur[static_cast<std::size_t>(n)] = d;
      jerk[static_cast<std::size_t>(n)] = j;
      acc[static_cast<std::size_t>(n)] = a;
      ++n;
    }
  };
  const double V = l.velocity, A = l.acceleration, J = l.jerk;
  if (distance > 0) {
    if (std::isinf(J)) {
      // Trapezoid: accelerate to v in v/A, cruise, decelerate; triangular when D < V²/A.
      const double v = distance >= V * V / A ? V : std::sqrt(distance * A);
      const double ta = v / A, tc = (distance - v * ta) / v;
      peak_v_ = v;
      peak_a_ = A;
      add(ta, 0.0, A);
      add(tc, 0.0, 0.0);
      add(ta, 0.0, -A);
    } else {
      // Seven segments. Reaching speed v takes t = v/A + A/J with a plateau at A (v ≥ A²/J), or 2·√(v/J).
      auto accel_time = [&](double v) { return v >= A * A / J ? v / A + A / J : 2.0 * std::sqrt(v / J); };
      double v = V;
      if (distance < v * accel_time(v)) {
        v = 0.5 * A * (-A / J + std::sqrt(A * A / (J * J) + 4.0 * distance / A));  // v²/A + v·A/J = D
        // 2·v·√(v/J) = D, written so that D² does not underflow for the tiniest (subnormal) distances.
        if (v < A * A / J) v = std::pow(distance, 2.0 / 3.0) * std::cbrt(J / 4.0);
      }
      const double ap = v >= A * A / J ? A : std::sqrt(v * J);
      const double tj = ap / J, ta = v >= A * A / J ? v / A - A / J : 0.0;
      const double tc = std::max(0.0, (distance - v * accel_time(v)) / v);
      peak_v_ = v;
      peak_a_ = ap;
      add(tj, J, 0.0);
      add(ta, 0.0, ap);
      add(tj, -J, ap);
      add(tc, 0.0, 0.0);
      add(tj, -J, 0.0);
      add(ta, 0.0, -ap);
      add(tj, J, -ap);
    }
  }
  // Integrate the phases exactly into segment start states.
  n_ = n;
  double t = 0, p = 0, vv = 0;
  for (int k = 0; k < n; ++k) {
    const auto K = static_cast<std::size_t>(k);
    const double d = dur[K],
                 a = std::isinf(J) ? acc[K] : (k == 0 ? 0.0 : a0_[K - 1] + j_[K - 1] * dur[K - 1]);
    t_[K] = t;
    j_[K] = std::isinf(J) ? 0.0 : jerk[K];
    a0_[K] = std::isinf(J) ? acc[K] : (k == 0 ? 0.0 : a);
    p0_[K] = p;
    v0_[K] = vv;
    p += vv * d + a0_[K] * d * d / 2 + j_[K] * d * d * d * detail::kSixth;
    vv += a0_[K] * d + j_[K] * d * d / 2;
    t += d;
  }
  t_[static_cast<std::size_t>(n)] = t;
}

State ScalarProfile::at(double t) const {
  if (!(t > 0.0) || n_ == 0) return State{t > 0.0 ? distance_ : 0.0, 0.0, 0.0};
  if (t >= t_[static_cast<std::size_t>(n_)]) return State{distance_, 0.0, 0.0};
  int k = 0;
  while (k + 1 < n_ && t >= t_[static_cast<std::size_t>(k + 1)]) ++k;
  const auto K = static_cast<std::size_t>(k);
  const double u = t - t_[K], j = j_[K], a = a0_[K], v = v0_[K];
  return State{p0_[K] + u * (v + u * (a / 2 + u * j * detail::kSixth)), v + u * (a + u * j / 2), a + u * j};
}

SynchronizedMove::SynchronizedMove(int axes, const double* start, const double* target, const Limits* limits)
    : n_(axes) {
  if (axes < 1 || axes > kMaxAxes)
    throw InputError(fmt::format("{} axes: a move takes 1 to {}", axes, kMaxAxes));
  // The normalised path s ∈ [0, 1]: its limits are the tightest V_i/|Δ_i|, A_i/|Δ_i|, J_i/|Δ_i|.
  Limits s{std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(),
           std::numeric_limits<double>::infinity()};
  bool moves = false;
  for (int i = 0; i < axes; ++i) {
    const auto I = static_cast<std::size_t>(i);
    if (!std::isfinite(start[i]) || !std::isfinite(target[i]))
      throw InputError(
          fmt::format("axis {}: start {} and target {} must be finite", i + 1, start[i], target[i]));
    check_limits(limits[i]);
    start_[I] = start[i];
    target_[I] = target[i];
    delta_[I] = target[i] - start[i];
    const double d = std::abs(delta_[I]);
    if (d == 0.0) continue;
    moves = true;
    s.velocity = std::min(s.velocity, limits[i].velocity / d);
    s.acceleration = std::min(s.acceleration, limits[i].acceleration / d);
    s.jerk = std::min(s.jerk, limits[i].jerk / d);
  }
  s_ = moves ? ScalarProfile(1.0, s) : ScalarProfile(0.0, Limits{1.0, 1.0});
}

void SynchronizedMove::sample(double t, double* position, double* velocity, double* acceleration) const {
  const bool done = t >= s_.duration();
  const State st = s_.at(t);
  for (int i = 0; i < n_; ++i) {
    const auto I = static_cast<std::size_t>(i);
    position[i] = done ? target_[I] : start_[I] + delta_[I] * st.position;
    if (velocity) velocity[i] = delta_[I] * st.velocity;
    if (acceleration) acceleration[i] = delta_[I] * st.acceleration;
  }
}

}  // namespace dishmotion::motion
