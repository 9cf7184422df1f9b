// The XY mount drive equations (D. Bock 2000; spec xy-mount.md §1-3).

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "dishmotion/core/units.hpp"
#include "dishmotion/presets.hpp"
#include "dishmotion/xy/sky_map.hpp"
#include "dishmotion/xy/xy_mount.hpp"
#include "test_support.hpp"

using namespace dishmotion;
using namespace dishmotion::xy;
using units::deg_to_rad;
using units::m_to_in;

namespace {

const XyMount& rpa() { return test::rpa(); }

XyMount variant(Orientation o, int sa, int sb) {
  XyMountDescription d = rpa().description();
  d.orientation = o;
  d.alpha_sign = sa;
  d.beta_sign = sb;
  return XyMount(d);
}

}  // namespace

TEST(ActuatorTriangle, ZenithLengthsAreTheMemos) {
  // Memo §3 / spec §1: x = 40.181 in, y = 21.628 in at the zenith (to the memo's three decimals).
  const XyPoint p = rpa().inverse(0.0, units::kPi / 2);
  EXPECT_NEAR(m_to_in(p.x), 40.181, 0.0005);
  EXPECT_NEAR(m_to_in(p.y), 21.628, 0.0005);
  EXPECT_NEAR(p.alpha, 0.0, 1e-15);
  EXPECT_NEAR(p.beta, 0.0, 1e-15);
}

TEST(ActuatorTriangle, LengthAngleRoundTripAndRate) {
  const ActuatorTriangle& t = rpa().x_axis();
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(t.angle_range().lower + 1e-6, t.angle_range().upper - 1e-6);
  for (int k = 0; k < 10000; ++k) {
    const double a = u(rng);
    EXPECT_NEAR(t.angle(t.length(a)), a, 1e-9);
    const double h = 1e-6;
    if (a - h > t.angle_range().lower && a + h < t.angle_range().upper) {
      EXPECT_NEAR(t.rate(a), (t.length(a + h) - t.length(a - h)) / (2 * h), 1e-8);
    }
  }
  EXPECT_THROW((void)t.length(t.angle_range().upper + 0.01), LimitError);
  EXPECT_THROW((void)t.angle(t.length_range().upper + 0.01), LimitError);
  EXPECT_THROW((void)t.angle(std::nan("")), InputError);
  EXPECT_THROW(ActuatorTriangle({-1, 1, 1, 0}, "bad"), InputError);
  EXPECT_THROW(ActuatorTriangle({1, 1, 1, 3}, "bad"), InputError);  // m > a + b
}

TEST(XyMount, TheMemosSphericalTriangle) {
  // sin β = sin A·sin Z; tan α = cos A·tan Z (memo §2), for the RPA's XYEW orientation.
  for (double A : {0.3, 1.2, 2.5, 4.0, 5.9})
    for (double E : {0.4, 0.7, 1.3}) {
      const XyPoint p = rpa().inverse(A, E);  // all within the RPA triangles' ranges
      EXPECT_NEAR(std::sin(p.beta), std::sin(A) * std::cos(E), 1e-14);
      EXPECT_NEAR(std::tan(p.alpha), std::cos(A) / std::tan(E), 1e-12 * (1 + std::abs(std::tan(p.alpha))));
      EXPECT_NEAR(std::sin(E), std::cos(p.alpha) * std::cos(p.beta), 1e-14);  // cos Z = cos α·cos β
    }
}

TEST(XyMount, RoundTripOverRandomDirectionsAboveTheHorizon) {
  for (const XyMount& m :
       {variant(Orientation::kEastWest, 1, 1), variant(Orientation::kNorthSouth, 1, 1),
        variant(Orientation::kEastWest, -1, 1), variant(Orientation::kNorthSouth, 1, -1)}) {
    std::mt19937_64 rng(2000);
    std::uniform_real_distribution<double> az(0, 2 * units::kPi), el(deg_to_rad(0.5), units::kPi / 2);
    double worst = 0;
    int outside = 0;
    for (int k = 0; k < 100000; ++k) {
      const double A = az(rng), E = el(rng);
      XyPoint p;
      if (m.evaluate(std::sin(A), std::cos(A), std::sin(E), std::cos(E), true, p) != PointStatus::kOk) {
        ++outside;  // beyond a triangle's range (RPA: α < −72.6°, low in the South)
        EXPECT_THROW((void)m.inverse(A, E), LimitError);
        continue;
      }
      p = m.inverse(A, E);
      const XyMount::Sky s = m.forward(p.x, p.y);
      worst = std::max(worst, test::angular_separation(A, E, s.azimuth, s.elevation));
      const XyMount::Sky s2 = m.sky_from_axes(p.alpha, p.beta);
      EXPECT_LT(test::angular_separation(A, E, s2.azimuth, s2.elevation), 1e-12);
    }
    EXPECT_LT(worst, 1e-9) << "rad";  // through acos of lengths: ~1e-16 / sin(angle + C)
    EXPECT_LT(outside, 20000);
  }
}

