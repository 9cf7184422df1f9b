// The retarget planner (motion/retarget.hpp) against an independent reference for one axis, on a million
// random problems over wide limits, from states that keep the limits and states that must pass one.
//
// The reference shares none of the planner's case analysis (no v_z, no bands, no closed forms, no cruise
// velocity to solve for). It enumerates the structures a time-optimal jerk-limited profile to a target at
// rest can have (Pontryagin: jerk at ±J with at most two switches, acceleration arcs at ±A, a velocity arc
// at a limit with zero acceleration) and, for each, finds the switching times:
//   A(σ): jerk σJ, [hold at ±A], −σJ, [hold at ∓A], σJ: a one-parameter family (the first arc's peak, then
//         its hold), the other peak given by arriving at rest; every root of "arrives at the target" found by
//         a scan and bisection, each profile integrated segment by segment and checked against the limits;
//   B(L): to a velocity limit L with zero acceleration (either jerk sign first), a cruise, the stop: direct.
// The shortest valid one is the optimum. A state that must pass a limit is first braked as the planner's
// header defines it (the only profile above the limit for no longer than it must be), found here by
// bisection on the braking trajectory's velocity rather than in closed form.

#include <gtest/gtest.h>

#include <cstdio>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "dishmotion/motion/profile.hpp"
#include "dishmotion/motion/retarget.hpp"

