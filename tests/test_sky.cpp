// ICRS → observed with ERFA: the fast path against eraAtco13, and time parsing. (XY tracks:
// test_xy_track.cpp.)

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <random>

#include "dishmotion/sky/time.hpp"

#include <cmath>

#include "dishmotion/core/units.hpp"
#include "dishmotion/presets.hpp"
#include "dishmotion/sky/observer.hpp"
#include "dishmotion/xy/track.hpp"
#include "test_support.hpp"

using namespace dishmotion;
using namespace dishmotion::sky;
using units::deg_to_rad;

using test::hcro_weather;

TEST(Time, ParseAndFormat) {
  const UtcInstant t = parse_utc("2026-12-13T20:00:00");
  EXPECT_EQ(format_utc(t), "2026-12-13T20:00:00.000Z");
  EXPECT_EQ(format_utc(parse_utc("2026-12-13T20:00:01.250Z")), "2026-12-13T20:00:01.250Z");
  EXPECT_EQ(format_utc(add_seconds(t, 90)), "2026-12-13T20:01:30.000Z");
  for (const char* bad : {"2026-13-01T00:00:00", "yesterday", "2026-12-13 20:00:00",
                          "2026-12-13T20:00:00junk", "2026-02-30T00:00:00"})
    EXPECT_THROW((void)parse_utc(bad), InputError) << bad;
  EXPECT_DOUBLE_EQ(tai_minus_utc(t), 37.0);
}

TEST(Observer, FastPathAgreesWithAtco13ToBetterThanOneMas) {
  const Site site = presets::site("hcro");
  const Weather w = hcro_weather();
  const EarthOrientation eo{0.1, 0.0, 0.0};
  Observer fast(site, w, eo);
  struct Case {
    double ra_deg, dec_deg;
  } cases[] = {{83.633, 22.0145}, {279.2347, 38.7837}, {37.95, 89.26}, {10.0, -20.0}};
  const UtcInstant start = parse_utc("2026-12-13T20:00:00");
  double worst = 0;
  for (const Case& c : cases) {
    Source s;
    s.ra = deg_to_rad(c.ra_deg);
    s.dec = deg_to_rad(c.dec_deg);
    s.pm_ra = units::mas_per_year_to_rad_per_s(50);
    s.pm_dec = units::mas_per_year_to_rad_per_s(-30);
    s.parallax = units::mas_to_rad(10);
    for (int k = 0; k < 6 * 3600; k += 37) {  // six hours, every 37 s: across many 300 s refreshes
      const UtcInstant t = add_seconds(start, k);
      const Observed a = fast.observe(s, t), b = observe_reference(s, site, w, eo, t);
      if (b.elevation < deg_to_rad(-1)) continue;  // ERFA's refraction is meaningless far below the horizon
      worst = std::max(worst, test::angular_separation(a.azimuth, a.elevation, b.azimuth, b.elevation));
    }
  }
  EXPECT_LT(units::rad_to_mas(worst), 1.0) << "mas";
  RecordProperty("worst_mas", std::to_string(units::rad_to_mas(worst)));
  EXPECT_GT(fast.refreshes(), 100);
}

TEST(Observer, BadInput) {
  Site site = presets::site("hcro");
  Weather w = hcro_weather();
  w.relative_humidity = 1.5;
  EXPECT_THROW(Observer(site, w, EarthOrientation{}), LimitError);
  w = hcro_weather();
  site.latitude = std::nan("");
  EXPECT_THROW(Observer(site, w, EarthOrientation{}), InputError);
  EXPECT_THROW((void)presets::site("atlantis"), InputError);
  Source s;
  s.dec = deg_to_rad(95);
  EXPECT_THROW(check_source(s), LimitError);
}

TEST(Time, UnixSecondsAgainstPosixAndRoundTrips) {
  // POSIX times from Python's calendar.timegm; fractional seconds kept; seconds or ISO text both accepted.
  EXPECT_NEAR(dishmotion::sky::parse_unix_time("2026-12-16T10:00:00", "t"), 1797415200.0, 1e-5);
  EXPECT_NEAR(dishmotion::sky::parse_unix_time("2016-12-31T23:59:59.25Z", "t"), 1483228799.25, 1e-5);
  EXPECT_EQ(dishmotion::sky::parse_unix_time("1797415200.5", "t"), 1797415200.5);
  EXPECT_THROW((void)dishmotion::sky::parse_unix_time("yesterday", "t"), dishmotion::InputError);
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(0.0, 4e9);
  for (int k = 0; k < 10000; ++k) {
    const double t = u(rng);
    EXPECT_NEAR(dishmotion::sky::to_unix_seconds(dishmotion::sky::from_unix_seconds(t)), t, 1e-5) << t;
  }
  // The same instant as ERFA's parse of its ISO text.
  const auto a = dishmotion::sky::from_unix_seconds(1797415200.0),
             b = dishmotion::sky::parse_utc("2026-12-16T10:00:00");
  EXPECT_NEAR((a.jd1 - b.jd1) + (a.jd2 - b.jd2), 0.0, 1e-10);
}