TEST(XyMount, AnalyticPartialsMatchFiniteDifferences) {
  for (const XyMount& m : {variant(Orientation::kEastWest, 1, 1), variant(Orientation::kNorthSouth, -1, 1)}) {
    std::mt19937_64 rng(9);
    std::uniform_real_distribution<double> az(0, 2 * units::kPi), el(deg_to_rad(1), deg_to_rad(89));
    int checked = 0;
    for (int k = 0; k < 20000; ++k) {
      const double A = az(rng), E = el(rng), h = 1e-6;
      XyPoint p;
      if (m.evaluate(std::sin(A), std::cos(A), std::sin(E), std::cos(E), true, p) != PointStatus::kOk)
        continue;
      if (p.keyhole_distance < deg_to_rad(2)) continue;
      if (!m.x_axis().angle_range().contains(p.alpha - 0.01) ||
          !m.x_axis().angle_range().contains(p.alpha + 0.01))
        continue;  // too close to the end of the x triangle for central differences
      const XyPoint a1 = m.inverse(A + h, E), a0 = m.inverse(A - h, E);
      const XyPoint e1 = m.inverse(A, E + h), e0 = m.inverse(A, E - h);
      auto fd = [&](double hi, double lo) { return (hi - lo) / (2 * h); };
      // Relative to the size of the partial (they grow towards the keyholes), central-difference accuracy.
      auto near = [](double analytic, double numeric) {
        EXPECT_NEAR(analytic, numeric, 1e-6 * (1 + std::abs(numeric)));
      };
      near(p.dalpha_dA, fd(a1.alpha, a0.alpha));
      near(p.dalpha_dE, fd(e1.alpha, e0.alpha));
      near(p.dbeta_dA, fd(a1.beta, a0.beta));
      near(p.dbeta_dE, fd(e1.beta, e0.beta));
      near(p.dx_dA, fd(a1.x, a0.x));
      near(p.dx_dE, fd(e1.x, e0.x));
      near(p.dy_dA, fd(a1.y, a0.y));
      near(p.dy_dE, fd(e1.y, e0.y));
      ++checked;
    }
    EXPECT_GT(checked, 12000);
  }
}

TEST(XyMount, KeyholesAreErrorsNotNaNs) {
  for (double A : {90.0, 270.0}) {
    try {
      (void)rpa().inverse(deg_to_rad(A), 0.0);
      FAIL() << "no error at the keyhole";
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), ErrorKind::kSingularity);
      EXPECT_NE(std::string(e.what()).find("keyhole"), std::string::npos);
    }
  }
  // Next to it: finite, with ∂α/∂A growing without bound and the keyhole distance equal to the offset.
  const XyPoint p = rpa().inverse(deg_to_rad(90), deg_to_rad(0.01));
  EXPECT_TRUE(std::isfinite(p.dalpha_dA) && std::isfinite(p.dx_dE));
  EXPECT_GT(std::abs(p.dalpha_dA), 1000.0);  // ≈ 1/E
  EXPECT_NEAR(p.keyhole_distance, deg_to_rad(0.01), 1e-12);
  // XYNS: the keyholes are North and South.
  EXPECT_THROW((void)variant(Orientation::kNorthSouth, 1, 1).inverse(0.0, 0.0), Error);
  EXPECT_NO_THROW((void)variant(Orientation::kNorthSouth, 1, 1).inverse(deg_to_rad(90), 0.0));
}