using namespace dishmotion::motion;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Cases: a million (the issue's count) in the Release build, a tenth under the sanitizers.
#ifndef DISHMOTION_REFERENCE_CASES
#define DISHMOTION_REFERENCE_CASES 1000000
#endif

struct Seg {
  double dur, jerk;
};

// Integrates segments from (v, a); position from 0. Returns the end state; `vmin`/`vmax` the velocity's
// extremes along the way (at the ends of segments and where the acceleration passes zero).
struct Run {
  double x, v, a, t, vmin, vmax;
};
Run integrate(double v, double a, const Seg* s, int n) {
  Run r{0.0, v, a, 0.0, v, v};
  for (int i = 0; i < n; ++i) {
    const double d = s[i].dur, j = s[i].jerk;
    if (j != 0) {
      const double tz = -r.a / j;  // the acceleration's zero within the segment
      if (tz > 0 && tz < d) {
        const double vz = r.v + r.a * tz + 0.5 * j * tz * tz;
        r.vmin = std::min(r.vmin, vz), r.vmax = std::max(r.vmax, vz);
      }
    }
    r.x += d * (r.v + d * (r.a / 2 + d * j / 6));
    r.v += d * (r.a + d * j / 2);
    r.a += d * j;
    r.t += d;
    r.vmin = std::min(r.vmin, r.v), r.vmax = std::max(r.vmax, r.v);
  }
  return r;
}

struct Ref {
  double duration = kNaN;  // the optimum, the braking included
  double braking = 0.0;    // how long the forced braking lasts
};

struct Axis {
  double A, J, vlo, vhi;  // the limits in the target's frame
};

// Family A(σ), parameter w ≥ σ·a0: the first arc's peak σ·w up to A, then a hold of w − A at σA.
// Returns the profile's segments (5) or false where the parameter gives none.
bool family_a(const Axis& ax, double v, double a0, double sigma, double w, Seg* s, double* vext = nullptr) {
  const double A = ax.A, J = ax.J, sJ = sigma * J;
  double p1, h1 = 0.0;
  if (w <= A) {
    p1 = sigma * w;
  } else {
    p1 = sigma * A, h1 = w - A;
  }
  const double t1 = (p1 - a0) / sJ;
  if (t1 < -1e-15) return false;
  double p2, h2 = 0.0;
  const double p2sq = p1 * p1 - 0.5 * a0 * a0 + sJ * (v + p1 * h1);
  if (p2sq < 0) return false;
  if (p2sq <= A * A) {
    p2 = -sigma * std::sqrt(p2sq);
  } else {
    p2 = -sigma * A;
    h2 = -(v + (2 * p1 * p1 - a0 * a0 - 2 * A * A) / (2 * sJ) + p1 * h1) / p2;
    if (h2 < 0) return false;
  }
  const double t2 = (p1 - p2) / sJ, t3 = -p2 / sJ;
  if (t2 < -1e-15 || t3 < -1e-15) return false;
  s[0] = {std::max(0.0, t1), sJ};
  s[1] = {h1, 0.0};
  s[2] = {std::max(0.0, t2), -sJ};
  s[3] = {h2, 0.0};
  s[4] = {std::max(0.0, t3), sJ};
  const Run r = integrate(v, a0, s, 5);
  if (vext) vext[0] = r.vmin, vext[1] = r.vmax;
  return r.vmin >= ax.vlo * (1 + 1e-12) - 1e-15 && r.vmax <= ax.vhi * (1 + 1e-12) + 1e-15;
}

// The in-limit optimum from (v, a0) to rest at distance delta.
double in_limits(const Axis& ax, double v, double a0, double delta) {
  if (v == 0 && a0 == 0 && delta == 0) return 0.0;
  const double A = ax.A, J = ax.J;
  double best = std::numeric_limits<double>::infinity();
  Seg s[7];
  // A(σ): scan w, bisect each sign change of x_end − Δ (and each validity boundary, where a root may lie
  // just inside).
  for (double sigma : {1.0, -1.0}) {
    const double w0 = std::max(-A, std::min(A, sigma * a0));
    const double w1 = A + (ax.vhi - ax.vlo) / A * 1.01 + 1e-9;
    auto eval = [&](double w, double& f, double& t) {
      if (!family_a(ax, v, a0, sigma, w, s)) return false;
      const Run r = integrate(v, a0, s, 5);
      f = r.x - delta, t = r.t;
      return true;
    };
    // Two scales: the peak (w0 to A) and the hold (A to w1). The valid range of the peak is at least
    // √(2J·(vhi − vlo)) wide, ≥ 0.3 A over the tested limits: the grid's step is well below it.
    constexpr int kGrid = 48;
    std::vector<double> ws;
    ws.reserve(2 * kGrid + 4);
    for (int k = 0; k <= kGrid; ++k) ws.push_back(w0 + (A - w0) * k / kGrid);
    for (int k = 1; k <= kGrid; ++k) ws.push_back(A + (w1 - A) * k / kGrid);
    if (0 > w0) ws.push_back(0.0);
    // And where validity can change, which may be closer together than the grid's step: the second peak
    // reaching zero (p2² = 0) and the velocity at the acceleration's zero reaching a limit, for the peak
    // (no hold) and for the hold.
    const double sJ = sigma * J;
    for (double c : {0.5 * a0 * a0 - sJ * v, sJ * (ax.vhi - v) + 0.5 * a0 * a0, sJ * (ax.vlo - v) + 0.5 * a0 * a0})
      if (c >= 0 && std::sqrt(c) > w0 && std::sqrt(c) < A) ws.push_back(std::sqrt(c));
    for (double h : {(0.5 * a0 * a0 - A * A - sJ * v) / (J * A),
                     (ax.vhi - v - (2 * A * A - a0 * a0) / (2 * sJ)) / (sigma * A),
                     (ax.vlo - v - (2 * A * A - a0 * a0) / (2 * sJ)) / (sigma * A)})
      if (h > 0 && A + h < w1) ws.push_back(A + h);
    std::sort(ws.begin(), ws.end());
    // Validity boundaries between grid points, added as samples.
    std::vector<double> pts;
    pts.reserve(ws.size() * 2);
    double f, t;
    bool prev_ok = false;
    for (std::size_t k = 0; k < ws.size(); ++k) {
      const bool ok = eval(ws[k], f, t);
      if (k > 0 && ok != prev_ok) {
        double lo = ws[k - 1], hi = ws[k];  // lo has prev_ok
        for (int it = 0; it < 80 && hi - lo > 1e-17 * (std::abs(lo) + std::abs(hi)); ++it) {
          const double m = 0.5 * (lo + hi);
          if (eval(m, f, t) == prev_ok)
            lo = m;
          else
            hi = m;
        }
        pts.push_back(prev_ok ? lo : hi);
      }
      if (ok) pts.push_back(ws[k]);
      prev_ok = ok;
    }
    std::sort(pts.begin(), pts.end());
    double pf = kNaN, pw = kNaN;
    for (double w : pts) {
      double fw, tw;
      if (!eval(w, fw, tw)) {
        pf = kNaN;
        continue;
      }
      if (fw == 0) best = std::min(best, tw);
      if (!std::isnan(pf) && (pf < 0) != (fw < 0)) {
        double lo = pw, hi = w, flo = pf;
        bool ok = true;
        for (int it = 0; it < 100 && hi - lo > 1e-17 * (std::abs(lo) + std::abs(hi)); ++it) {
          const double m = 0.5 * (lo + hi);
          double fm, tm;
          if (!eval(m, fm, tm)) {
            ok = false;
            break;
          }
          if ((fm < 0) == (flo < 0))
            lo = m, flo = fm;
          else
            hi = m;
        }
        double fr, tr;
        if (ok && eval(0.5 * (lo + hi), fr, tr) && std::abs(fr) <= 1e-12) best = std::min(best, tr);
      }
      pf = fw, pw = w;
    }
  }
  // B(L): to the limit L at zero acceleration, a cruise, the stop.
  for (double L : {ax.vhi, ax.vlo}) {
    const double rho = L > 0 ? -1.0 : 1.0;  // the stop's first jerk
    double q = std::sqrt(std::abs(L) * J), hq = 0.0;
    if (q > A) hq = (std::abs(L) - A * A / J) / A, q = A;
    const Seg stop[3] = {{q / J, rho * J}, {hq, 0.0}, {q / J, -rho * J}};
    const Run rs = integrate(L, 0.0, stop, 3);
    for (double sigma : {1.0, -1.0}) {
      const double sJ = sigma * J;
      const double psq = sJ * (L - v) + 0.5 * a0 * a0;
      if (psq < 0) continue;
      double p, h = 0.0;
      if (psq <= A * A) {
        p = sigma * std::sqrt(psq);
      } else {
        p = sigma * A;
        h = ((L - v) - (2 * A * A - a0 * a0) / (2 * sJ)) / p;
        if (h < 0) continue;
      }
      const double t1 = (p - a0) / sJ, t2 = p / sJ;
      if (t1 < -1e-15 || t2 < -1e-15) continue;
      const Seg up[3] = {{std::max(0.0, t1), sJ}, {h, 0.0}, {std::max(0.0, t2), -sJ}};
      const Run ru = integrate(v, a0, up, 3);
      if (ru.vmin < ax.vlo * (1 + 1e-12) - 1e-15 || ru.vmax > ax.vhi * (1 + 1e-12) + 1e-15) continue;
      const double cruise = (delta - ru.x - rs.x) / L;
      if (cruise < -1e-12) continue;
      best = std::min(best, ru.t + std::max(0.0, cruise) + rs.t);
    }
  }
  return best;
}

// The braking trajectory from (v, a), jerk s·J with the acceleration held at s·A once there: its velocity
// and acceleration at t.
void braking_at(double v, double a, double s, double A, double J, double t, double& vt, double& at) {
  const double tA = std::max(0.0, (s * A - a) / (s * J));
  if (t <= tA) {
    vt = v + a * t + 0.5 * s * J * t * t;
    at = a + s * J * t;
  } else {
    vt = v + a * tA + 0.5 * s * J * tA * tA + s * A * (t - tA);
    at = s * A;
  }
}

Ref reference(const State& from, double target, double vf, const Limits& l) {
  Axis ax{l.acceleration, l.jerk, -l.velocity - vf, l.velocity - vf};
  double v = from.velocity - vf, a = from.acceleration, delta = target - from.position;
  Ref r;
  r.braking = 0.0;
  for (int phase = 0; phase < 8; ++phase) {
    // Must it pass a limit? The velocity at which jerk towards zero acceleration brings it there.
    const double vz = v + a * std::abs(a) / (2 * ax.J);
    double s, L;
    if (v > ax.vhi || vz > ax.vhi)
      s = -1, L = ax.vhi;
    else if (v < ax.vlo || vz < ax.vlo)
      s = 1, L = ax.vlo;
    else
      break;
    // The last crossing of L along the braking trajectory: after its velocity's extreme, monotone.
    const double tpeak = std::max(0.0, -a / (s * ax.J));
    double lo = tpeak, hi = tpeak + 1.0;
    double vt, at;
    for (braking_at(v, a, s, ax.A, ax.J, hi, vt, at); -s * (vt - L) > 0; braking_at(v, a, s, ax.A, ax.J, hi, vt, at))
      hi *= 2;
    for (int it = 0; it < 200 && hi - lo > 1e-16 * hi; ++it) {
      const double m = 0.5 * (lo + hi);
      braking_at(v, a, s, ax.A, ax.J, m, vt, at);
      if (-s * (vt - L) > 0)
        lo = m;
      else
        hi = m;
    }
    const double tb = 0.5 * (lo + hi);
    // Its distance, integrated by segments.
    const double tA = std::max(0.0, (s * ax.A - a) / (s * ax.J));
    const Seg seg[2] = {{std::min(tb, tA), s * ax.J}, {std::max(0.0, tb - tA), 0.0}};
    const Run run = integrate(v, a, seg, 2);
    delta -= run.x;
    v = L;
    a = run.a;
    r.braking += tb;
  }
  r.duration = r.braking + in_limits(ax, v, a, delta);
  return r;
}

// Limits over the issue's wide ranges, log-uniform: V 2–50 mm/s, V/A 0.05–2 s, A/J 0.01–1 s.
Limits wide_limits(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  auto logu = [&](double lo, double hi) { return lo * std::pow(hi / lo, u(rng)); };
  Limits l;
  l.velocity = logu(0.002, 0.05);
  l.acceleration = l.velocity / logu(0.05, 2.0);
  l.jerk = l.acceleration / logu(0.01, 1.0);
  return l;
}

// A state and a target: positions within ±0.1 m, |a| ≤ A (sometimes on it), velocities within ±V for states
// that keep the limits, up to ±1.3 V (or a velocity within ±V with an acceleration that must pass it) for
// those that must overshoot; targets at rest or moving at up to 0.9 V.
struct Case {
  State from;
  double target, vf;
  Limits l;
};
Case random_case(std::mt19937_64& rng, int i) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Case c;
  c.l = wide_limits(rng);
  const double V = c.l.velocity, A = c.l.acceleration;
  c.vf = i % 3 == 0 ? 0.9 * V * u(rng) : 0.0;
  c.target = 0.1 * u(rng);
  c.from.position = 0.1 * u(rng);
  c.from.acceleration = A * u(rng);
  const bool overshoot = i % 4 == 0;
  c.from.velocity = (overshoot ? 1.3 : 1.0) * V * u(rng);
  if (i % 17 == 0) c.from.acceleration = std::copysign(A, c.from.acceleration);
  if (i % 23 == 0) c.from.velocity = std::copysign(V, c.from.velocity);
  if (i % 29 == 0) c.target = c.from.position;
  if (i % 31 == 0) c.from.velocity = c.from.acceleration = 0.0;
  if (i % 37 == 0) c.target = c.from.position + 1e-4 * u(rng);  // short moves
  return c;
}

}  // namespace

