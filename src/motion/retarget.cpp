#include "dishmotion/motion/retarget.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "dishmotion/core/error.hpp"

namespace dishmotion::motion {
namespace detail {

// A velocity change from (v, a) to (w, 0) within |a| ≤ A and jerk ±J, time-optimal: the acceleration goes to
// d·ap (jerk d·J from a), holds for th, and returns to zero (jerk −d·J). d is the sign of w − v_z, v_z the
// velocity once the acceleration is first brought to zero. Infinite J: the acceleration jumps to d·A.
// No default member initializers (nor in Closed and Problem): the planner keeps eight of each on its stack
// and sets every field it reads; value-initialise (`Change c{}`) for zeros.
struct Change {
  double d;  // ±1
  double ap, t1, th, t3;
  double time, distance;
};

}  // namespace detail
namespace {
using detail::Change;

// min, max and clamp by value, with std::min's, std::max's and std::clamp's results (NaN included): the
// standard ones return references, which keep GCC from turning them into selects in the lanes' loops below.
[[gnu::always_inline]] inline double mn(double a, double b) { return b < a ? b : a; }
[[gnu::always_inline]] inline double mx(double a, double b) { return a < b ? b : a; }
[[gnu::always_inline]] inline double clampv(double v, double lo, double hi) {
  return v < lo ? lo : (hi < v ? hi : v);
}
// max(0, d), NaN → 0, without a branch. GCC compiles both std::max(0.0, d) and mx(0.0, d) in scalar code to a
// compare and a jump, which mispredicts on a profile's durations (zero or not, axis by axis: Retarget took
// about 2 % longer); SSE2's maxsd gives its second operand, 0, for a NaN. Not for the lanes' loops (an
// intrinsic there stops the vectoriser).
[[gnu::always_inline]] inline double nonnegative(double d) {
#if defined(__SSE2__)
  return _mm_cvtsd_f64(_mm_max_sd(_mm_set_sd(d), _mm_setzero_pd()));
#else
  return mx(0.0, d);
#endif
}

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

// The stop from (vc, 0) to rest, time-optimal: its time (its distance is vc·t/2).
[[gnu::always_inline]] inline double stop_time(double vc, double A, double J, double iA, double iJ) {
  const double w = std::abs(vc);
  if (std::isinf(J)) return w * iA;
  const double ap = std::sqrt(J * w);
  return ap <= A ? 2 * ap * iJ : w * iA + A * iJ;
}

// The two velocity changes through the cruise velocity vc with no cruise, (v, a) → (vc, 0) → rest: the
// first change, and the time and distance of both.
[[gnu::always_inline]] inline void two_changes(double v, double a, double vc, double A, double J, double iA,
                                               double iJ, Change& c1, double& time, double& distance) {
  c1 = change(v, a, vc, A, J, iA, iJ);
  const double t3 = stop_time(vc, A, J, iA, iJ);
  time = c1.time + t3;
  distance = c1.distance + 0.5 * vc * t3;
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
  double xb, m, C, tau0;  // the piece exists where x_b ≤ vmax and the jerk is finite (piece_valid)
};
}  // namespace detail

// The axis in the frame of its target: relative velocity v, acceleration a, distance to go delta.
struct detail::Problem {
  // After the forced braking (if any): the state from which the profile proper starts, and what is left.
  double v, a, delta;
  double A, J, iA, iJ;  // iJ = 0 for an infinite jerk
  double vlo, vhi;      // cruise velocities allowed (relative)
  Closed closed;        // the closed-form piece of the branch towards delta
  // [m] what the solves meet the target to (then exactly): 1e-13, finer for short moves (a time to 1e-9
  // relative needs the distance to a few 1e-9 relative).
  double tol;
  // The time-optimal profile is the band's (a pulse of τ, then the nearest stop) when tau is not NaN.
  mutable double tau;
  // The forced braking of a state that must pass a velocity limit (see brake()): its time and distance, the
  // relative state before it, and its segments (duration, jerk, acceleration at the start: last, read only
  // where there is a braking).
  int nb;
  double v0, a0, t0, x0;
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
    Change c1;
    two_changes(v, a, vc, A, J, iA, iJ, c1, time, distance);
    // The stop's derivatives (stop_time's cases).
    const double w = std::abs(vc), sg = vc >= 0 ? 1.0 : -1.0;
    double dt3, dd3, d2t3 = 0.0, d2d3 = sg * iA;
    if (std::isinf(J)) {
      dt3 = sg * iA;
      dd3 = w * iA;
    } else {
      const double ap = std::sqrt(J * w);
      if (ap <= A) {
        const double i3 = ap > 0 ? 1.0 / ap : 1e300;
        dt3 = sg * i3;
        dd3 = 1.5 * ap * iJ;  // 0.75·t3
        d2t3 = -0.5 * J * i3 * i3 * i3;
        d2d3 = 0.75 * sg * i3;
      } else {
        dt3 = sg * iA;
        dd3 = w * iA + 0.5 * A * iJ;
      }
    }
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
  double bdur[kMaxBrakeSegments], bjerk[kMaxBrakeSegments], bacc[kMaxBrakeSegments];
};

namespace {

constexpr double kTolerance = 1e-13;  // [m] of distance: the target is met to this, then exactly

// The forced braking (the header's "a state that must pass a velocity limit"). A state whose velocity is
// beyond a limit, or will be once its acceleration is brought to zero at the jerk limit (v_z = v + a·|a|/2J
// beyond it), cannot keep the limit: it is brought back as fast as J and A allow, the jerk towards the limit's
// inside (the acceleration held at ∓A once there), until the velocity is at the limit again. That is the
// only profile that is above the limit for no longer than it must be (any other is farther above it at every
// instant). The profile proper then starts from the braked state; when that state must pass the other limit
// (a jerk limit too small for the acceleration: A²/2J beyond the velocity range), it is braked again, at most
// kMaxBrakeSegments/2 times. With an infinite jerk the acceleration steps to ∓A.
// Which velocity limit a relative state (v, a) must pass: the braking jerk's sign s (−1 for the upper
// limit, +1 for the lower) and the limit `lim`; 0 when it keeps both (v and v_z within them).
[[gnu::always_inline]] inline double brake_side(double v, double a, double iJ, double vhi, double vlo,
                                                double& lim) {
  // v > vhi or v_z > vhi as max(v − vhi, v_z − vhi) > 0 (the same for finite values): in numbers, so that
  // GCC can select on it in the lanes' loops (the bools of the two calls there, merged, stop the vectoriser).
  const double vz = v + 0.5 * a * std::abs(a) * iJ;
  const double over = mx(v - vhi, vz - vhi), under = mx(vlo - v, vlo - vz);
  lim = over > 0 ? vhi : (under > 0 ? vlo : 0.0);
  return over > 0 ? -1.0 : (under > 0 ? 1.0 : 0.0);
}

// One phase of the forced braking from (v, a) back to the limit `lim` (s from brake_side): the jerk phase
// tj, the hold th at s·A, the distance covered in the mirror where the limit is the upper one (−s·dist in the
// problem's signs), and the acceleration at the end.
[[gnu::always_inline]] inline void brake_phase(double v, double a, double s, double lim, double A, double J,
                                               double iA, double iJ, double& tj, double& th, double& dist,
                                               double& a_end) {
  const bool inf = std::isinf(J);
  // In the mirror where the limit passed is the upper one: velocity u, acceleration b, limit L.
  const double u = -s * v, b = -s * a, L = -s * lim;
  double ub = b;  // acceleration at the end of the jerk phase
  tj = 0.0;
  if (inf) {
    th = (u - L) * iA;
    ub = -A;
  } else {
    const double uA = u + 0.5 * (b * b - A * A) * iJ;  // velocity when the acceleration reaches −A
    if (uA <= L) {  // back at the limit before: the later root of u + b·t − J·t²/2 = L
      tj = (b + std::sqrt(mx(0.0, b * b + 2 * J * (u - L)))) * iJ;
      th = 0.0;
    } else {
      tj = (b + A) * iJ;
      th = (uA - L) * iA;
    }
    ub = b - J * tj;
  }
  const double u1 = u + tj * (b - 0.5 * J * (inf ? 0.0 : tj));
  dist = tj * (u + tj * (0.5 * b - (inf ? 0.0 : J) * tj * detail::kSixth)) + th * (u1 - 0.5 * A * th);
  a_end = inf ? 0.0 : (th > 0 ? s * A : -s * ub);
}

// A braking phase added to the problem: its two segments, and the state and distance left after it.
inline void push_brake_phase(detail::Problem& p, double s, double lim, double tj, double th, double dist,
                             double a_end) {
  const auto k = static_cast<std::size_t>(p.nb);
  p.bdur[k] = tj, p.bjerk[k] = std::isinf(p.J) ? 0.0 : s * p.J, p.bacc[k] = p.a;
  p.bdur[k + 1] = th, p.bjerk[k + 1] = 0.0, p.bacc[k + 1] = s * p.A;
  p.nb += 2;
  p.t0 += tj + th;
  p.x0 += -s * dist;
  p.delta -= -s * dist;
  p.v = lim;
  p.a = a_end;
}

[[gnu::noinline]] void brake(detail::Problem& p) {
  for (int phase = 0;; ++phase) {
    double lim;
    const double s = brake_side(p.v, p.a, p.iJ, p.vhi, p.vlo, lim);
    if (s == 0) return;
    if (2 * phase + 2 > detail::kMaxBrakeSegments)
      throw InputError(fmt::format(
          "retarget: from velocity {} and acceleration {} (relative to the target) the axis passes its "
          "velocity limits more than {} times: jerk limit {} too small for acceleration limit {}",
          p.v0, p.a0, detail::kMaxBrakeSegments / 2, p.J, p.A));
    double tj, th, dist, a_end;
    brake_phase(p.v, p.a, s, lim, p.A, p.J, p.iA, p.iJ, tj, th, dist, a_end);
    push_brake_phase(p, s, lim, tj, th, dist, a_end);
  }
}

// The band (see the header): from a state whose acceleration opposes its velocity (decelerating) towards a
// target between the nearest stop and the stop after the acceleration is first brought to zero, the
// time-optimal profile never passes through zero acceleration before it stops: a pulse of jerk s·J
// (s = −sign a, towards zero acceleration) for τ ∈ [0, |a|/J], then the nearest stop from there (jerk −s·J,
// a hold at the limit if reached, jerk s·J back to zero). τ = 0 is the nearest stop; τ = |a|/J reaches zero
// acceleration at v_z, where the profiles through a cruise velocity begin.
inline void pulse(const detail::Problem& p, double tau, double& time, double& distance, Change* stop = nullptr,
                  double* v1 = nullptr, double* a1 = nullptr) {
  const double s = p.a < 0 ? 1.0 : -1.0, J = p.J;
  const double a = p.a + s * J * tau, v = p.v + tau * (p.a + 0.5 * s * J * tau);
  const double x = tau * (p.v + tau * (0.5 * p.a + s * J * tau * detail::kSixth));
  const Change c = change(v, a, 0.0, p.A, J, p.iA, p.iJ);
  time = tau + c.time;
  distance = x + c.distance;
  if (stop) *stop = c, *v1 = v, *a1 = a;
}

// f(x) = 0 on a bracket [lo, hi] (f of opposite signs at its ends) without derivatives: the Illinois variant
// of regula falsi, to |f| ≤ tol. For the band, which is rare.
template <class F>
double illinois(F&& f, double lo, double flo, double hi, double fhi, double tol) {
  if (flo == 0) return lo;
  if (fhi == 0) return hi;
  int side = 0;
  double x = lo;
  for (int it = 0; it < 200; ++it) {
    x = (lo * fhi - hi * flo) / (fhi - flo);
    if (!(x > std::min(lo, hi) && x < std::max(lo, hi))) x = 0.5 * (lo + hi);
    const double fx = f(x);
    if (std::abs(fx) <= tol) return x;
    if ((fx > 0) == (fhi > 0)) {
      hi = x, fhi = fx;
      if (side == -1) flo *= 0.5;
      side = -1;
    } else {
      lo = x, flo = fx;
      if (side == 1) fhi *= 0.5;
      side = 1;
    }
    if (std::abs(hi - lo) <= 1e-16 * (std::abs(lo) + std::abs(hi))) return x;
  }
  return x;
}

// The closed forms below take the limits as plain values (`Lim`) and write their results through references,
// with no throw and no loop of unknown length: the same functions serve one axis (the Problem's fields) and
// the eight lanes of Retarget's vectorised loops (retarget_lanes below), where GCC turns them into selects.
struct Lim {
  double A, J, iA, iJ;  // iJ = 0 for an infinite jerk
};
[[gnu::always_inline]] inline Lim lim(const detail::Problem& p) { return {p.A, p.J, p.iA, p.iJ}; }

// The closed piece of the branch towards delta, from the relative state (v, a) and velocity limits.
[[gnu::always_inline]] inline void closed_piece(const Lim& l, double v0, double a0, double delta, double vhi,
                                                double vlo, detail::Closed& c) {
  c.sgn = delta >= 0 ? 1.0 : -1.0;
  c.v = c.sgn * v0;
  c.a = c.sgn * a0;
  c.delta = c.sgn * delta;
  c.vmax = c.sgn > 0 ? vhi : -vlo;
  const double A = l.A, iJ = l.iJ, iA = l.iA, v = c.v, a = c.a;
  const double A2J = A * A * iJ, t1 = (A - a) * iJ, t3 = A * iJ;
  c.m = v + A2J - 0.5 * a * a * iJ;
  c.xb = mx(c.m, A2J);
  const double v1 = v + 0.5 * (A * A - a * a) * iJ;
  const double K1 = t1 * (v + t1 * (0.5 * a + l.J * t1 * detail::kSixth)), K3 = A * t3 * t3 * detail::kThird;
  c.C = K1 + K3 + t3 * v1 - 0.5 * (c.m * c.m + c.m * A2J) * iA;
  c.tau0 = t1 + 2 * t3 - c.m * iA;
}

// Whether the branch's closed piece exists (x_b below the velocity limit, a finite jerk). Not a member of
// Closed: a bool kept in the lanes' loops stops GCC vectorising them.
[[gnu::always_inline]] inline bool piece_valid(const Lim& l, const detail::Closed& c) {
  return c.xb <= c.vmax && !std::isinf(l.J);
}

// Written in place (p.closed): a struct returned and copied costs store-forwarding stalls here.
[[gnu::always_inline]] inline void closed_piece(detail::Problem& p) {
  closed_piece(lim(p), p.v, p.a, p.delta, p.vhi, p.vlo, p.closed);
}

// The two velocity changes through x on the piece, as change() gives them (in the problem's own signs).
[[gnu::always_inline]] inline void closed_changes(const Lim& l, const detail::Closed& c, double x, Change& c1,
                                                  Change& c3) {
  const double t3 = l.A * l.iJ;
  c1.d = c.sgn > 0 ? 1 : -1;
  c1.ap = l.A;
  c1.t1 = (l.A - c.a) * l.iJ;
  c1.th = mx(0.0, (x - c.m) * l.iA);
  c1.t3 = t3;
  c3.d = -c1.d;
  c3.ap = l.A;
  c3.t1 = t3;
  c3.th = mx(0.0, (x - l.A * t3) * l.iA);
  c3.t3 = t3;
  c1.time = c1.distance = c3.time = c3.distance = 0.0;  // not needed to build
}

// Time-optimal on the piece: true and (x, cruise) when the answer lies there.
[[gnu::always_inline]] inline bool closed_time_optimal(const Lim& l, const detail::Closed& c, double& x,
                                                       double& cruise) {
  if (!piece_valid(l, c)) return false;
  const double k = l.A * l.iJ;
  const double dmax = c.vmax * (c.vmax * l.iA + k) + c.C;  // D at the velocity limit
  if (dmax <= c.delta) {  // cruising at the limit for the rest of the distance
    x = c.vmax;
    cruise = (c.delta - dmax) / c.vmax;
    return true;
  }
  if (c.xb * (c.xb * l.iA + k) + c.C > c.delta) return false;  // below x_b: the general solve
  // x²/A + k·x + C − Δ = 0, the positive root (D increases on the piece).
  x = 0.5 * l.A * (std::sqrt(k * k + 4 * (c.delta - c.C) * l.iA) - k);
  x = clampv(x, c.xb, c.vmax);
  cruise = 0.0;
  return true;
}

// The same as a plan: the cruise vc in the problem's signs, its time, and the duration from the start (t0:
// the forced braking's).
[[gnu::always_inline]] inline bool optimal_closed(const Lim& l, const detail::Closed& c, double t0, double& vc,
                                                  double& cruise, double& tmin) {
  double x = 0.0;
  cruise = 0.0;
  const bool ok = closed_time_optimal(l, c, x, cruise);
  vc = c.sgn * x;
  tmin = t0 + 2 * x * l.iA + c.tau0 + cruise;
  return ok;
}

// Stretched to arrive at T on the piece: −x²/A + (k + T − τ0)·x + C − Δ = 0, the smaller root (where the
// concave left side crosses zero upwards towards the time-optimal x_opt). True when it lies in [x_b, x_opt].
// Otherwise x (NaN without a real root) is below x_b: the root of the piece's quadratic continued there, an
// estimate of the solution (in the tests' random cases within a few tenths of a percent, mostly above).
[[gnu::always_inline]] inline bool closed_stretched(const Lim& l, const detail::Closed& c, double xopt,
                                                    double T, double& x, double& cruise) {
  x = std::numeric_limits<double>::quiet_NaN();
  if (std::isinf(l.J)) return false;
  const double B = l.A * l.iJ + T - c.tau0, disc = B * B - 4 * (c.delta - c.C) * l.iA;
  if (!(disc >= 0)) return false;
  x = 0.5 * l.A * (B - std::sqrt(disc));
  if (!(piece_valid(l, c) && x >= c.xb && x <= xopt)) return false;
  cruise = T - (2 * x * l.iA + c.tau0);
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
[[gnu::always_inline]] inline bool fixed_peaks_stretched(const Lim& l, const detail::Closed& c, double d,
                                                         double x1, double x3, double xopt, double T,
                                                         double& x, double& cruise, Change& ch1, Change& ch3) {
  const double J = l.J, iJ = l.iJ, u0 = d * c.v, a0 = d * c.a;
  x = std::numeric_limits<double>::quiet_NaN();
  if (!(x3 > 0) || std::isinf(J)) return false;
  const double P1 = mn(l.A, std::sqrt(mx(0.0, J * d * (x1 - c.v) + 0.5 * a0 * a0)));
  if (!(P1 > 0) || P1 < a0) return false;
  // The first change's terms (P1 only).
  const double t1 = (P1 - a0) * iJ, ta = P1 * iJ;
  const double v1 = u0 + 0.5 * (P1 * P1 - a0 * a0) * iJ, m1 = v1 + 0.5 * P1 * ta;
  const double K1 = t1 * (u0 + t1 * (0.5 * a0 + J * t1 * detail::kSixth)), K3 = P1 * ta * ta * detail::kThird;
  const double C1P1 = P1 * (K1 + K3 + ta * v1) - 0.5 * (m1 * m1 + m1 * P1 * ta);  // C1·P1
  // The root for the stop's peak P3: the equation multiplied through by S = P1·P3 > 0 (same roots, no
  // division before the root itself); α·x² + b·x + γ = 0 (times S), the roots as q/α and γ/q (no
  // cancellation). Up to the cruise (α > 0, b < 0) the root sought is γ/q, the smaller; down to it, the one
  // nearest the estimate x1. The other belongs to the quadratic's far branch. NaN without a real root.
  auto root = [&](double P3, double& S, double& tb, double& tauS) {
    S = P1 * P3;
    tb = P3 * iJ;
    tauS = (t1 + ta + tb) * S - m1 * P3;  // τ·S
    const double alpha = 0.5 * (d * P3 + P1), b = tauS - (0.5 * (ta + tb) + T) * S,
                 gamma = c.delta * S - d * P3 * C1P1;
    const double disc = b * b - 4 * alpha * gamma;
    const double sq = std::sqrt(disc), q = -0.5 * (b + (b >= 0 ? sq : -sq));
    const double small = gamma / q, r2 = q / alpha;
    return d < 0 && std::abs(r2 - x1) < std::abs(small - x1) ? r2 : small;
  };
  double S, tb, tauS;
  const double P3e = mn(l.A, std::sqrt(J * x3));
  x = root(P3e, S, tb, tauS);
  // Down to the cruise, a root below the stop's estimate (its hold negative: the estimate x3 was too high)
  // is solved once more with the stop's peak from that root, 1 % softer, the first change's kept: in the
  // tests' random cases that settles most of them, and leaves every other root as it was.
  const bool again = d < 0 && x > 0 && x < P3e * tb;
  const double P3 = again ? mn(l.A, std::sqrt(0.99 * J * x)) : P3e;
  if (again) x = root(P3, S, tb, tauS);  // x: also the next solve's estimate
  // Both holds and the cruise ≥ 0 (the latter times S), within the velocity limit and the optimum.
  if (!(x > 0 && x <= xopt * (1 + 1e-12) && x <= c.vmax && d * x - m1 >= -1e-12 * P1 &&
        x - P3 * tb >= -1e-12 * P3 && T * S - x * (d * P3 + P1) - tauS >= -1e-12 * S))
    return false;
  const double i1 = 1.0 / P1, i3 = 1.0 / P3;
  const double th1 = (d * x - m1) * i1, th3 = (x - P3 * tb) * i3;
  cruise = T - (x * (d * i1 + i3) + tauS * i1 * i3);
  ch1.d = (c.sgn > 0 ? 1 : -1) * d;
  ch1.ap = P1;
  ch1.t1 = t1;
  ch1.th = mx(0.0, th1);
  ch1.t3 = ta;
  ch3.d = c.sgn > 0 ? -1 : 1;
  ch3.ap = P3;
  ch3.t1 = tb;
  ch3.th = mx(0.0, th3);
  ch3.t3 = tb;
  ch1.time = ch1.distance = ch3.time = ch3.distance = 0.0;  // not needed to build
  return true;
}

// The closed forms of a stretch (stretch() below has the rest): on the closed piece; else with fixed peaks
// up to the cruise when the closed piece's root x_q lies at or above v_z, else down to it (a cruise below
// v_z, where the acceleration can first be zero: in the tests' random cases this tells the two apart every
// time), the peaks 1 % softer than the bang-bang's at the estimate. Each solve's root is the next one's
// estimate, three solves at most in a direction (down, a solve also corrects its stop's peak once:
// fixed_peaks_stretched); the other direction is tried when the first fails. none when all fail. vc, T and x
// in the problem's own signs (T from the end of any braking).
//
// The first steps (the closed piece, then one solve in the first direction), which Retarget's lanes take on
// all axes at once: no loop, so that GCC vectorises them. xq: the closed piece's root, for the rest.
[[gnu::always_inline]] inline double down_start(double xq, double vz) { return xq > 0 && xq < vz ? xq : 0.5 * vz; }
// The peaks' estimates, as the bang-bang's there (fixed_peaks_stretched's x1, x3): up, from the largest of
// x_q, v_z and 0.1 % of the optimum, 1 % below; down from y, 1 % above (at most v_z) and below.
[[gnu::always_inline]] inline double up_estimate(double xq, double vz, double xopt) {
  return 0.99 * mx(mx(std::isnan(xq) ? 0.0 : xq, vz), 1e-3 * xopt);
}
[[gnu::always_inline]] inline bool up_step(const Lim& l, const detail::Closed& c, double xopt, double vz,
                                           double xq, double T, double& x, double& cruise, Change* changes) {
  const double est = up_estimate(xq, vz, xopt);
  return fixed_peaks_stretched(l, c, 1, est, est, xopt, T, x, cruise, changes[0], changes[1]);
}
[[gnu::always_inline]] inline void down_estimates(double y, double vz, double& x1, double& x3) {
  x1 = mn(vz, 1.01 * y);
  x3 = 0.99 * y;
}
[[gnu::always_inline]] inline bool down_step(const Lim& l, const detail::Closed& c, double xopt, double vz,
                                             double y, double T, double& x, double& cruise, Change* changes) {
  double x1, x3;
  down_estimates(y, vz, x1, x3);
  return fixed_peaks_stretched(l, c, -1, x1, x3, xopt, T, x, cruise, changes[0], changes[1]);
}
// One solve, up or down as the first direction is (the two steps above in one, for the lanes: a loop with
// both would compute both).
[[gnu::always_inline]] inline detail::Method stretch_first(const Lim& l, const detail::Closed& c, double vc,
                                                           double T, double& x, double& cruise,
                                                           Change* changes, double& xq) {
  using detail::Method;
  const bool on_piece = closed_stretched(l, c, c.sgn * vc, T, x, cruise);
  xq = x;
  if (on_piece) {
    x *= c.sgn;
    return Method::closed;
  }
  const double xopt = c.sgn * vc, vz = c.v + 0.5 * c.a * std::abs(c.a) * l.iJ, y = down_start(xq, vz);
  const bool up = xq >= vz;
  if (!up && !(y > 0 && y < vz)) return Method::none;  // no solve down
  const double est = up_estimate(xq, vz, xopt);
  double d1, d3;
  down_estimates(y, vz, d1, d3);
  const double x1 = up ? est : d1, x3 = up ? est : d3;
  if (!fixed_peaks_stretched(l, c, up ? 1.0 : -1.0, x1, x3, xopt, T, x, cruise, changes[0], changes[1]))
    return Method::none;
  x *= c.sgn;
  return up ? Method::fixed_up : Method::fixed_down;
}
// The rest, after stretch_first() found none (xq its closed root, x its last root).
inline detail::Method stretch_rest(const Lim& l, const detail::Closed& c, double vc, double T, double xq,
                                   double& x, double& cruise, Change* changes) {
  using detail::Method;
  const double xopt = c.sgn * vc, vz = c.v + 0.5 * c.a * std::abs(c.a) * l.iJ, y0 = down_start(xq, vz);
  // Down from y: `steps` solves at most, each from the last one's root; up the same, from estimates at or
  // above v_z.
  auto down = [&](double y, int steps) {
    for (int k = 0; k < steps && y > 0 && y < vz; ++k, y = x)
      if (down_step(l, c, xopt, vz, y, T, x, cruise, changes)) return true;
    return false;
  };
  auto up = [&](double y, int steps) {
    for (int k = 0; k < steps && y > 0; ++k, y = x)
      if (up_step(l, c, xopt, vz, y, T, x, cruise, changes)) return true;
    return false;
  };
  if (xq >= vz) {  // up failed (its root now in x): two more solves up, then down, three
    if (up(x, 2)) {
      x *= c.sgn;
      return Method::fixed_up;
    }
    if (down(y0, 3)) {
      x *= c.sgn;
      return Method::fixed_down;
    }
    return Method::none;
  }
  // Down failed (after one solve from y0, its root now in x, or none when y0 was outside (0, v_z)): two more
  // solves down, then up.
  if (y0 > 0 && y0 < vz && down(x, 2)) {
    x *= c.sgn;
    return Method::fixed_down;
  }
  if (up_step(l, c, xopt, vz, xq, T, x, cruise, changes)) {
    x *= c.sgn;
    return Method::fixed_up;
  }
  return Method::none;
}

inline detail::Method stretch_closed(const Lim& l, const detail::Closed& c, double vc, double T, double& x,
                                     double& cruise, Change* changes) {
  double xq;
  const detail::Method first = stretch_first(l, c, vc, T, x, cruise, changes, xq);
  return first != detail::Method::none ? first : stretch_rest(l, c, vc, T, xq, x, cruise, changes);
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
    vc = solve(fdf, hi, fhi, vhi, fl, kSecant, p.tol);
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
    vc = solve(fdf, vlo, fl, lo, flo, kSecant, p.tol);
    return;
  }
  // The band between the nearest stop (vc = 0) and the stop after the acceleration first reaches zero
  // (vc = v_z): the pulse's τ (τ = 0 is vc = 0, τ = |a|/J is vc = v_z).
  const double tmax = std::abs(p.a) * p.iJ;
  const double g0 = vz >= 0 ? flo : fhi, gmax = vz >= 0 ? fhi : flo;
  auto g = [&](double tau) {
    double t, d;
    pulse(p, tau, t, d);
    return d - p.delta;
  };
  p.tau = illinois(g, 0.0, g0, tmax, gmax, p.tol);
  vc = 0.0;
}

// For an axis whose time-optimal profile is the band's: the profiles through a cruise velocity x between 0
// and v_z reach the same target only from a longer duration, that of x* where D(x*) = Δ with no cruise
// (`tgap`, the forced braking included); between the optimum and tgap no profile of ours arrives.
void band_gap(const detail::Problem& p, double& xstar, double& tgap) {
  const double vz = p.v + 0.5 * p.a * std::abs(p.a) * p.iJ;
  const double lo = std::min(vz, 0.0), hi = std::max(vz, 0.0);
  auto fdf = [&](double x, double& fx, double& dfx, double& d2fx) {
    double t, dt;
    p.eval(x, t, fx, dt, dfx);
    fx -= p.delta;
    d2fx = 0.0;
  };
  const double flo = p.distance(lo) - p.delta, fhi = p.distance(hi) - p.delta;
  xstar = solve(fdf, lo, flo, hi, fhi, std::numeric_limits<double>::quiet_NaN(), p.tol);
  double t, d;
  p.eval(xstar, t, d);
  tgap = p.t0 + t;
}

// Time-optimal cruise velocity vc, cruise time and duration: true when found in closed form (vc then lies on
// the closed piece); `closed_forms` false: by root finding only (the tests compare the two).
[[gnu::always_inline]] inline bool time_optimal(const detail::Problem& p, double& vc, double& cruise,
                                                double& tmin, bool closed_forms) {
  if (closed_forms && optimal_closed(lim(p), p.closed, p.t0, vc, cruise, tmin)) return true;
  if (p.delta == 0 && p.v == 0 && p.a == 0) {  // at rest on its target: nothing to plan
    vc = cruise = 0.0;
    tmin = p.t0;
    return false;
  }
  time_optimal_general(p, vc, cruise);
  if (!std::isnan(p.tau)) {
    double d;
    pulse(p, p.tau, tmin, d);
    tmin += p.t0;
    return false;
  }
  double t = p.t0 + p.last_time;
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
  x = solve(FdF, 0.0, f0, vc, fc, std::numeric_limits<double>::quiet_NaN(), p.tol);
  double tx, dx;
  p.eval(x, tx, dx);
  cruise = duration - tx;
  return cruise >= -1e-12 && std::abs(x * cruise - (p.delta - dx)) <= 1e-9;
}

// Whether an axis whose optimum takes tmin is stretched to the duration T (else it keeps its optimum).
[[gnu::always_inline]] inline bool needs_stretch(double tmin, double T) { return tmin < T - 1e-12; }

// An axis's input checked (InputError naming the value and its limit): the one check of both paths.
inline void check_input(const State& from, double target, double target_velocity, const Limits& l) {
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
}

// The axis in the frame of its target: relative velocity v and acceleration a (zero with an infinite jerk,
// else within ±A: the check above lets 1e-9 more through), distance to go, the relative velocity limits.
[[gnu::always_inline]] inline void target_frame(const State& from, double target, double target_velocity,
                                                const Limits& l, double& v, double& a, double& delta,
                                                double& vhi, double& vlo) {
  v = from.velocity - target_velocity;
  a = std::isinf(l.jerk) ? 0.0 : clampv(from.acceleration, -l.acceleration, l.acceleration);
  delta = target - from.position;
  vhi = l.velocity - target_velocity;
  vlo = -l.velocity - target_velocity;
}

// Whether the state must pass a velocity limit (the forced braking, brake()): beyond one, or beyond it once
// the acceleration is brought to zero.
[[gnu::always_inline]] inline bool must_brake(double v, double a, double iJ, double vhi, double vlo) {
  double lim;
  return brake_side(v, a, iJ, vhi, vlo, lim) != 0;
}

// The solves' tolerance (Problem::tol) from the distance to go, the velocity and 1/A.
[[gnu::always_inline]] inline double tolerance(double delta, double v, double iA) {
  return clampv(1e-10 * (std::abs(delta) + v * v * iA), 1e-19, kTolerance);
}

// Written in place, for the same reason.
// The problem of an input already checked (check_input).
[[gnu::always_inline]] inline void checked_problem(detail::Problem& p, const State& from, double target,
                                                   double target_velocity, const Limits& l) {
  p.last_vc = std::numeric_limits<double>::quiet_NaN();
  target_frame(from, target, target_velocity, l, p.v, p.a, p.delta, p.vhi, p.vlo);
  p.A = l.acceleration;
  p.J = l.jerk;
  p.iA = 1.0 / l.acceleration;
  p.iJ = 1.0 / l.jerk;  // 0 for an infinite jerk
  p.v0 = p.v, p.a0 = p.a, p.t0 = p.x0 = 0.0, p.nb = 0;
  p.tau = std::numeric_limits<double>::quiet_NaN();
  if (must_brake(p.v, p.a, p.iJ, p.vhi, p.vlo)) [[unlikely]]
    brake(p);
  p.tol = tolerance(p.delta, p.v, p.iA);
  closed_piece(p);  // for an infinite jerk too (its values then unused: piece_valid false)
}

[[gnu::always_inline]] inline void problem(detail::Problem& p, const State& from, double target,
                                           double target_velocity, const Limits& l) {
  check_input(from, target, target_velocity, l);
  checked_problem(p, from, target, target_velocity, l);
}

}  // namespace

namespace {
// The cruise x (relative, the problem's signs) at which the axis arrives at T > tmin (vc, tmin its
// time-optimal cruise and duration): D(x) + x·(T − t(x)) = Δ for x between 0 and vc. By the closed forms
// (stretch_closed), else by root finding (`closed_forms` false: root finding only). `changes` receives the
// two velocity changes for the fixed peaks.
detail::Method stretch(const detail::Problem& p, double vc, double tmin, double T, bool closed_forms,
                       double& x, double& cruise, Change* changes) {
  T -= p.t0;  // the profile proper starts after the forced braking
  tmin -= p.t0;
  if (closed_forms) {
    const detail::Method m = stretch_closed(lim(p), p.closed, vc, T, x, cruise, changes);
    if (m != detail::Method::none) return m;
  }
  return stretched_general(p, vc, tmin, T, x, cruise) ? detail::Method::root_finding : detail::Method::none;
}

// The same for an axis whose first steps the lanes took (no braking, not the band): from their closed root
// xq and last root x on.
detail::Method stretch_after_lanes(const detail::Problem& p, double vc, double tmin, double T, double xq,
                                   double& x, double& cruise, Change* changes) {
  T -= p.t0;  // as in stretch()
  tmin -= p.t0;
  const detail::Method m = stretch_rest(lim(p), p.closed, vc, T, xq, x, cruise, changes);
  if (m != detail::Method::none) return m;
  return stretched_general(p, vc, tmin, T, x, cruise) ? detail::Method::root_finding : detail::Method::none;
}
}  // namespace

// The plan of an axis whose time-optimal profile (cruise vc, duration tmin) is stretched to T > tmin: the
// cruise x found by the returned method, or none when no profile of ours takes T (then `gap` is the
// shortest duration above tmin that has one, for an axis in the band; NaN otherwise).
detail::Method stretch_axis(const detail::Problem& p, double vc, double tmin, double T, bool closed_forms,
                            double& x, double& cruise, Change* changes, double& gap) {
  gap = std::numeric_limits<double>::quiet_NaN();
  if (std::isnan(p.tau)) return stretch(p, vc, tmin, T, closed_forms, x, cruise, changes);
  double xstar, tgap;
  band_gap(p, xstar, tgap);
  if (T < tgap - 1e-12) {
    gap = tgap;
    return detail::Method::none;
  }
  if (T <= tgap + 1e-12) {  // the band's x* itself, with no cruise
    x = xstar;
    cruise = std::max(0.0, T - tgap);
    return detail::Method::root_finding;
  }
  return stretch(p, xstar, tgap, T, closed_forms, x, cruise, changes);
}

detail::AxisPlan detail::plan_axis(const State& from, double target, double target_velocity,
                                   const Limits& limits, double duration, bool closed_forms) {
  detail::Problem p;
  problem(p, from, target, target_velocity, limits);
  AxisPlan r;
  double vc, cruise, tmin;
  r.method = time_optimal(p, vc, cruise, tmin, closed_forms) ? Method::closed : Method::root_finding;
  r.cruise_velocity = vc;
  r.duration = tmin;
  if (needs_stretch(tmin, duration)) {
    Change changes[2];
    double x, gap;
    r.method = stretch_axis(p, vc, tmin, duration, closed_forms, x, cruise, changes, gap);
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

// The segments of a plan, integrated exactly in the target's frame r = x − v_f·t from r(0) = x(0): first the
// forced braking, then N segments (duration, jerk, acceleration at the start). The velocity is set
// exactly to `junction_v` at the end of segment `junction` (the cruise's start; −1: none) and to the braked
// velocity after the braking. Segments of zero duration are kept (at() steps over them): no branch on which
// exist, and every store at a fixed place.
std::size_t StateProfile::emit_braking(const detail::Problem& p, double& x, double& v, double& t) {
  std::size_t k = 0;
  for (int b = 0; b < p.nb; ++b, ++k) {
    const auto B = static_cast<std::size_t>(b);
    const double d = p.bdur[B], a = p.bacc[B], j = p.bjerk[B];
    t_[k] = t;
    j_[k] = j;
    s_[k] = Start{x, v, a};
    x += d * (v + d * (a / 2 + d * j * detail::kSixth));
    v += d * (a + d * j / 2);
    t += d;
  }
  v = p.v;  // exact at the end of the braking
  return k;
}

template <int N>
[[gnu::always_inline]] inline void StateProfile::emit(const detail::Problem& p, const double* dur,
                                                      const double* jerk, const double* acc, int junction,
                                                      double junction_v) {
  double x = from_.position, v = p.v0, t = 0.0;
  std::size_t k = 0;
  if (p.nb > 0) [[unlikely]]
    k = emit_braking(p, x, v, t);
  for (int i = 0; i < N; ++i, ++k) {
    const double d = nonnegative(dur[i]);  // NaN → 0 too
    t_[k] = t;
    j_[k] = jerk[i];
    s_[k] = Start{x, v, acc[i]};
    x += d * (v + d * (acc[i] / 2 + d * jerk[i] * detail::kSixth));
    v = i == junction ? junction_v : v + d * (acc[i] + d * jerk[i] / 2);
    t += d;
  }
  n_ = static_cast<int>(k);
  t_[k] = t;
}

void StateProfile::build(const detail::Problem& p, double vc, double cruise_time, bool closed,
                         const Change* changes) {
  cruise_ = vc;
  Change c1, c3;
  if (changes) {
    c1 = changes[0];
    c3 = changes[1];
  } else if (closed) {
    closed_changes(lim(p), p.closed, p.closed.sgn * vc, c1, c3);
  } else {
    c1 = vc == p.last_vc ? p.last : change(p.v, p.a, vc, p.A, p.J, p.iA, p.iJ);
    c3 = change(vc, 0.0, 0.0, p.A, p.J, p.iA, p.iJ);
  }
  const double J = std::isinf(p.J) ? 0.0 : p.J;
  const double dur[7] = {c1.t1, c1.th, c1.t3, cruise_time, c3.t1, c3.th, c3.t3};
  const double jerk[7] = {c1.d * J, 0.0, -c1.d * J, 0.0, c3.d * J, 0.0, -c3.d * J};
  const double acc[7] = {p.a, c1.d * c1.ap, c1.d * c1.ap, 0.0, 0.0, c3.d * c3.ap, c3.d * c3.ap};
  emit<7>(p, dur, jerk, acc, 2, vc);
}

void StateProfile::build_band(const detail::Problem& p) {
  cruise_ = 0.0;
  band_ = true;
  Change c;
  double t, d, v1, a1;
  pulse(p, p.tau, t, d, &c, &v1, &a1);
  const double s = p.a < 0 ? 1.0 : -1.0;
  const double dur[4] = {p.tau, c.t1, c.th, c.t3};
  const double jerk[4] = {s * p.J, c.d * p.J, 0.0, -c.d * p.J};
  const double acc[4] = {p.a, a1, c.d * c.ap, c.d * c.ap};
  emit<4>(p, dur, jerk, acc, -1, 0.0);
}

void StateProfile::build_optimal(const detail::Problem& p, double vc, double cruise_time, bool closed) {
  if (std::isnan(p.tau))
    build(p, vc, cruise_time, closed);
  else
    build_band(p);
}

StateProfile::StateProfile(const State& from, double target, double target_velocity, const Limits& l)
    : from_(from), limits_(l), target_(target), target_velocity_(target_velocity) {
  detail::Problem p;
  problem(p, from, target, target_velocity, l);
  double vc = 0, cruise = 0, tmin = 0;
  const bool closed = time_optimal(p, vc, cruise, tmin, true);
  build_optimal(p, vc, cruise, closed);
}

StateProfile::StateProfile(const State& from, double target, double target_velocity, const Limits& l,
                           double duration)
    : StateProfile(from, target, target_velocity, l) {
  retime(duration);
}

StateProfile StateProfile::stop(const State& from, const Limits& l) {
  detail::Problem p;
  problem(p, from, from.position, 0.0, l);
  // After any forced braking, the nearest stop from the braked state.
  return StateProfile(
      from, from.position + p.x0 + change(p.v, p.a, 0.0, p.A, p.J, p.iA, p.iJ).distance, 0.0, l);
}

void StateProfile::retime(double duration) {
  const double tmin = this->duration();
  if (!needs_stretch(tmin, duration) || !std::isfinite(duration)) return;
  detail::Problem p;
  problem(p, from_, target_, target_velocity_, limits_);
  if (band_) {  // the band's τ again (stretch_axis needs to know the optimum was the band's)
    double vc, cruise, t;
    time_optimal(p, vc, cruise, t, true);
  }
  double x, cruise, gap;
  Change changes[2];
  const detail::Method m = stretch_axis(p, cruise_, tmin, duration, true, x, cruise, changes, gap);
  if (m != detail::Method::none)
    build_stretched(p, m, x, cruise, changes);
  else
    wait_on_target(tmin, duration);
}

void StateProfile::build_stretched(const detail::Problem& p, detail::Method m, double x, double cruise,
                                   const Change* changes) {
  band_ = false;
  build(p, x, std::max(0.0, cruise), m == detail::Method::closed,
        m == detail::Method::fixed_up || m == detail::Method::fixed_down ? changes : nullptr);
}

void StateProfile::wait_on_target(double tmin, double duration) {
  arrives_ = false;
  // A last segment at rest relative to the target, from where the profile ends.
  const auto k = static_cast<std::size_t>(n_);
  s_[k] = Start{target_, 0.0, 0.0};
  j_[k] = 0.0;
  t_[k] = tmin;
  ++n_;
  t_[k + 1] = duration;
}

StateProfile& StateProfile::operator=(const StateProfile& o) {
  from_ = o.from_;
  limits_ = o.limits_;
  n_ = o.n_;
  target_ = o.target_;
  target_velocity_ = o.target_velocity_;
  cruise_ = o.cruise_;
  arrives_ = o.arrives_;
  band_ = o.band_;
  const auto n = static_cast<std::size_t>(std::clamp(n_, 0, detail::kMaxSegments));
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

namespace {
// Retarget's axes in eight lanes (kMaxAxes), a structure of arrays. The common path runs on every lane at
// once, in two loops that GCC vectorises (-O3; this file compiled with -fno-math-errno -fno-trapping-math and
// a larger if-conversion limit: src/CMakeLists.txt), calling the same functions as one axis's path: the
// time-optimal plan on the closed piece or cruising at the velocity limit, after one phase of the forced
// braking where the state needs it, then the stretch's first steps (the closed piece, one fixed-peaks solve).
// An axis the lanes do not settle (braked past both limits, a short move off the piece, the band, a stretch
// that needs a second solve or root finding) goes on one by one (problem(),
// time_optimal(), stretch_after_lanes(), stretch_axis()), deciding every case as a single StateProfile does:
// the lanes only take the first steps of that path, for all axes together. A short move's time-optimal plan,
// found one by one, goes back into its lane for the stretch pass (not the band's, nor after two braking
// phases: there the lane's problem is not the axis's). Lanes past the axes' count repeat
// the first axis. In the loops, flags are numbers (1 or 0) and results are chosen by selects: a bool kept or
// selected there stops the vectoriser.
constexpr int kLanes = kMaxAxes;
struct alignas(64) Lanes {
  // In: the relative frame (target_frame) and the limits.
  double v[kLanes], a[kLanes], delta[kLanes], vhi[kLanes], vlo[kLanes], A[kLanes], J[kLanes];
  // The time-optimal pass: the problem's derived values, the plan, and `fast` 1 where it settled the plan
  // (after one braking phase at most; on the closed piece, `on_piece` 1, or cruising at the velocity limit),
  // else 0 (the axis's path plans it). `framed` 1 where the lane's problem is the axis's (one braking phase at
  // most, and none in the pass without it): there `planned` is set 1 once the lane holds the axis's
  // time-optimal plan, from this pass (`fast`) or from the axis's own path (vc, tmin written back; not the
  // band's), for the stretch pass.
  double iA[kLanes], iJ[kLanes], tol[kLanes];
  // The forced braking's phase (brake_side's s, 0 for none, and limit; brake_phase's results) and its time.
  double bs[kLanes], blim[kLanes], btj[kLanes], bth[kLanes], bdist[kLanes], ba[kLanes], t0[kLanes];
  double sgn[kLanes], cv[kLanes], ca[kLanes], cdelta[kLanes], vmax[kLanes], xb[kLanes], m[kLanes], C[kLanes],
      tau0[kLanes];
  double vc[kLanes], cruise[kLanes], tmin[kLanes], on_piece[kLanes], fast[kLanes], framed[kLanes],
      planned[kLanes];
  // The stretch pass to a common duration: the Method (as a number; none: the axis's path), the cruise and
  // its time, the two velocity changes (fixed peaks).
  double method[kLanes], x[kLanes], xcruise[kLanes], xq[kLanes];  // x: the last root where none
  double c1d[kLanes], c1ap[kLanes], c1t1[kLanes], c1th[kLanes], c1t3[kLanes];
  double c3d[kLanes], c3ap[kLanes], c3t1[kLanes], c3th[kLanes], c3t3[kLanes];
};

[[gnu::always_inline]] inline detail::Closed closed_lane(const Lanes& L, int i) {
  return {L.sgn[i], L.cv[i], L.ca[i], L.cdelta[i], L.vmax[i], L.xb[i], L.m[i], L.C[i], L.tau0[i]};
}

// `Brake`: with the forced braking's phase; without it (a square root less on every lane), a lane that needs
// it is left to the one-by-one path.
template <bool Brake>
[[gnu::always_inline]] inline void optimal_lanes_body(Lanes& L) {
  for (int i = 0; i < kLanes; ++i) {
    const Lim l{L.A[i], L.J[i], 1.0 / L.A[i], 1.0 / L.J[i]};
    const double v0 = L.v[i], a0 = L.a[i], vhi = L.vhi[i], vlo = L.vlo[i];
    // One phase of the forced braking where the state must pass a limit (computed everywhere, taken where
    // s ≠ 0); a state that must pass the other limit after it goes one by one.
    double lim, lim2, tj, th, bd, a_end;
    const double s = Brake ? brake_side(v0, a0, l.iJ, vhi, vlo, lim) : 0.0;
    if (Brake) {
      brake_phase(v0, a0, s != 0 ? s : -1.0, s != 0 ? lim : vhi, l.A, l.J, l.iA, l.iJ, tj, th, bd, a_end);
    } else {
      lim = tj = th = bd = a_end = 0.0;
    }
    const double v = s != 0 ? lim : v0, a = s != 0 ? a_end : a0;
    const double delta = s != 0 ? L.delta[i] - (-s * bd) : L.delta[i], t0 = s != 0 ? tj + th : 0.0;
    detail::Closed c;
    closed_piece(l, v, a, delta, vhi, vlo, c);
    double vc, cruise, tmin;
    // Flags as numbers 1 or 0, multiplied: a select between bools stops GCC vectorising the loop.
    const double on_piece = optimal_closed(l, c, t0, vc, cruise, tmin) ? 1.0 : 0.0;
    // Off the piece, a move long enough to cruise at the velocity limit towards the target, as
    // time_optimal_general() first tries (one evaluation of the two changes at the limit).
    const double lv = delta >= 0 ? vhi : vlo;
    Change c1;
    double tl, dl;
    two_changes(v, a, lv, l.A, l.J, l.iA, l.iJ, c1, tl, dl);
    const double f = dl - delta, at_limit = (delta >= 0 ? -f : f) >= 0 ? 1.0 : 0.0;  // D(lv) at most Δ
    const double lcruise = delta >= 0 ? -f / lv : f / -lv;
    const double once = brake_side(v, a, l.iJ, vhi, vlo, lim2) != 0 ? 0.0 : 1.0;
    L.iA[i] = l.iA;
    L.iJ[i] = l.iJ;
    L.tol[i] = tolerance(delta, v, l.iA);
    L.bs[i] = s, L.blim[i] = lim, L.btj[i] = tj, L.bth[i] = th, L.bdist[i] = bd, L.ba[i] = a_end;
    L.t0[i] = t0;
    L.sgn[i] = c.sgn, L.cv[i] = c.v, L.ca[i] = c.a, L.cdelta[i] = c.delta, L.vmax[i] = c.vmax;
    L.xb[i] = c.xb, L.m[i] = c.m, L.C[i] = c.C, L.tau0[i] = c.tau0;
    L.vc[i] = on_piece != 0 ? vc : lv;
    L.cruise[i] = on_piece != 0 ? cruise : lcruise;
    L.tmin[i] = on_piece != 0 ? tmin : t0 + tl + lcruise;
    L.on_piece[i] = on_piece * once;
    L.fast[i] = L.planned[i] = (on_piece != 0 ? 1.0 : at_limit) * once;
    L.framed[i] = once;
  }
}

[[gnu::always_inline]] inline void stretch_lanes_body(Lanes& L, double T) {
  for (int i = 0; i < kLanes; ++i) {
    const Lim l{L.A[i], L.J[i], L.iA[i], L.iJ[i]};
    const detail::Closed c = closed_lane(L, i);
    double x = 0.0, cruise = 0.0;
    Change ch[2] = {};
    double xq = 0.0;
    const detail::Method m = L.planned[i] != 0 && needs_stretch(L.tmin[i], T)
                                 ? stretch_first(l, c, L.vc[i], T - L.t0[i], x, cruise, ch, xq)
                                 : detail::Method::none;
    L.method[i] = static_cast<double>(m);
    L.x[i] = x, L.xcruise[i] = cruise, L.xq[i] = xq;
    L.c1d[i] = ch[0].d, L.c1ap[i] = ch[0].ap, L.c1t1[i] = ch[0].t1, L.c1th[i] = ch[0].th, L.c1t3[i] = ch[0].t3;
    L.c3d[i] = ch[1].d, L.c3ap[i] = ch[1].ap, L.c3t1[i] = ch[1].t1, L.c3th[i] = ch[1].th, L.c3t3[i] = ch[1].t3;
  }
}

// The loops compiled for AVX2 with FMA and for AVX-512, chosen at run time by what the processor supports
// (the functions above are inlined into each). On any other processor (SSE2 only; not x86-64) every axis
// goes one by one: the same loops with two lanes a register took longer than that (README, "Performance").
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#define DISHMOTION_RETARGET_X86 1
[[gnu::target("avx2,fma")]] void optimal_lanes_avx2(Lanes& L, bool brake) {
  brake ? optimal_lanes_body<true>(L) : optimal_lanes_body<false>(L);
}
[[gnu::target("avx2,fma")]] void stretch_lanes_avx2(Lanes& L, double T) { stretch_lanes_body(L, T); }
[[gnu::target("avx512f,avx512dq,avx512vl,avx2,fma")]] void optimal_lanes_avx512(Lanes& L, bool brake) {
  brake ? optimal_lanes_body<true>(L) : optimal_lanes_body<false>(L);
}
[[gnu::target("avx512f,avx512dq,avx512vl,avx2,fma")]] void stretch_lanes_avx512(Lanes& L, double T) {
  stretch_lanes_body(L, T);
}
#endif

detail::LanesIsa best_lanes_isa() {
#ifdef DISHMOTION_RETARGET_X86
  __builtin_cpu_init();
  const bool avx2 = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  if (avx2 && __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512dq") &&
      __builtin_cpu_supports("avx512vl"))
    return detail::LanesIsa::avx512;
  if (avx2) return detail::LanesIsa::avx2;
#endif
  return detail::LanesIsa::baseline;
}
const detail::LanesIsa kBestLanesIsa = best_lanes_isa();
std::atomic<detail::LanesIsa> lanes_isa_in_use{kBestLanesIsa};

// The time-optimal pass, with the braking when `brake` (a hint: see Retarget's constructor); false when
// there are no lanes (every axis then goes one by one).
bool optimal_lanes(Lanes& L, bool brake) {
#ifdef DISHMOTION_RETARGET_X86
  switch (lanes_isa_in_use.load(std::memory_order_relaxed)) {
    case detail::LanesIsa::avx512:
      optimal_lanes_avx512(L, brake);
      return true;
    case detail::LanesIsa::avx2:
      optimal_lanes_avx2(L, brake);
      return true;
    case detail::LanesIsa::baseline:
      break;
  }
#endif
  (void)L, (void)brake;
  return false;
}
void stretch_lanes(Lanes& L, double T) {
#ifdef DISHMOTION_RETARGET_X86
  switch (lanes_isa_in_use.load(std::memory_order_relaxed)) {
    case detail::LanesIsa::avx512:
      return stretch_lanes_avx512(L, T);
    case detail::LanesIsa::avx2:
      return stretch_lanes_avx2(L, T);
    case detail::LanesIsa::baseline:
      break;
  }
#endif
  (void)L, (void)T;
}

// A lane's problem (framed: one braking phase at most) as one axis's Problem, for the time-optimal root
// finding, the stretch and the build: what problem() gives for such a state.
void problem_from_lane(const Lanes& L, int i, detail::Problem& p) {
  p.v = p.v0 = L.v[i];
  p.a = p.a0 = L.a[i];
  p.delta = L.delta[i];
  p.A = L.A[i], p.J = L.J[i], p.iA = L.iA[i], p.iJ = L.iJ[i];
  p.vhi = L.vhi[i], p.vlo = L.vlo[i];
  p.nb = 0;
  p.t0 = p.x0 = 0.0;
  if (L.bs[i] != 0) push_brake_phase(p, L.bs[i], L.blim[i], L.btj[i], L.bth[i], L.bdist[i], L.ba[i]);
  p.closed = closed_lane(L, i);
  p.tol = L.tol[i];
  p.tau = p.last_vc = std::numeric_limits<double>::quiet_NaN();
}
}  // namespace

detail::LanesIsa detail::lanes_isa() { return lanes_isa_in_use.load(std::memory_order_relaxed); }
detail::LanesIsa detail::use_lanes_isa(LanesIsa isa) {
  const LanesIsa chosen = static_cast<int>(isa) <= static_cast<int>(kBestLanesIsa) ? isa : kBestLanesIsa;
  lanes_isa_in_use.store(chosen, std::memory_order_relaxed);
  return chosen;
}

Retarget::Retarget(int axes, const State* from, const double* target, const double* target_velocity,
                   const Limits* limits, bool synchronize) {
  if (axes < 1 || axes > kMaxAxes)
    throw InputError(fmt::format("retarget: {} axes: must be 1 to {}", axes, kMaxAxes));
  n_ = axes;
  // The inputs checked and put in lanes; the time-optimal pass on every lane; then the lanes it did not
  // settle planned one by one, with no profile built yet.
  Lanes L;
  bool brake_hint = false;
  for (int i = 0; i < kLanes; ++i) {
    const int k = i < n_ ? i : 0;
    const double tv = target_velocity ? target_velocity[k] : 0.0;
    if (i < n_) {
      try {
        check_input(from[k], target[k], tv, limits[k]);
      } catch (const InputError& e) {
        throw InputError(fmt::format("axis {}: {}", i, e.what()));
      }
      p_[static_cast<std::size_t>(i)].init(from[k], target[k], tv, limits[k]);
    }
    target_frame(from[k], target[k], tv, limits[k], L.v[i], L.a[i], L.delta[i], L.vhi[i], L.vlo[i]);
    L.A[i] = limits[k].acceleration;
    L.J[i] = limits[k].jerk;
    // Whether an axis may need the forced braking, without the division by J: only which variant of the
    // lanes' pass runs. The lanes decide it (brake_side); one the hint missed goes one by one.
    const double v = L.v[i], a2 = 0.5 * L.a[i] * std::abs(L.a[i]), J = L.J[i];
    brake_hint = brake_hint || v > L.vhi[i] || v < L.vlo[i] || a2 >= J * (L.vhi[i] - v) ||
                 -a2 >= J * (v - L.vlo[i]);
  }
  const bool lanes = optimal_lanes(L, brake_hint);
  std::array<detail::Problem, kMaxAxes> pr;
  std::array<double, kMaxAxes> vc{}, cruise{}, tmin{};
  std::array<bool, kMaxAxes> closed{};
  for (int i = 0; i < n_; ++i) {
    const auto I = static_cast<std::size_t>(i);
    if (lanes && L.fast[i] != 0) {
      problem_from_lane(L, i, pr[I]);
      vc[I] = L.vc[i], cruise[I] = L.cruise[i], tmin[I] = L.tmin[i], closed[I] = L.on_piece[i] != 0;
    } else {
      // Its problem from the lane where the lane's is the axis's (not made twice), else made anew.
      if (lanes && L.framed[i] != 0) {
        problem_from_lane(L, i, pr[I]);
      } else {
        const double tv = target_velocity ? target_velocity[i] : 0.0;
        checked_problem(pr[I], from[i], target[i], tv, limits[i]);  // checked above
      }
      closed[I] = time_optimal(pr[I], vc[I], cruise[I], tmin[I], true);
      // Its plan into the lanes for the stretch pass, where the lane's problem is this one.
      L.planned[i] = lanes && L.framed[i] != 0 && std::isnan(pr[I].tau) ? 1.0 : 0.0;
      L.vc[i] = vc[I], L.tmin[i] = tmin[I];
    }
    duration_ = std::max(duration_, tmin[I]);
  }
  // The stretched cruises: the stretch pass on every lane, then the axes it did not settle one by one, all
  // before any profile is built. An axis in the band has no profile between its optimum and its gap's end
  // (stretch_axis): the common time is moved past it, which can move it into another's (each gap is passed
  // once: at most n rounds).
  using detail::Method;
  std::array<Method, kMaxAxes> method;
  std::array<std::array<Change, 2>, kMaxAxes> changes;
  std::array<double, kMaxAxes> x, xcruise;
  std::array<bool, kMaxAxes> stretched{};
  for (int round = 0; round <= n_; ++round) {
    bool moved = false;
    if (synchronize && lanes) stretch_lanes(L, duration_);
    for (int i = 0; i < n_; ++i) {
      const auto I = static_cast<std::size_t>(i);
      stretched[I] = synchronize && needs_stretch(tmin[I], duration_);
      if (!stretched[I]) continue;
      method[I] = lanes ? static_cast<Method>(static_cast<int>(L.method[i])) : Method::none;
      if (method[I] != Method::none) {
        x[I] = L.x[i], xcruise[I] = L.xcruise[i];
        changes[I][0] = Change{L.c1d[i], L.c1ap[i], L.c1t1[i], L.c1th[i], L.c1t3[i], 0.0, 0.0};
        changes[I][1] = Change{L.c3d[i], L.c3ap[i], L.c3t1[i], L.c3th[i], L.c3t3[i], 0.0, 0.0};
        continue;
      }
      if (lanes && L.planned[i] != 0) {  // the lanes took its first steps (stretched: as they decided)
        x[I] = L.x[i];
        method[I] = stretch_after_lanes(pr[I], vc[I], tmin[I], duration_, L.xq[i], x[I], xcruise[I],
                                        changes[I].data());
        continue;
      }
      double gap;
      method[I] = stretch_axis(pr[I], vc[I], tmin[I], duration_, true, x[I], xcruise[I], changes[I].data(),
                               gap);
      if (method[I] == Method::none && !std::isnan(gap) && round < n_) {
        duration_ = gap;
        moved = true;
      }
    }
    if (!moved) break;
  }
  synchronized_ = synchronize;
  for (int i = 0; i < n_; ++i) {
    const auto I = static_cast<std::size_t>(i);
    if (!stretched[I]) {
      p_[I].build_optimal(pr[I], vc[I], cruise[I], closed[I]);
    } else if (method[I] != Method::none) {
      p_[I].build_stretched(pr[I], method[I], x[I], xcruise[I], changes[I].data());
    } else {  // no profile of that duration (rare): the time-optimal one, then waiting on the target
      p_[I].build_optimal(pr[I], vc[I], cruise[I], closed[I]);
      p_[I].wait_on_target(tmin[I], duration_);
      synchronized_ = false;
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