TEST(XyMount, ZenithIsRegular) {
  const XyPoint z = rpa().inverse(0.0, units::kPi / 2);
  for (double A : {0.5, 1.5, 3.0, 5.0}) {
    const XyPoint p = rpa().inverse(A, units::kPi / 2);
    EXPECT_NEAR(p.x, z.x, 1e-15);
    EXPECT_NEAR(p.y, z.y, 1e-15);
    EXPECT_TRUE(std::isfinite(p.dx_dE) && std::isfinite(p.dy_dE));
  }
  EXPECT_NEAR(rpa().forward(z.x, z.y).elevation, units::kPi / 2, 1e-9);
}

TEST(XyMount, BadInput) {
  EXPECT_THROW((void)rpa().inverse(std::nan(""), 0.5), InputError);
  EXPECT_THROW((void)rpa().inverse(0.5, std::numeric_limits<double>::infinity()), InputError);
  EXPECT_THROW((void)rpa().inverse(0.5, deg_to_rad(-1)), LimitError);
  EXPECT_THROW((void)rpa().inverse(0.5, deg_to_rad(91)), LimitError);
  EXPECT_THROW((void)rpa().forward(units::in_to_m(100), units::in_to_m(20)), LimitError);
  try {
    rpa().check_strokes(units::in_to_m(60), units::in_to_m(20));
    FAIL();
  } catch (const LimitError& e) {
    EXPECT_EQ(std::string(e.what()), "x actuator length = 60 in is outside its stroke [27.8, 56] in");
  }
  XyMountDescription d = rpa().description();
  d.alpha_sign = 2;
  try {
    (void)XyMount{d};
    FAIL();
  } catch (const ConfigError& e) {  // a description that no mount can have, at the file's line of it
    EXPECT_EQ(e.source(), "preset:rpa-xy-mount.toml");
    EXPECT_EQ(e.line(), 1);
    EXPECT_NE(std::string(e.what()).find("alpha_sign and beta_sign must be +1 or -1"), std::string::npos);
  }
}

TEST(SkyMap, GridAndValuesEqualThePointwiseInverse) {
  SkyGrid g;  // 1°: 360 × 91
  int count = 0, keyholes = 0, outside = 0;
  for_each_direction(rpa(), g, true, [&](double A, double E, PointStatus st, const XyPoint& p) {
    ++count;
    if (st == PointStatus::kKeyhole) {
      ++keyholes;
      return;
    }
    if (st != PointStatus::kOk) {
      ++outside;
      // Beyond the triangles: α below −72.6° (low South) or β below −79.1° (low West).
      EXPECT_TRUE(p.alpha < rpa().x_axis().angle_range().lower || p.beta < rpa().y_axis().angle_range().lower)
          << p.alpha << " " << p.beta;
      return;
    }
    if (count % 97 == 0 && rpa().description().x_stroke.contains(p.x) &&
        rpa().description().y_stroke.contains(p.y)) {
      // The grid's lengths through the other direction's equations (forward kinematics) give the direction
      // back.
      const XyMount::Sky back = rpa().forward(p.x, p.y);
      EXPECT_LT(test::angular_separation(A, E, back.azimuth, back.elevation), 1e-10) << A << " " << E;
    }
  });
  EXPECT_EQ(count, 360 * 91);
  EXPECT_EQ(keyholes, 2);  // az 90° and 270° on the horizon
  EXPECT_GT(outside, 0);
  EXPECT_THROW(for_each_direction(rpa(), SkyGrid{0.0, 0.1, 0, 1}, false,
                                  [](double, double, PointStatus, const XyPoint&) {}),
               InputError);
}