TEST(RetargetReference, TheReferenceFindsTheRestToRestOptimum) {
  // The reference itself against the rest-to-rest profile (profile.hpp), a third model: from rest to a
  // target at rest both are the time-optimal seven segments.
  std::mt19937_64 rng(71);
  std::uniform_real_distribution<double> u(-0.1, 0.1);
  for (int i = 0; i < 2000; ++i) {
    const Limits l = wide_limits(rng);
    const double target = u(rng);
    const Ref r = reference({0.0, 0.0, 0.0}, target, 0.0, l);
    const ScalarProfile p(std::abs(target), l);
    ASSERT_NEAR(r.duration, p.duration(), 1e-9 * p.duration()) << "case " << i << " target " << target;
  }
}

TEST(RetargetReference, TheIssuesExamples) {
  // From the issue: a state that must overshoot V (it cruised 17 % above V for 8 s, taking 8.336 s: the
  // correct plan is above V for 0.196 s and takes 9.697 s), and one in the band (0.2084 s against 0.1671 s).
  const Limits l{0.014, 0.05, 0.5};
  {
    const State from{0.076377985655307165, -0.01396617684207763, -0.049279683904542196};
    const double target = -0.056706358808704976;
    const StateProfile p(from, target, 0.0, l);
    const Ref r = reference(from, target, 0.0, l);
    EXPECT_NEAR(r.duration, 9.697, 5e-4);
    EXPECT_NEAR(p.duration(), r.duration, 1e-9 * r.duration);
    double above = 0.0, last = 0.0;
    for (int k = 0; k <= 100000; ++k) {
      const double t = p.duration() * k / 100000;
      if (std::abs(p.at(t).velocity) > l.velocity * (1 + 1e-12)) above += p.duration() / 100000, last = t;
    }
    EXPECT_NEAR(above, 0.196, 1e-3);
    EXPECT_LE(last, r.braking + 1e-9);
  }
  {
    const State from{0.093521533964124021, 0.0032526094714441438, -0.0030565841136562608};
    const double target = 0.093802454497906695;
    const StateProfile p(from, target, 0.0, l);
    EXPECT_NEAR(p.duration(), 0.1671, 1e-4);
    EXPECT_NEAR(p.duration(), reference(from, target, 0.0, l).duration, 1e-9 * p.duration());
  }
}

