#include "dishmotion/motion/retarget.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "dishmotion/core/error.hpp"

namespace dishmotion::motion {
namespace detail {

// A velocity change from (v, a) to (w, 0) within |a| ≤ A and jerk ±J, time-optimal: the acceleration goes to
// d·ap (jerk d·J from a), holds for th, and returns to zero (jerk −d·J). d is the sign of w − v_z, v_z the
// velocity once the acceleration is first brought to zero. Infinite J: the acceleration jumps to d·A.
// No default member initializers (nor in Closed and Problem): the planner keeps eight of each on its stack
// and sets every field it reads; value-initialise (`Change c{}`) for zeros.
struct Change {
  int d;
  double ap, t1, th, t3;
  double time, distance;
};

}  // namespace detail
namespace {
using detail::Change;

// iA = 1/A, iJ = 1/J (0 for an infinite jerk): the planner's inner loop multiplies, never divides.
inline Change change(double v, double a, double w, double A, double J, double iA, double iJ) {
  Change c{};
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
  const double s = t1 * (vd + t1 * (0.5 * ad + J * t1 * detail::kSixth)) + th * (v1 + 0.5 * ap * th) +
                   t3 * (v2 + t3 * (0.5 * ap - J * t3 * detail::kSixth));
  c.time = t1 + th + t3;
  c.distance = d * s;
  return c;
}

// f(x) = 0 on the bracket [lo, hi] (f(lo), f(hi) of opposite signs, or one zero), by Halley's method with the
// analytic derivatives, kept inside the bracket (a step that would leave it falls back to Newton's, then to
// bisection). `fdf(x, f, df, d2f)` gives f, f' and f''; with d2f = 0 the steps are Newton's. From x (NaN: the
// secant point). Newton is quadratic near the root (3 to 6 evaluations where the Illinois variant of regula
// falsi needed 10 to 20), Halley cubic.
template <class F>
double solve(F&& fdf, double lo, double flo, double hi, double fhi, double x, double tol) {
  if (flo == 0) return lo;
  if (fhi == 0) return hi;
  if (flo > 0) {  // orient: f(lo) < 0 < f(hi)
    std::swap(lo, hi);
    std::swap(flo, fhi);
  }
  if (!(x > std::min(lo, hi) && x < std::max(lo, hi))) x = (lo * fhi - hi * flo) / (fhi - flo);
  if (!(x > std::min(lo, hi) && x < std::max(lo, hi))) x = 0.5 * (lo + hi);
  for (int it = 0; it < 100; ++it) {
    double f, df, d2f;
    fdf(x, f, df, d2f);
    if (std::abs(f) <= tol) return x;
    if (f < 0)
      lo = x;
    else
      hi = x;
    if (std::abs(hi - lo) <= 1e-15 * (std::abs(lo) + std::abs(hi))) return x;
    const double den = 2 * df * df - f * d2f;
    double xn = den != 0 ? x - 2 * f * df / den : x - f / df;
    if (!(xn > std::min(lo, hi) && xn < std::max(lo, hi))) xn = x - f / df;
    x = (xn > std::min(lo, hi) && xn < std::max(lo, hi)) ? xn : 0.5 * (lo + hi);
  }
  return x;
}

}  // namespace

// Closed forms (the common case, no iteration). On the branch of cruise velocities x ≥ max(v_z, 0), take the
// piece x ≥ x_b = max(m, A²/J), m = v + A²/J − a²/2J, where both velocity changes reach the acceleration
// limit: the first (v, a) → (x, 0) has jerk +J for t1 = (A − a)/J, a hold (x − m)/A and jerk −J for A/J; the
// stop from (x, 0) takes x/A + A/J. There, with the first change's distance written out (K1, K3, t1·v1 as in
// change()), the time and distance of the two changes are
//   t(x) = 2x/A + τ0,        τ0 = (A − a)/J + 2A/J − m/A,
//   D(x) = x²/A + (A/J)·x + C,  C = K1 + K3 + (A/J)·v1 − (m² + m·A²/J)/2A,  v1 = v + (A² − a²)/2J,
// so the time-optimal cruise solves D(x) = Δ (or cruises at the limit) and the cruise stretched to a
// duration T solves D(x) + x·(T − t(x)) = Δ, both quadratics in x. The negative branch is the mirror image
// (v, a, Δ and the velocity limits negated), marked by sgn = −1. Checked against the general solve in
// test_retarget.cpp.
namespace detail {
struct Closed {
  double sgn;          // +1: the positive branch; −1: its mirror image
  double v, a;         // the state, mirrored
  double delta, vmax;  // distance and the velocity limit towards it, mirrored
  double xb, m, C, tau0;
  bool valid;  // the branch's piece exists (x_b below the velocity limit)
};
}  // namespace detail

// The axis in the frame of its target: relative velocity v, acceleration a, distance to go delta.
struct detail::Problem {
  double v, a, delta;
  double A, J, iA, iJ;  // iJ = 0 for an infinite jerk
  double vlo, vhi;      // cruise velocities allowed (relative)
  Closed closed;        // the closed-form piece of the branch towards delta
  // The last evaluation's first change, kept for build() (the solution is the last point evaluated; none
  // while last_vc is NaN).
  mutable Change last;
  mutable double last_vc, last_time, last_distance, last_dtime, last_ddistance;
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
    double d2t, d2d;
    eval(vc, time, distance, dtime, ddistance, d2t, d2d);
  }
  // The same with the second derivatives (Halley's steps): where the first change does not reach A,
  // d²T/dvc² = −J/2ap³ and d²D/dvc² = 5d/4ap − vc·J/2ap³; where it does, 0 and d/A; for the stop, −J/2ap3³
  // and 0.75·sign(vc)/ap3, or 0 and sign(vc)/A.
  void eval(double vc, double& time, double& distance, double& dtime, double& ddistance, double& d2time,
            double& d2distance) const {
    const Change c1 = change(v, a, vc, A, J, iA, iJ);
    const double w = std::abs(vc), sg = vc >= 0 ? 1.0 : -1.0;
    double t3, dt3, dd3, d2t3 = 0.0, d2d3 = sg * iA;
    if (std::isinf(J)) {
      t3 = w * iA;
      dt3 = sg * iA;
      dd3 = w * iA;
    } else {
      const double ap = std::sqrt(J * w);
      if (ap <= A) {
        t3 = 2 * ap * iJ;
        const double i3 = ap > 0 ? 1.0 / ap : 1e300;
        dt3 = sg * i3;
        dd3 = 0.75 * t3;
        d2t3 = -0.5 * J * i3 * i3 * i3;
        d2d3 = 0.75 * sg * i3;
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
    if (c1.th > 0 || c1.ap >= A || std::isinf(J)) {
      d2time = d2t3;
      d2distance = c1.d * iA + d2d3;
    } else {
      const double i13 = 0.5 * J * i1 * i1 * i1;
      d2time = -i13 + d2t3;
      d2distance = 1.25 * c1.d * i1 - vc * i13 + d2d3;
    }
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

// Written in place (p.closed): a struct returned and copied costs store-forwarding stalls here.
[[gnu::always_inline]] inline void closed_piece(detail::Problem& p) {
  detail::Closed& c = p.closed;
  c.sgn = p.delta >= 0 ? 1.0 : -1.0;
  c.v = c.sgn * p.v;
  c.a = c.sgn * p.a;
  c.delta = c.sgn * p.delta;
  c.vmax = c.sgn > 0 ? p.vhi : -p.vlo;
  const double A = p.A, iJ = p.iJ, iA = p.iA, v = c.v, a = c.a;
  const double A2J = A * A * iJ, t1 = (A - a) * iJ, t3 = A * iJ;
  c.m = v + A2J - 0.5 * a * a * iJ;
  c.xb = std::max(c.m, A2J);
  c.valid = c.xb <= c.vmax && !std::isinf(p.J);
  const double v1 = v + 0.5 * (A * A - a * a) * iJ;
  const double K1 = t1 * (v + t1 * (0.5 * a + p.J * t1 * detail::kSixth)), K3 = A * t3 * t3 * detail::kThird;
  c.C = K1 + K3 + t3 * v1 - 0.5 * (c.m * c.m + c.m * A2J) * iA;
  c.tau0 = t1 + 2 * t3 - c.m * iA;
}

// The two velocity changes through x on the piece, as change() gives them (in the problem's own signs).
inline void closed_changes(const detail::Problem& p, const detail::Closed& c, double x, Change& c1,
                           Change& c3) {
  const double t3 = p.A * p.iJ;
  c1.d = c.sgn > 0 ? 1 : -1;
  c1.ap = p.A;
  c1.t1 = (p.A - c.a) * p.iJ;
  c1.th = std::max(0.0, (x - c.m) * p.iA);
  c1.t3 = t3;
  c3.d = -c1.d;
  c3.ap = p.A;
  c3.t1 = t3;
  c3.th = std::max(0.0, (x - p.A * t3) * p.iA);
  c3.t3 = t3;
  c1.time = c1.distance = c3.time = c3.distance = 0.0;  // not needed to build
}

// Time-optimal on the piece: true and (x, cruise) when the answer lies there.
[[gnu::always_inline]] inline bool closed_time_optimal(const detail::Problem& p, const detail::Closed& c,
                                                       double& x, double& cruise) {
  if (!c.valid) return false;
  const double k = p.A * p.iJ;
  const double dmax = c.vmax * (c.vmax * p.iA + k) + c.C;  // D at the velocity limit
  if (dmax <= c.delta) {  // cruising at the limit for the rest of the distance
    x = c.vmax;
    cruise = (c.delta - dmax) / c.vmax;
    return true;
  }
  if (c.xb * (c.xb * p.iA + k) + c.C > c.delta) return false;  // below x_b: the general solve
  // x²/A + k·x + C − Δ = 0, the positive root (D increases on the piece).
  x = 0.5 * p.A * (std::sqrt(k * k + 4 * (c.delta - c.C) * p.iA) - k);
  x = std::clamp(x, c.xb, c.vmax);
  cruise = 0.0;
  return true;
}

// Stretched to arrive at T on the piece: −x²/A + (k + T − τ0)·x + C − Δ = 0, the smaller root (where the
// concave left side crosses zero upwards towards the time-optimal x_opt). True when it lies in [x_b, x_opt].
// Otherwise x (NaN without a real root) is below x_b: the root of the piece's quadratic continued there, an
// estimate of the solution (in the tests' random cases within a few tenths of a percent, mostly above).
inline bool closed_stretched(const detail::Problem& p, const detail::Closed& c, double xopt, double T,
                             double& x, double& cruise) {
  x = std::numeric_limits<double>::quiet_NaN();
  if (std::isinf(p.J)) return false;
  const double B = p.A * p.iJ + T - c.tau0, disc = B * B - 4 * (c.delta - c.C) * p.iA;
  if (!(disc >= 0)) return false;
  x = 0.5 * p.A * (B - std::sqrt(disc));
  if (!(c.valid && x >= c.xb && x <= xopt)) return false;
  cruise = T - (2 * x * p.iA + c.tau0);
  return cruise >= -1e-12;
}

// Stretched below x_b (the cruise too slow for both changes to reach A): with the peak accelerations fixed,
// P1 for the first change (direction d1: +1 up to the cruise, −1 down to it) and P3 for the stop, the
// equation is a quadratic again. In the first change's own frame (u0 = d1·v, α0 = d1·a) with
// t1 = (P1 − α0)/J, v1 = u0 + (P1² − α0²)/2J, m1 = v1 + P1²/2J and holds of (d1·x − m1)/P1 and
// (x − P3²/J)/P3:
//   t(x) = x·(d1/P1 + 1/P3) + τ,  τ = t1 + P1/J − m1/P1 + P3/J,
//   D(x) = d1·x²/2P1 + x·P1/2J + d1·C1 + x²/2P3 + x·P3/2J,  C1 as C with A → P1 (in that frame),
// so (d1/2P1 + 1/2P3)·x² − ((P1 + P3)/2J + T − τ)·x − (d1·C1 − Δ) = 0. Peaks are taken as the bang-bang's at
// estimates of the solution, P1 = √(J·d1·(x1 − v) + α0²/2) and P3 = √(J·x3) (at most A): where they are at
// or below its peaks at the solution, both holds are ≥ 0 and the axis arrives at T with ramps a little softer
// than the bang-bang's, within the limits (the slowest axis keeps its time-optimal profile). Near the
// solution the cruise hardly depends on the peaks (a peak traded against its hold is second order), so a
// solve from a close estimate lands close to the bang-bang cruise. Every condition is checked: false (x then
// the root, an estimate for another solve) sends the case on.
inline bool fixed_peaks_stretched(const detail::Problem& p, const detail::Closed& c, int d1, double x1,
                                  double x3, double xopt, double T, double& x, double& cruise, Change& ch1,
                                  Change& ch3) {
  const double J = p.J, iJ = p.iJ, d = d1, u0 = d * c.v, a0 = d * c.a;
  x = std::numeric_limits<double>::quiet_NaN();
  if (!(x3 > 0) || std::isinf(J)) return false;
  const double P3 = std::min(p.A, std::sqrt(J * x3));
  const double P1 = std::min(p.A, std::sqrt(std::max(0.0, J * d * (x1 - c.v) + 0.5 * a0 * a0)));
  if (!(P1 > 0) || P1 < a0) return false;
  // The equation multiplied through by S = P1·P3 > 0 (same roots, no division before the root itself).
  const double S = P1 * P3;
  const double t1 = (P1 - a0) * iJ, ta = P1 * iJ, tb = P3 * iJ;
  const double v1 = u0 + 0.5 * (P1 * P1 - a0 * a0) * iJ, m1 = v1 + 0.5 * P1 * ta;
  const double K1 = t1 * (u0 + t1 * (0.5 * a0 + J * t1 * detail::kSixth)), K3 = P1 * ta * ta * detail::kThird;
  const double C1P1 = P1 * (K1 + K3 + ta * v1) - 0.5 * (m1 * m1 + m1 * P1 * ta);  // C1·P1
  const double tauS = (t1 + ta + tb) * S - m1 * P3;                               // τ·S
  // α·x² + b·x + γ = 0 (times S), the roots as q/α and γ/q (no cancellation).
  const double alpha = 0.5 * (d * P3 + P1), b = tauS - (0.5 * (ta + tb) + T) * S,
               gamma = c.delta * S - d * P3 * C1P1;
  const double disc = b * b - 4 * alpha * gamma;
  if (!(disc >= 0)) return false;
  const double q = -0.5 * (b + std::copysign(std::sqrt(disc), b));
  // Up to the cruise (α > 0, b < 0) the root sought is γ/q, the smaller; down to it, the one nearest the
  // estimate x1. The other belongs to the quadratic's far branch.
  double near = gamma / q;
  if (d < 0) {
    const double r2 = q / alpha;
    if (std::abs(r2 - x1) < std::abs(near - x1)) near = r2;
  }
  x = near;  // also the estimate for another solve when it fails
  // Both holds and the cruise ≥ 0 (the latter times S), within the velocity limit and the optimum.
  if (!(x > 0 && x <= xopt * (1 + 1e-12) && x <= c.vmax && d * x - m1 >= -1e-12 * P1 &&
        x - P3 * tb >= -1e-12 * P3 && T * S - x * (d * P3 + P1) - tauS >= -1e-12 * S))
    return false;
  const double i1 = 1.0 / P1, i3 = 1.0 / P3;
  const double th1 = (d * x - m1) * i1, th3 = (x - P3 * tb) * i3;
  cruise = T - (x * (d * i1 + i3) + tauS * i1 * i3);
  ch1.d = (c.sgn > 0 ? 1 : -1) * d1;
  ch1.ap = P1;
  ch1.t1 = t1;
  ch1.th = std::max(0.0, th1);
  ch1.t3 = ta;
  ch3.d = c.sgn > 0 ? -1 : 1;
  ch3.ap = P3;
  ch3.t1 = tb;
  ch3.th = std::max(0.0, th3);
  ch3.t3 = tb;
  ch1.time = ch1.distance = ch3.time = ch3.distance = 0.0;  // not needed to build
  return true;
}

// Time-optimal cruise velocity and cruise time by root finding (every case).
void time_optimal_general(const detail::Problem& p, double& vc, double& cruise) {
  const double vz = std::isinf(p.J) ? p.v : p.v + p.a * std::abs(p.a) / (2 * p.J);
  const double hi = std::max(vz, 0.0), lo = std::min(vz, 0.0);
  const double vhi = std::max(p.vhi, hi), vlo = std::min(p.vlo, lo);
  auto f = [&](double x) { return p.distance(x) - p.delta; };
  auto fdf = [&](double x, double& fx, double& dfx, double& d2fx) {  // Newton's steps (d2fx = 0)
    double t, dt;
    p.eval(x, t, fx, dt, dfx);
    fx -= p.delta;
    d2fx = 0.0;
  };
  constexpr double kSecant = std::numeric_limits<double>::quiet_NaN();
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
    vc = solve(fdf, hi, fhi, vhi, fl, kSecant, kTolerance);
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
    vc = solve(fdf, vlo, fl, lo, flo, kSecant, kTolerance);
    return;
  }
  vc = solve(fdf, lo, flo, hi, fhi, kSecant,
             kTolerance);  // the band between the nearest stop and rest (see the header)
}

// Time-optimal cruise velocity vc, cruise time and duration: true when found in closed form (vc then lies on
// the closed piece); `closed_forms` false: by root finding only (the tests compare the two).
[[gnu::always_inline]] inline bool time_optimal(const detail::Problem& p, double& vc, double& cruise,
                                                double& tmin, bool closed_forms) {
  double x;
  if (closed_forms && closed_time_optimal(p, p.closed, x, cruise)) {
    vc = p.closed.sgn * x;
    tmin = 2 * x * p.iA + p.closed.tau0 + cruise;
    return true;
  }
  if (p.delta == 0 && p.v == 0 && p.a == 0) {  // at rest on its target: nothing to plan
    vc = cruise = tmin = 0.0;
    return false;
  }
  time_optimal_general(p, vc, cruise);
  double t = p.last_time;
  if (vc != p.last_vc) {
    double d;
    p.eval(vc, t, d);
  }
  tmin = t + cruise;
  return false;
}

// Stretched by root finding: the cruise velocity x in [0, vc] (vc time-optimal, of duration tmin) where
// D(x) + x·(T − t(x)) = Δ, and the cruise time T − t(x). False when there is none.
bool stretched_general(const detail::Problem& p, double vc, double tmin, double duration, double& x,
                       double& cruise) {
  auto FdF = [&](double y, double& fy, double& dfy, double& d2fy) {
    double t, d, dt, dd, d2t, d2d;
    p.eval(y, t, d, dt, dd, d2t, d2d);
    fy = y * (duration - t) - (p.delta - d);
    dfy = (duration - t) - y * dt + dd;
    d2fy = d2d - 2 * dt - y * d2t;
  };
  double f0, df0, d2f0;
  FdF(0.0, f0, df0, d2f0);
  const double fc = vc * (duration - tmin);
  if (!(f0 == 0 || (f0 > 0) != (fc > 0))) return false;
  x = solve(FdF, 0.0, f0, vc, fc, std::numeric_limits<double>::quiet_NaN(), kTolerance);
  double tx, dx;
  p.eval(x, tx, dx);
  cruise = duration - tx;
  return cruise >= -1e-12 && std::abs(x * cruise - (p.delta - dx)) <= 1e-9;
}

// Written in place, for the same reason.
[[gnu::always_inline]] inline void problem(detail::Problem& p, const State& from, double target,
                                           double target_velocity, const Limits& l) {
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
  p.last_vc = std::numeric_limits<double>::quiet_NaN();
  p.v = from.velocity - target_velocity;
  p.a = std::isinf(l.jerk) ? 0.0 : std::clamp(from.acceleration, -l.acceleration, l.acceleration);
  p.delta = target - from.position;
  p.A = l.acceleration;
  p.J = l.jerk;
  p.iA = 1.0 / l.acceleration;
  p.iJ = std::isinf(l.jerk) ? 0.0 : 1.0 / l.jerk;
  p.vhi = l.velocity - target_velocity;
  p.vlo = -l.velocity - target_velocity;
  closed_piece(p);  // for an infinite jerk too (its values then unused: `valid` false)
}

}  // namespace

namespace {
// The cruise x (relative, the problem's signs) at which the axis arrives at T > tmin (vc, tmin its
// time-optimal cruise and duration): D(x) + x·(T − t(x)) = Δ for x between 0 and vc. In closed form on the
// closed piece, else with fixed peaks up to the cruise or down to it (a cruise below v_z, where the
// acceleration can first be zero), else by root finding (`closed_forms` false: root finding only).
// `changes` receives the two velocity changes for the fixed peaks.
detail::Method stretch(const detail::Problem& p, double vc, double tmin, double T, bool closed_forms,
                       double& x, double& cruise, Change* changes) {
  using detail::Method;
  const detail::Closed& c = p.closed;
  if (closed_forms) {
    if (closed_stretched(p, c, c.sgn * vc, T, x, cruise)) {
      x *= c.sgn;
      return Method::closed;
    }
    // Up to the cruise when the closed piece's root x_q lies at or above v_z, else down to it (in the tests'
    // random cases this tells the two apart every time; either failing, the other is tried).
    const double xopt = c.sgn * vc, vz = c.v + 0.5 * c.a * std::abs(c.a) * p.iJ, xq = x;
    auto up = [&] {
      const double est = 0.99 * std::max({std::isnan(xq) ? 0.0 : xq, vz, 1e-3 * xopt});
      return fixed_peaks_stretched(p, c, 1, est, est, xopt, T, x, cruise, changes[0], changes[1]);
    };
    auto down = [&] {
      // Each solve's root is the next one's estimate (the peaks 1 % softer than the bang-bang's there).
      double y = xq > 0 && xq < vz ? xq : 0.5 * vz;
      for (int k = 0; k < 3 && y > 0 && y < vz; ++k, y = x)
        if (fixed_peaks_stretched(p, c, -1, std::min(vz, 1.01 * y), 0.99 * y, xopt, T, x, cruise, changes[0],
                                  changes[1]))
          return true;
      return false;
    };
    const bool first_up = xq >= vz;
    if (first_up ? up() : down()) {
      x *= c.sgn;
      return first_up ? Method::fixed_up : Method::fixed_down;
    }
    if (first_up ? down() : up()) {
      x *= c.sgn;
      return first_up ? Method::fixed_down : Method::fixed_up;
    }
  }
  return stretched_general(p, vc, tmin, T, x, cruise) ? Method::root_finding : Method::none;
}
}  // namespace

detail::AxisPlan detail::plan_axis(const State& from, double target, double target_velocity,
                                   const Limits& limits, double duration, bool closed_forms) {
  detail::Problem p;
  problem(p, from, target, target_velocity, limits);
  AxisPlan r;
  double vc, cruise, tmin;
  r.method = time_optimal(p, vc, cruise, tmin, closed_forms) ? Method::closed : Method::root_finding;
  r.cruise_velocity = vc;
  r.duration = tmin;
  if (duration > tmin + 1e-12) {
    Change changes[2];
    double x;
    r.method = stretch(p, vc, tmin, duration, closed_forms, x, cruise, changes);
    if (r.method != Method::none) {
      r.cruise_velocity = x;
      r.duration = duration;
    }
  }
  return r;
}

void detail::change_pair(const State& from, double target_velocity, const Limits& limits, double vc,
                         double& time, double& distance, double& dtime, double& ddistance, double& d2time,
                         double& d2distance) {
  detail::Problem p;
  problem(p, from, from.position, target_velocity, limits);
  p.eval(vc, time, distance, dtime, ddistance, d2time, d2distance);
}

void StateProfile::build(const detail::Problem& p, double vc, double cruise_time, bool closed,
                         const Change* changes) {
  cruise_ = vc;
  Change c1, c3;
  if (changes) {
    c1 = changes[0];
    c3 = changes[1];
  } else if (closed) {
    closed_changes(p, p.closed, p.closed.sgn * vc, c1, c3);
  } else {
    c1 = vc == p.last_vc ? p.last : change(p.v, p.a, vc, p.A, p.J, p.iA, p.iJ);
    c3 = change(vc, 0.0, 0.0, p.A, p.J, p.iA, p.iJ);
  }
  // Relative frame r = x − v_f·t: integrate the segments exactly from r(0) = x(0). All seven segments are
  // kept, those of zero duration too (at() steps over them): no branch on which exist, which varies from
  // call to call, and every store at a fixed place.
  const double J = std::isinf(p.J) ? 0.0 : p.J;
  const double dur[7] = {c1.t1, c1.th, c1.t3, cruise_time, c3.t1, c3.th, c3.t3};
  const double jerk[7] = {c1.d * J, 0.0, -c1.d * J, 0.0, c3.d * J, 0.0, -c3.d * J};
  const double acc[7] = {p.a, c1.d * c1.ap, c1.d * c1.ap, 0.0, 0.0, c3.d * c3.ap, c3.d * c3.ap};
  double x = from_.position, v = p.v, t = 0.0;
  for (std::size_t k = 0; k < 7; ++k) {
    const double d = std::max(0.0, dur[k]);  // NaN → 0 too
    t_[k] = t;
    j_[k] = jerk[k];
    s_[k] = Start{x, v, acc[k]};
    x += d * (v + d * (acc[k] / 2 + d * jerk[k] * detail::kSixth));
    v = k == 2 ? vc : v + d * (acc[k] + d * jerk[k] / 2);  // exact at the junction with the cruise
    t += d;
  }
  n_ = 7;
  t_[7] = t;
}

StateProfile::StateProfile(const State& from, double target, double target_velocity, const Limits& l)
    : from_(from), limits_(l), target_(target), target_velocity_(target_velocity) {
  detail::Problem p;
  problem(p, from, target, target_velocity, l);
  double vc = 0, cruise = 0, tmin = 0;
  const bool closed = time_optimal(p, vc, cruise, tmin, true);
  build(p, vc, cruise, closed);
}

StateProfile::StateProfile(const State& from, double target, double target_velocity, const Limits& l,
                           double duration)
    : StateProfile(from, target, target_velocity, l) {
  retime(duration);
}

StateProfile StateProfile::stop(const State& from, const Limits& l) {
  detail::Problem p;
  problem(p, from, from.position, 0.0, l);
  return StateProfile(from, from.position + change(p.v, p.a, 0.0, p.A, p.J, p.iA, p.iJ).distance, 0.0, l);
}

void StateProfile::retime(double duration) {
  const double tmin = this->duration();
  if (!(duration > tmin + 1e-12) || !std::isfinite(duration)) return;
  detail::Problem p;
  problem(p, from_, target_, target_velocity_, limits_);
  double x, cruise;
  Change changes[2];
  const detail::Method m = stretch(p, cruise_, tmin, duration, true, x, cruise, changes);
  if (m != detail::Method::none)
    build_stretched(p, m, x, cruise, changes);
  else
    wait_on_target(p, cruise_, tmin, duration, true, false);
}

void StateProfile::build_stretched(const detail::Problem& p, detail::Method m, double x, double cruise,
                                   const Change* changes) {
  build(p, x, std::max(0.0, cruise), m == detail::Method::closed,
        m == detail::Method::fixed_up || m == detail::Method::fixed_down ? changes : nullptr);
}

void StateProfile::wait_on_target(const detail::Problem& p, double vc, double tmin, double duration,
                                  bool built, bool closed) {
  if (!built) {
    double t, d;
    if (closed)
      t = 2 * p.closed.sgn * vc * p.iA + p.closed.tau0;
    else
      p.eval(vc, t, d);
    build(p, vc, std::max(0.0, tmin - t), closed);
  }
  arrives_ = false;
  t_[static_cast<std::size_t>(n_)] = duration;  // waits on the target, moving with it
  if (n_ < 8) {
    // A last segment at rest relative to the target, from where the profile ends.
    const auto k = static_cast<std::size_t>(n_);
    s_[k] = Start{target_, 0.0, 0.0};
    j_[k] = 0.0;
    t_[k] = tmin;
    ++n_;
    t_[static_cast<std::size_t>(n_)] = duration;
  }
}

StateProfile& StateProfile::operator=(const StateProfile& o) {
  from_ = o.from_;
  limits_ = o.limits_;
  n_ = o.n_;
  target_ = o.target_;
  target_velocity_ = o.target_velocity_;
  cruise_ = o.cruise_;
  arrives_ = o.arrives_;
  const auto n = static_cast<std::size_t>(std::clamp(n_, 0, 8));
  for (std::size_t k = 0; k < n; ++k) {
    t_[k] = o.t_[k];
    j_[k] = o.j_[k];
    s_[k] = o.s_[k];
  }
  t_[n] = o.t_[n];
  return *this;
}

State StateProfile::at(double t) const {
  const double T = duration();
  if (t >= T || n_ == 0) return {target_ + target_velocity_ * t, target_velocity_, 0.0};
  if (t < 0) t = 0;
  int k = 0;
  while (k + 1 < n_ && t >= t_[static_cast<std::size_t>(k + 1)]) ++k;
  const auto K = static_cast<std::size_t>(k);
  const Start& s = s_[K];
  const double j = j_[K], d = t - t_[K];
  return {s.position + d * (s.velocity + d * (s.acceleration / 2 + d * j * detail::kSixth)) +
              target_velocity_ * t,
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
  std::array<bool, kMaxAxes> closed{};
  for (int i = 0; i < n_; ++i) {
    const auto I = static_cast<std::size_t>(i);
    const double tv = target_velocity ? target_velocity[i] : 0.0;
    try {
      problem(pr[I], from[i], target[i], tv, limits[i]);
    } catch (const InputError& e) {
      throw InputError(fmt::format("axis {}: {}", i, e.what()));
    }
    closed[I] = time_optimal(pr[I], vc[I], cruise[I], tmin[I], true);
    duration_ = std::max(duration_, tmin[I]);
    p_[I].init(from[i], target[i], tv, limits[i]);
  }
  // The stretched cruises, all solved before any profile is built (short, independent loop bodies: the
  // processor overlaps the axes' square roots and divisions), then the profiles.
  using detail::Method;
  std::array<Method, kMaxAxes> method;
  std::array<std::array<Change, 2>, kMaxAxes> changes;
  std::array<double, kMaxAxes> x, xcruise;
  std::array<bool, kMaxAxes> stretched{};
  for (int i = 0; i < n_; ++i) {
    const auto I = static_cast<std::size_t>(i);
    stretched[I] = synchronize && tmin[I] < duration_ - 1e-12;
    if (stretched[I])
      method[I] = stretch(pr[I], vc[I], tmin[I], duration_, true, x[I], xcruise[I], changes[I].data());
  }
  synchronized_ = synchronize;
  for (int i = 0; i < n_; ++i) {
    const auto I = static_cast<std::size_t>(i);
    if (!stretched[I]) {
      p_[I].build(pr[I], vc[I], cruise[I], closed[I]);
    } else if (method[I] != Method::none) {
      p_[I].build_stretched(pr[I], method[I], x[I], xcruise[I], changes[I].data());
    } else {  // no profile of that duration (rare): the time-optimal one, then waiting on the target
      p_[I].wait_on_target(pr[I], vc[I], tmin[I], duration_, false, closed[I]);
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
