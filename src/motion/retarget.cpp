#include "dishmotion/motion/retarget.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "dishmotion/core/error.hpp"

namespace dishmotion::motion {
namespace {

// A velocity change from (v, a) to (w, 0) within |a| ≤ A and jerk ±J, time-optimal: the acceleration goes to
// d·ap (jerk d·J from a), holds for th, and returns to zero (jerk −d·J). d is the sign of w − v_z, v_z the
// velocity once the acceleration is first brought to zero. Infinite J: the acceleration jumps to d·A.
struct Change {
  int d = 1;
  double ap = 0.0, t1 = 0.0, th = 0.0, t3 = 0.0;
  double time = 0.0, distance = 0.0;
};

inline Change change(double v, double a, double w, double A, double J) {
  Change c;
  if (std::isinf(J)) {
    c.d = w >= v ? 1 : -1;
    c.ap = A;
    c.th = std::abs(w - v) / A;
    c.time = c.th;
    c.distance = 0.5 * (v + w) * c.th;
    return c;
  }
  const double iJ = 1.0 / J;  // one division; the rest are products (this is the planner's inner loop)
  const double vz = v + 0.5 * a * std::abs(a) * iJ;
  c.d = w >= vz ? 1 : -1;
  const double d = c.d, ad = d * a, dv = d * (w - v), vd = d * v;
  const double ap2 = J * dv + 0.5 * ad * ad;
  double ap, th = 0.0;
  if (ap2 > A * A) {
    ap = A;
    th = std::max(0.0, (dv - (A * A - 0.5 * ad * ad) * iJ) / A);
  } else {
    ap = std::sqrt(std::max(0.0, ap2));
  }
  const double t1 = std::max(0.0, (ap - ad) * iJ), t3 = ap * iJ;
  c.ap = ap;
  c.t1 = t1;
  c.th = th;
  c.t3 = t3;
  const double v1 = vd + t1 * (ad + 0.5 * J * t1), v2 = v1 + ap * th;
  const double s = t1 * (vd + t1 * (0.5 * ad + J * t1 / 6)) + th * (v1 + 0.5 * ap * th) +
                   t3 * (v2 + t3 * (0.5 * ap - J * t3 / 6));
  c.time = t1 + th + t3;
  c.distance = d * s;
  return c;
}

// Illinois regula falsi for f(x) = 0 on [lo, hi] with f(lo), f(hi) of opposite signs (or one zero).
template <class F>
double solve(F&& f, double lo, double flo, double hi, double fhi, double tol) {
  if (flo == 0) return lo;
  if (fhi == 0) return hi;
  int side = 0;
  double x = lo;
  for (int it = 0; it < 80; ++it) {
    x = (lo * fhi - hi * flo) / (fhi - flo);
    if (!(x > std::min(lo, hi) && x < std::max(lo, hi))) x = 0.5 * (lo + hi);
    const double fx = f(x);
    if (std::abs(fx) <= tol || std::abs(hi - lo) <= 1e-15 * (std::abs(lo) + std::abs(hi))) return x;
    if ((fx > 0) == (fhi > 0)) {
      hi = x;
      fhi = fx;
      if (side == -1) flo *= 0.5;
      side = -1;
    } else {
      lo = x;
      flo = fx;
      if (side == 1) fhi *= 0.5;
      side = 1;
    }
  }
  return x;
}

}  // namespace

// The axis in the frame of its target: relative velocity v, acceleration a, distance to go delta.
struct detail::Problem {
  double v = 0.0, a = 0.0, delta = 0.0;
  double A = 0.0, J = 0.0;
  double vlo = 0.0, vhi = 0.0;  // cruise velocities allowed (relative)
  // Time and distance of the two velocity changes through cruise velocity vc (no cruise).
  void eval(double vc, double& time, double& distance) const {
    const Change c1 = change(v, a, vc, A, J);
    // To rest from (vc, 0): symmetric, so the distance is vc·t/2.
    const double w = std::abs(vc);
    double t3;
    if (std::isinf(J)) {
      t3 = w / A;
    } else {
      const double ap = std::sqrt(J * w);
      t3 = ap <= A ? 2 * ap / J : w / A + A / J;
    }
    time = c1.time + t3;
    distance = c1.distance + 0.5 * vc * t3;
  }
  double distance(double vc) const {
    double t, d;
    eval(vc, t, d);
    return d;
  }
  double time(double vc) const {
    double t, d;
    eval(vc, t, d);
    return t;
  }
};

namespace {

constexpr double kTolerance = 1e-13;  // [m] of distance: the target is met to this, then exactly

// Time-optimal cruise velocity and cruise time.
void time_optimal(const detail::Problem& p, double& vc, double& cruise) {
  const double vz = std::isinf(p.J) ? p.v : p.v + p.a * std::abs(p.a) / (2 * p.J);
  const double hi = std::max(vz, 0.0), lo = std::min(vz, 0.0);
  const double vhi = std::max(p.vhi, hi), vlo = std::min(p.vlo, lo);
  auto f = [&](double x) { return p.distance(x) - p.delta; };
  cruise = 0.0;
  const double fhi = f(hi);
  if (fhi <= 0) {
    const double fl = f(vhi);
    if (fl <= 0) {
      vc = vhi;
      cruise = -fl / vhi;
      return;
    }
    vc = solve(f, hi, fhi, vhi, fl, kTolerance);
    return;
  }
  const double flo = f(lo);
  if (flo >= 0) {
    const double fl = f(vlo);
    if (fl >= 0) {
      vc = vlo;
      cruise = fl / -vlo;
      return;
    }
    vc = solve(f, vlo, fl, lo, flo, kTolerance);
    return;
  }
  vc = solve(f, lo, flo, hi, fhi, kTolerance);  // the band between the nearest stop and rest (see the header)
}

detail::Problem problem(const State& from, double target, double target_velocity, const Limits& l) {
  check_limits(l);
  if (!std::isfinite(from.position) || !std::isfinite(from.velocity) || !std::isfinite(from.acceleration) ||
      !std::isfinite(target) || !std::isfinite(target_velocity))
    throw InputError(fmt::format("retarget: state ({}, {}, {}) and target ({}, {}) must be finite",
                                 from.position, from.velocity, from.acceleration, target, target_velocity));
  if (std::abs(from.acceleration) > l.acceleration * (1 + 1e-9))
    throw InputError(
        fmt::format("retarget: acceleration {} is beyond its limit {}", from.acceleration, l.acceleration));
  if (!(std::abs(target_velocity) < l.velocity))
    throw InputError(fmt::format("retarget: target velocity {} must be below the velocity limit {}",
                                 target_velocity, l.velocity));
  detail::Problem p;
  p.v = from.velocity - target_velocity;
  p.a = std::isinf(l.jerk) ? 0.0 : std::clamp(from.acceleration, -l.acceleration, l.acceleration);
  p.delta = target - from.position;
  p.A = l.acceleration;
  p.J = l.jerk;
  p.vhi = l.velocity - target_velocity;
  p.vlo = -l.velocity - target_velocity;
  return p;
}

}  // namespace

void StateProfile::build(const detail::Problem& p, double vc, double cruise_time, double wait) {
  cruise_ = vc;
  const Change c1 = change(p.v, p.a, vc, p.A, p.J), c3 = change(vc, 0.0, 0.0, p.A, p.J);
  // Relative frame r = x − v_f·t: integrate the segments exactly from r(0) = x(0).
  n_ = 0;
  State s{from_.position, p.v, p.a};
  double t = 0.0;
  auto add = [&](double dur, double jerk, double acc) {
    if (!(dur > 0)) return;
    const auto k = static_cast<std::size_t>(n_++);
    s.acceleration = acc;
    t_[k] = t;
    j_[k] = jerk;
    s_[k] = s;
    s.position += dur * (s.velocity + dur * (acc / 2 + dur * jerk / 6));
    s.velocity += dur * (acc + dur * jerk / 2);
    t += dur;
  };
  const double J = std::isinf(p.J) ? 0.0 : p.J;
  add(c1.t1, c1.d * J, p.a);
  add(c1.th, 0.0, c1.d * c1.ap);
  add(c1.t3, -c1.d * J, c1.d * c1.ap);
  s.velocity = vc;  // exact at the junction
  add(cruise_time, 0.0, 0.0);
  add(c3.t1, c3.d * J, 0.0);
  add(c3.th, 0.0, c3.d * c3.ap);
  add(c3.t3, -c3.d * J, c3.d * c3.ap);
  add(wait, 0.0, 0.0);
  t_[static_cast<std::size_t>(n_)] = t;
}

StateProfile::StateProfile(const State& from, double target, double target_velocity, const Limits& l)
    : from_(from), limits_(l), target_(target), target_velocity_(target_velocity) {
  const detail::Problem p = problem(from, target, target_velocity, l);
  double vc = 0, cruise = 0;
  time_optimal(p, vc, cruise);
  build(p, vc, cruise, 0.0);
}

StateProfile::StateProfile(const State& from, double target, double target_velocity, const Limits& l,
                           double duration)
    : StateProfile(from, target, target_velocity, l) {
  retime(duration);
}

StateProfile StateProfile::stop(const State& from, const Limits& l) {
  const detail::Problem p = problem(from, from.position, 0.0, l);
  return StateProfile(from, from.position + change(p.v, p.a, 0.0, p.A, p.J).distance, 0.0, l);
}

void StateProfile::retime(double duration) {
  const double tmin = this->duration();
  if (!(duration > tmin + 1e-12) || !std::isfinite(duration)) return;
  const detail::Problem p = problem(from_, target_, target_velocity_, limits_);
  const double vc = cruise_;
  // Cruise at the v in [0, vc] where D(v) + v·(T − t(v)) = Δ.
  auto F = [&](double x) {
    double t, d;
    p.eval(x, t, d);
    return x * (duration - t) - (p.delta - d);
  };
  const double f0 = F(0.0), fc = vc * (duration - tmin);
  if (f0 == 0 || (f0 > 0) != (fc > 0)) {
    const double x = solve(F, 0.0, f0, vc, fc, kTolerance);
    double tx, dx;
    p.eval(x, tx, dx);
    const double rest = duration - tx;
    if (rest >= -1e-12 && std::abs(x * rest - (p.delta - dx)) <= 1e-9) {
      build(p, x, std::max(0.0, rest), 0.0);
      return;
    }
  }
  arrives_ = false;
  t_[static_cast<std::size_t>(n_)] = duration;  // waits on the target, moving with it
  if (n_ < 9) {
    // A last segment at rest relative to the target, from where the profile ends.
    const auto k = static_cast<std::size_t>(n_);
    s_[k] = State{target_, 0.0, 0.0};
    j_[k] = 0.0;
    t_[k] = tmin;
    ++n_;
    t_[static_cast<std::size_t>(n_)] = duration;
  }
}

State StateProfile::at(double t) const {
  const double T = duration();
  if (t >= T || n_ == 0) return {target_ + target_velocity_ * t, target_velocity_, 0.0};
  if (t < 0) t = 0;
  int k = 0;
  while (k + 1 < n_ && t >= t_[static_cast<std::size_t>(k + 1)]) ++k;
  const auto K = static_cast<std::size_t>(k);
  const State& s = s_[K];
  const double j = j_[K], d = t - t_[K];
  return {s.position + d * (s.velocity + d * (s.acceleration / 2 + d * j / 6)) + target_velocity_ * t,
          s.velocity + d * (s.acceleration + d * j / 2) + target_velocity_, s.acceleration + d * j};
}

Retarget::Retarget(int axes, const State* from, const double* target, const double* target_velocity,
                   const Limits* limits, bool synchronize) {
  if (axes < 1 || axes > kMaxAxes)
    throw InputError(fmt::format("retarget: {} axes: must be 1 to {}", axes, kMaxAxes));
  n_ = axes;
  for (int i = 0; i < n_; ++i) {
    const auto I = static_cast<std::size_t>(i);
    try {
      p_[I] = StateProfile(from[i], target[i], target_velocity ? target_velocity[i] : 0.0, limits[i]);
    } catch (const InputError& e) {
      throw InputError(fmt::format("axis {}: {}", i, e.what()));
    }
    duration_ = std::max(duration_, p_[I].duration());
  }
  synchronized_ = synchronize;
  if (!synchronize) return;
  for (int i = 0; i < n_; ++i) {
    const auto I = static_cast<std::size_t>(i);
    if (p_[I].duration() < duration_ - 1e-12) {
      p_[I].retime(duration_);
      synchronized_ = synchronized_ && p_[I].arrives();
    }
  }
}

void Retarget::sample(double t, double* position, double* velocity, double* acceleration) const {
  for (int i = 0; i < n_; ++i) {
    const State s = p_[static_cast<std::size_t>(i)].at(t);
    position[i] = s.position;
    if (velocity) velocity[i] = s.velocity;
    if (acceleration) acceleration[i] = s.acceleration;
  }
}

}  // namespace dishmotion::motion