TEST(RetargetReference, AMillionAxesTakeTheOptimalTimeWithinTheLimits) {
  std::mt19937_64 rng(72);
  const int cases = DISHMOTION_REFERENCE_CASES;
  int overshooting = 0, worst_case = -1;
  double worst = 0.0;
  for (int i = 0; i < cases; ++i) {
    const Case c = random_case(rng, i);
    const StateProfile p(c.from, c.target, c.vf, c.l);
    const Ref r = reference(c.from, c.target, c.vf, c.l);
    ASSERT_TRUE(std::isfinite(r.duration))
        << "case " << i << ": no reference; the planner's " << p.duration() << " s; from " << c.from.position
        << " " << c.from.velocity << " " << c.from.acceleration << " to " << c.target << " moving " << c.vf
        << "; limits " << c.l.velocity << " " << c.l.acceleration << " " << c.l.jerk;
    const double rel = std::abs(p.duration() - r.duration) / std::max(r.duration, 1e-9);
    if (rel > worst) worst = rel, worst_case = i;
    ASSERT_LE(rel, 1e-9) << "case " << i << ": " << p.duration() << " s against the reference's " << r.duration
                         << " s; from " << c.from.position << " " << c.from.velocity << " "
                         << c.from.acceleration << " to " << c.target << " moving " << c.vf << "; limits "
                         << c.l.velocity << " " << c.l.acceleration << " " << c.l.jerk;
    if (r.braking > 0) ++overshooting;
    // Sampled: continuous from the start, within A and J, within V after the reference's forced braking,
    // on the moving target at the end.
    const double T = p.duration(), V = c.l.velocity, A = c.l.acceleration, J = c.l.jerk;
    const State s0 = p.at(0.0);
    ASSERT_NEAR(s0.position, c.from.position, 1e-12) << "case " << i;
    ASSERT_NEAR(s0.velocity, c.from.velocity, 1e-12) << "case " << i;
    ASSERT_NEAR(s0.acceleration, c.from.acceleration, 1e-12) << "case " << i;
    constexpr int n = 48;
    State prev = s0;
    for (int k = 1; k <= n; ++k) {
      const double t = T * k / n, dt = T / n;
      const State s = p.at(t);
      ASSERT_LE(std::abs(s.acceleration), A * (1 + 1e-9)) << "case " << i << " t " << t;
      ASSERT_LE(std::abs(s.acceleration - prev.acceleration), J * dt * (1 + 1e-9) + 1e-15)
          << "case " << i << " t " << t;
      if (t > r.braking + 1e-9) {
        ASSERT_LE(std::abs(s.velocity), V * (1 + 1e-9)) << "case " << i << " t " << t;
      }
      prev = s;
    }
    const State end = p.at(T);
    ASSERT_NEAR(end.position, c.target + c.vf * T, 1e-12) << "case " << i;
    ASSERT_NEAR(p.at(T * (1 - 1e-12)).position, c.target + c.vf * T, 1e-9) << "case " << i;
  }
  RecordProperty("overshooting", overshooting);
  char w[32];
  std::snprintf(w, sizeof w, "%.3g", worst);
  RecordProperty("worst_relative", w);
  RecordProperty("worst_case", worst_case);
  EXPECT_GT(overshooting, cases / 10);
}

