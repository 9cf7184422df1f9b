#include "dishmotion/motion/pose_move.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "dishmotion/core/error.hpp"

namespace dishmotion::motion {

using subreflector::ActuatorVector;
using subreflector::Dof;
using subreflector::Pose;

namespace {

Pose lerp(const Pose& a, const Pose& b, double s) {
  Pose p;
  for (int k = 0; k < 6; ++k)
    p[static_cast<Dof>(k)] = a[static_cast<Dof>(k)] + (b[static_cast<Dof>(k)] - a[static_cast<Dof>(k)]) * s;
  return p;
}

}  // namespace

PoseLineMove::PoseLineMove(const subreflector::Subreflector& s, subreflector::Model model, const Pose& from,
                           const Pose& to, const Limits* limits)
    : sub_(&s), model_(model), from_(from), to_(to) {
  const int n = s.axis_count();
  constexpr int m = kPathSamples;
  // Readings along the path; every one checked (throws with the value and the limit).
  std::array<ActuatorVector, m + 1> q;
  for (int k = 0; k <= m; ++k)
    q[static_cast<std::size_t>(k)] = s.inverse(lerp(from, to, double(k) / m), model);
  const double h = 1.0 / m;
  constexpr double inf = std::numeric_limits<double>::infinity();
  Limits ls{inf, inf, inf};
  bool moves = false;
  double v_s = inf;
  std::array<double, kMaxAxes> d1{}, d2{};
  for (int i = 0; i < n; ++i) {
    const Limits& l = limits[i];
    if (!(std::isfinite(l.velocity) && l.velocity > 0 && std::isfinite(l.acceleration) &&
          l.acceleration > 0 && l.jerk > 0))
      throw InputError(fmt::format("{}: velocity {}, acceleration {} and jerk {} must be > 0",
                                   s.actuator_names()[static_cast<std::size_t>(i)], l.velocity,
                                   l.acceleration, l.jerk));
    double m1 = 0, m2 = 0;
    for (int k = 0; k < m; ++k)
      m1 = std::max(m1,
                    std::abs(q[static_cast<std::size_t>(k + 1)][i] - q[static_cast<std::size_t>(k)][i]) / h);
    for (int k = 1; k < m; ++k)
      m2 = std::max(m2,
                    std::abs(q[static_cast<std::size_t>(k + 1)][i] - 2 * q[static_cast<std::size_t>(k)][i] +
                             q[static_cast<std::size_t>(k - 1)][i]) /
                        (h * h));
    d1[static_cast<std::size_t>(i)] = m1 * 1.01;
    d2[static_cast<std::size_t>(i)] = m2 * 1.01;
    if (m1 == 0.0) continue;
    moves = true;
    v_s = std::min(v_s, l.velocity / d1[static_cast<std::size_t>(i)]);
    // Leave at least half of the acceleration to s̈: q''·ṡ² ≤ A/2.
    if (d2[static_cast<std::size_t>(i)] > 0)
      v_s = std::min(v_s, std::sqrt(0.5 * l.acceleration / d2[static_cast<std::size_t>(i)]));
  }
  if (!moves) {
    s_ = ScalarProfile(0.0, Limits{1.0, 1.0});
    return;
  }
  ls.velocity = v_s;
  for (int i = 0; i < n; ++i) {
    const auto I = static_cast<std::size_t>(i);
    if (d1[I] == 0.0) continue;
    ls.acceleration = std::min(ls.acceleration, (limits[i].acceleration - d2[I] * v_s * v_s) / d1[I]);
  }
  for (int i = 0; i < n; ++i) {
    const auto I = static_cast<std::size_t>(i);
    if (d1[I] == 0.0 || std::isinf(limits[i].jerk)) continue;
    const double j = (limits[i].jerk - 3.0 * d2[I] * v_s * ls.acceleration) / d1[I];
    ls.jerk = std::min(ls.jerk, j > 0 ? j : 0.1 * limits[i].jerk / d1[I]);
  }
  s_ = ScalarProfile(1.0, ls);
}

Pose PoseLineMove::pose_at(double t) const {
  if (t >= s_.duration()) return to_;
  return lerp(from_, to_, s_.at(t).position);
}

ActuatorVector PoseLineMove::readings_at(double t) const { return sub_->inverse(pose_at(t), model_); }

}  // namespace dishmotion::motion