TEST(SkyMap, EncoderResolutionIsSetAtLowElevation) {
  // One arcsecond of beam per count: the finest count is needed where dx/dα is smallest per unit of sky.
  SkyGrid g;
  g.el_min = deg_to_rad(10);
  const EncoderRequirement r = encoder_resolution(rpa(), units::kRadianPerArcsec, g);
  EXPECT_GT(r.x_resolution, 0);
  EXPECT_GT(r.y_resolution, 0);
  // By the forward kinematics, not the formula: at the worst direction one count of x (the resolution found)
  // turns the beam by one arcsecond, to first order (1e-3); one count of y likewise at its worst direction.
  const XyPoint p = rpa().inverse(r.x_worst_azimuth, r.x_worst_elevation);
  const XyMount::Sky s0 = rpa().forward(p.x, p.y), sx = rpa().forward(p.x + r.x_resolution, p.y);
  EXPECT_NEAR(test::angular_separation(s0.azimuth, s0.elevation, sx.azimuth, sx.elevation),
              units::kRadianPerArcsec, 1e-3 * units::kRadianPerArcsec);
  const XyPoint q = rpa().inverse(r.y_worst_azimuth, r.y_worst_elevation);
  const XyMount::Sky t0 = rpa().forward(q.x, q.y), ty = rpa().forward(q.x, q.y + r.y_resolution);
  EXPECT_NEAR(test::angular_separation(t0.azimuth, t0.elevation, ty.azimuth, ty.elevation),
              units::kRadianPerArcsec, 1e-3 * units::kRadianPerArcsec);
  // Elsewhere on the grid a count turns the beam by less (the worst direction is the worst).
  std::mt19937_64 rng(5);
  for (int k = 0; k < 200; ++k) {
    const double A = std::uniform_real_distribution<double>(0, 2 * units::kPi)(rng);
    const double E = std::uniform_real_distribution<double>(g.el_min, g.el_max)(rng);
    XyPoint d;
    if (rpa().evaluate(std::sin(A), std::cos(A), std::sin(E), std::cos(E), true, d) != PointStatus::kOk)
      continue;
    if (!rpa().description().x_stroke.contains(d.x) || !rpa().description().y_stroke.contains(d.y)) continue;
    if (!rpa().description().x_stroke.contains(d.x + r.x_resolution)) continue;
    const XyMount::Sky a0 = rpa().forward(d.x, d.y), a1 = rpa().forward(d.x + r.x_resolution, d.y);
    EXPECT_LT(test::angular_separation(a0.azimuth, a0.elevation, a1.azimuth, a1.elevation),
              units::kRadianPerArcsec * (1 + 2e-3));
  }
  EXPECT_THROW((void)encoder_resolution(rpa(), 0.0, g), InputError);
}

TEST(SkyMap, ReachableSkyWithinTheStrokes) {
  SkyGrid g;
  const ReachableSky r = reachable_sky(rpa(), g);
  EXPECT_GT(r.fraction, 0.5);
  EXPECT_LT(r.fraction, 1.0);  // the illustrative strokes do not reach the horizon everywhere
  EXPECT_EQ(r.reachable.size(), 360u * 91u);
  XyMountDescription d = rpa().description();
  d.x_stroke = rpa().x_axis().length_range();
  d.y_stroke = rpa().y_axis().length_range();
  // With strokes spanning the triangles, what is reachable is what the triangles reach.
  double total = 0, ok = 0;
  for_each_direction(rpa(), g, false, [&](double, double E, PointStatus st, const XyPoint&) {
    total += std::cos(E);
    if (st == PointStatus::kOk) ok += std::cos(E);
  });
  EXPECT_NEAR(reachable_sky(XyMount(d), g).fraction, ok / total, 1e-12);
  EXPECT_GT(reachable_sky(XyMount(d), g).fraction, r.fraction);
}

TEST(SkyMap, AxisRateCurveIsTheDerivativeOfTheTrianglesAngle) {
  // Memo fig. 3: dα/dx along each triangle, against central differences of the inverse (angle from length).
  for (const ActuatorTriangle* t : {&rpa().x_axis(), &rpa().y_axis()}) {
    const auto curve = axis_rate_curve(*t, 50);
    ASSERT_EQ(curve.size(), 50u);
    for (const AxisRateSample& s : curve) {
      EXPECT_NEAR(t->length(s.angle), s.length, 1e-15);
      const double h = 1e-7;  // [m]
      if (!t->length_range().contains(s.length - h) || !t->length_range().contains(s.length + h)) continue;
      const double fd = (t->angle(s.length + h) - t->angle(s.length - h)) / (2 * h);
      EXPECT_NEAR(s.angle_per_length, fd, 1e-6 * std::abs(fd)) << t->name();
    }
  }
  EXPECT_THROW((void)axis_rate_curve(rpa().x_axis(), 1), InputError);
  EXPECT_THROW((void)axis_rate_curve(rpa().x_axis(), 1'000'000), InputError);
}