TEST(RetargetReference, SevenAxesArriveTogetherWithinTheirLimits) {
  // The synchronised results over the same wide cases: every axis within its limits (V after its forced
  // braking), at its moving target at the common time, which is no earlier than the slowest axis's optimum.
  std::mt19937_64 rng(73);
  const int cases = DISHMOTION_REFERENCE_CASES / 20;
  int unsynchronized = 0;
  for (int i = 0; i < cases; ++i) {
    std::array<State, 7> from{};
    std::array<double, 7> target{}, vf{};
    std::array<Limits, 7> l{};
    std::array<Ref, 7> ref{};
    double slowest = 0.0;
    for (int k = 0; k < 7; ++k) {
      const Case c = random_case(rng, i * 7 + k);
      from[k] = c.from, target[k] = c.target, vf[k] = c.vf, l[k] = c.l;
      ref[k] = reference(c.from, c.target, c.vf, c.l);
      slowest = std::max(slowest, ref[k].duration);
    }
    const Retarget r(7, from.data(), target.data(), vf.data(), l.data());
    ASSERT_GE(r.duration(), slowest * (1 - 1e-9)) << "case " << i;
    if (!r.synchronized()) ++unsynchronized;
    for (int k = 0; k < 7; ++k) {
      const StateProfile& p = r.axis(k);
      ASSERT_NEAR(p.duration(), r.duration(), 1e-9 * r.duration()) << "case " << i << " axis " << k;
      const double T = r.duration();
      State prev = p.at(0.0);
      ASSERT_NEAR(prev.velocity, from[k].velocity, 1e-12);
      for (int s = 1; s <= 48; ++s) {
        const double t = T * s / 48;
        const State st = p.at(t);
        ASSERT_LE(std::abs(st.acceleration), l[k].acceleration * (1 + 1e-9)) << "case " << i << " axis " << k;
        ASSERT_LE(std::abs(st.acceleration - prev.acceleration), l[k].jerk * T / 48 * (1 + 1e-9) + 1e-15)
            << "case " << i << " axis " << k;
        if (t > ref[k].braking + 1e-9) {
          ASSERT_LE(std::abs(st.velocity), l[k].velocity * (1 + 1e-9)) << "case " << i << " axis " << k;
        }
        prev = st;
      }
      ASSERT_NEAR(p.at(T).position, target[k] + vf[k] * T, 1e-12);
    }
  }
  RecordProperty("unsynchronized", unsynchronized);
  EXPECT_LE(unsynchronized, cases / 1000) << unsynchronized << " of " << cases;
}
