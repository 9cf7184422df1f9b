#include "dishmotion/motion/retarget.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>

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

// iA = 1/A, iJ = 1/J (0 for an infinite jerk): the planner's inner loop multiplies, never divides.
inline Change change(double v, double a, double w, double A, double J, double iA, double iJ) {
  Change c;
  if (std::isinf(J)) {
    c.d = w >= v ? 1 : -1;
    c.ap = A;
    c.th = std::abs(w - v) * iA;
    c.time = c.th;
    c.distance = 0.5 * (v + w) * c.th;
    return c;
  }
  const double vz = v + 0.5 * a * std::abs(a) * iJ;
  c.d = w >= vz ? 1 : -1;
  const double d = c.d, ad = d * a, dv = d * (w - v), vd = d * v;
  const double ap2 = J * dv + 0.5 * ad * ad;
  double ap, th = 0.0;
  if (ap2 > A * A) {
    ap = A;
    th = std::max(0.0, (dv - (A * A - 0.5 * ad * ad) * iJ) * iA);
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

// f(x) = 0 on the bracket [lo, hi] (f(lo), f(hi) of opposite signs, or one zero), by Newton's method with
// the analytic derivative, kept inside the bracket (a step that would leave it, or a flat derivative,
// bisects instead). `fdf(x, f, df)` gives f and f'. Quadratic near the root: 3 to 6 evaluations where the
// Illinois variant of regula falsi needed 10 to 20.
template <class F>
double solve(F&& fdf, double lo, double flo, double hi, double fhi, double tol) {
  if (flo == 0) return lo;
  if (fhi == 0) return hi;
  if (flo > 0) {  // orient: f(lo) < 0 < f(hi)
    std::swap(lo, hi);
    std::swap(flo, fhi);
  }
  double x = (lo * fhi - hi * flo) / (fhi - flo);  // the secant point to start
  if (!(x > std::min(lo, hi) && x < std::max(lo, hi))) x = 0.5 * (lo + hi);
  for (int it = 0; it < 100; ++it) {
    double f, df;
    fdf(x, f, df);
    if (std::abs(f) <= tol) return x;
    if (f < 0)
      lo = x;
    else
      hi = x;
    if (std::abs(hi - lo) <= 1e-15 * (std::abs(lo) + std::abs(hi))) return x;
    const double xn = x - f / df;
    x = (xn > std::min(lo, hi) && xn < std::max(lo, hi)) ? xn : 0.5 * (lo + hi);
  }
  return x;
}

}  // namespace

// The axis in the frame of its target: relative velocity v, acceleration a, distance to go delta.
struct detail::Problem {
  double v = 0.0, a = 0.0, delta = 0.0;
  double A = 0.0, J = 0.0, iA = 0.0, iJ = 0.0;  // iJ = 0 for an infinite jerk
  double vlo = 0.0, vhi = 0.0;                  // cruise velocities allowed (relative)
  // The last evaluation's first change, kept for build() (the solution is the last point evaluated).
  mutable Change last{};
  mutable double last_vc = std::numeric_limits<double>::quiet_NaN(), last_time = 0.0, last_distance = 0.0,
                 last_dtime = 0.0, last_ddistance = 0.0;
  // Time and distance of the two velocity changes through cruise velocity vc (no cruise), and their
  // derivatives in vc. The first change, (v, a) → (vc, 0) with peak acceleration ap and direction d, has
  // dT/dvc = d/ap and dD/dvc = (d·vc + ap²/2J)/ap (its hold lengthens by d/A per unit of vc when it reaches
  // A; otherwise its peak grows by d·J/2ap); the stop from (vc, 0), of time t3 and distance vc·t3/2, has
  // dt3/dvc = sign(vc)/ap3 and dD3/dvc = 0.75·t3 (not reaching A) or |vc|/A + A/2J (reaching it). Checked
  // against finite differences in test_retarget.cpp.
  void eval(double vc, double& time, double& distance, double& dtime, double& ddistance) const {
    if (vc == last_vc) {  // the root a solve returns is its last evaluation
      time = last_time, distance = last_distance, dtime = last_dtime, ddistance = last_ddistance;
      return;
    }
    const Change c1 = change(v, a, vc, A, J, iA, iJ);
    const double w = std::abs(vc), sg = vc >= 0 ? 1.0 : -1.0;
    double t3, dt3, dd3;
    if (std::isinf(J)) {
      t3 = w * iA;
      dt3 = sg * iA;
      dd3 = w * iA;
    } else {
      const double ap = std::sqrt(J * w);
      if (ap <= A) {
        t3 = 2 * ap * iJ;
        dt3 = ap > 0 ? sg / ap : 1e300;
        dd3 = 0.75 * t3;
      } else {
        t3 = w * iA + A * iJ;
        dt3 = sg * iA;
        dd3 = w * iA + 0.5 * A * iJ;
      }
    }
    time = c1.time + t3;
    distance = c1.distance + 0.5 * vc * t3;
    last = c1;
    last_vc = vc;
    last_time = time;
    const double ap1 = c1.ap > 0 ? c1.ap : 1e-300;
    const double i1 = 1.0 / ap1;
    dtime = c1.d * i1 + dt3;
    ddistance = (c1.d * vc + 0.5 * c1.ap * c1.ap * iJ) * i1 + dd3;
    last_distance = distance, last_dtime = dtime, last_ddistance = ddistance;
  }
  void eval(double vc, double& time, double& distance) const {
    double dt, dd;
    eval(vc, time, distance, dt, dd);
  }
  double distance(double vc) const {
    double t, d;
    eval(vc, t, d);
    return d;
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
  auto fdf = [&](double x, double& fx, double& dfx) {
    double t, dt;
    p.eval(x, t, fx, dt, dfx);
    fx -= p.delta;
  };
  cruise = 0.0;
  // A cruise at a velocity limit first (the common case of a long move: one evaluation). D increases on
  // [hi, vhi] and on [vlo, lo], so D(vhi) ≤ Δ implies D(hi) ≤ Δ, and D(vlo) ≥ Δ implies D(lo) ≥ Δ.
  double fvhi = std::numeric_limits<double>::quiet_NaN(), fvlo = fvhi;
  if (p.delta >= 0) {
    fvhi = f(vhi);
    if (fvhi <= 0) {
      vc = vhi;
      cruise = -fvhi / vhi;
      return;
    }
  } else {
    fvlo = f(vlo);
    if (fvlo >= 0) {
      vc = vlo;
      cruise = fvlo / -vlo;
      return;
    }
  }
  const double fhi = f(hi);
  if (fhi <= 0) {
    const double fl = std::isnan(fvhi) ? f(vhi) : fvhi;
    if (fl <= 0) {
      vc = vhi;
      cruise = -fl / vhi;
      return;
    }
    vc = solve(fdf, hi, fhi, vhi, fl, kTolerance);
    return;
  }
  const double flo = f(lo);
  if (flo >= 0) {
    const double fl = std::isnan(fvlo) ? f(vlo) : fvlo;
    if (fl >= 0) {
      vc = vlo;
      cruise = fl / -vlo;
      return;
    }
    vc = solve(fdf, vlo, fl, lo, flo, kTolerance);
    return;
  }
  vc = solve(fdf, lo, flo, hi, fhi,
             kTolerance);  // the band between the nearest stop and rest (see the header)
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
  p.iA = 1.0 / l.acceleration;
  p.iJ = std::isinf(l.jerk) ? 0.0 : 1.0 / l.jerk;
  p.vhi = l.velocity - target_velocity;
  p.vlo = -l.velocity - target_velocity;
  return p;
}

}  // namespace

void detail::change_pair(const State& from, double target_velocity, const Limits& limits, double vc,
                         double& time, double& distance, double& dtime, double& ddistance) {
  problem(from, from.position, target_velocity, limits).eval(vc, time, distance, dtime, ddistance);
}

void StateProfile::build(const detail::Problem& p, double vc, double cruise_time, double wait) {
  cruise_ = vc;
  const Change c1 = vc == p.last_vc ? p.last : change(p.v, p.a, vc, p.A, p.J, p.iA, p.iJ);
  const Change c3 = change(vc, 0.0, 0.0, p.A, p.J, p.iA, p.iJ);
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
  return StateProfile(from, from.position + change(p.v, p.a, 0.0, p.A, p.J, p.iA, p.iJ).distance, 0.0, l);
}

void StateProfile::retime(double duration) {
  const double tmin = this->duration();
  if (!(duration > tmin + 1e-12) || !std::isfinite(duration)) return;
  retime(problem(from_, target_, target_velocity_, limits_), cruise_, tmin, duration, true);
}

void StateProfile::retime(const detail::Problem& p, double vc, double tmin, double duration, bool built) {
  // Cruise at the v in [0, vc] where D(v) + v·(T − t(v)) = Δ.
  auto FdF = [&](double x, double& fx, double& dfx) {
    double t, d, dt, dd;
    p.eval(x, t, d, dt, dd);
    fx = x * (duration - t) - (p.delta - d);
    dfx = (duration - t) - x * dt + dd;
  };
  double f0, df0;
  FdF(0.0, f0, df0);
  const double fc = vc * (duration - tmin);
  if (f0 == 0 || (f0 > 0) != (fc > 0)) {
    const double x = solve(FdF, 0.0, f0, vc, fc, kTolerance);
    double tx, dx;
    p.eval(x, tx, dx);
    const double rest = duration - tx;
    if (rest >= -1e-12 && std::abs(x * rest - (p.delta - dx)) <= 1e-9) {
      build(p, x, std::max(0.0, rest), 0.0);
      return;
    }
  }
  if (!built) {
    double t, d;
    p.eval(vc, t, d);
    build(p, vc, std::max(0.0, tmin - t), 0.0);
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
  // Each axis's time-optimal cruise and time first (no profile built), then one profile per axis: its
  // time-optimal one, or the one stretched to the slowest axis's time.
  std::array<detail::Problem, kMaxAxes> pr;
  std::array<double, kMaxAxes> vc{}, cruise{}, tmin{};
  for (int i = 0; i < n_; ++i) {
    const auto I = static_cast<std::size_t>(i);
    const double tv = target_velocity ? target_velocity[i] : 0.0;
    try {
      pr[I] = problem(from[i], target[i], tv, limits[i]);
    } catch (const InputError& e) {
      throw InputError(fmt::format("axis {}: {}", i, e.what()));
    }
    time_optimal(pr[I], vc[I], cruise[I]);
    double t = pr[I].last_time;
    if (vc[I] != pr[I].last_vc) {
      double d;
      pr[I].eval(vc[I], t, d);
    }
    tmin[I] = t + cruise[I];
    duration_ = std::max(duration_, tmin[I]);
    p_[I].init(from[i], target[i], tv, limits[i]);
  }
  synchronized_ = synchronize;
  for (int i = 0; i < n_; ++i) {
    const auto I = static_cast<std::size_t>(i);
    if (synchronize && tmin[I] < duration_ - 1e-12) {
      p_[I].retime(pr[I], vc[I], tmin[I], duration_, false);
      synchronized_ = synchronized_ && p_[I].arrives();
    } else {
      p_[I].build(pr[I], vc[I], cruise[I], 0.0);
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
