// XY mount tracks: real sources through the meridian, near the pole and setting (ERFA), and az/el track
// files.

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cmath>

#include "dishmotion/core/units.hpp"
#include "dishmotion/presets.hpp"
#include "dishmotion/sky/observer.hpp"
#include "dishmotion/xy/track.hpp"
#include "test_support.hpp"

using namespace dishmotion;
using namespace dishmotion::sky;
using test::hcro_weather;
using units::deg_to_rad;

TEST(Track, ASourceThroughTheMeridian) {
  // Crab-like source at dec 22°: transits at HCRO around 07:00 UTC on 2026-12-14 (local midnight).
  const xy::XyMount mount = presets::rpa_xy_mount();
  Observer obs(presets::site("hcro"), hcro_weather(), EarthOrientation{});
  Source s;
  s.ra = deg_to_rad(83.633);
  s.dec = deg_to_rad(22.0145);
  const xy::Track t = xy::track_source(mount, obs, s, parse_utc("2026-12-14T05:00:00"), 4 * 3600.0, 10.0);
  ASSERT_EQ(t.samples.size(), 4u * 360u + 1u);
  bool east = false, west = false;
  double max_el = 0;
  for (const auto& p : t.samples) {
    east = east || p.azimuth < units::kPi;
    west = west || p.azimuth > units::kPi;
    max_el = std::max(max_el, p.elevation);
  }
  EXPECT_TRUE(east && west) << "crosses the meridian";
  // Transit elevation 90° − φ + δ = 71.2° (plus refraction).
  EXPECT_NEAR(units::rad_to_deg(max_el), 90 - 40.8174 + 22.0145, 0.05);
  // Speeds from the Earth's rotation equal the central differences of the lengths.
  for (std::size_t k = 1; k + 1 < t.samples.size(); k += 50) {
    const auto &a = t.samples[k - 1], &b = t.samples[k + 1], &c = t.samples[k];
    EXPECT_NEAR(c.xdot, (b.x - a.x) / 20.0, 1e-3 * std::abs(c.xdot) + 1e-9);
    EXPECT_NEAR(c.ydot, (b.y - a.y) / 20.0, 1e-3 * std::abs(c.ydot) + 1e-9);
  }
}

TEST(Track, ASourceNearThePole) {
  const xy::XyMount mount = presets::rpa_xy_mount();
  Observer obs(presets::site("hcro"), hcro_weather(), EarthOrientation{});
  Source s;
  s.ra = deg_to_rad(37.95);
  s.dec = deg_to_rad(89.26);  // Polaris
  const xy::Track t = xy::track_source(mount, obs, s, parse_utc("2026-12-13T20:00:00"), 6 * 3600.0, 60.0);
  for (const auto& p : t.samples) {
    EXPECT_NEAR(units::rad_to_deg(p.elevation), 40.8174, 1.0);
    EXPECT_LT(std::abs(p.xdot), units::in_to_m(0.01));  // a few thousandths of an inch per second
    EXPECT_EQ(p.flags & xy::kNoSolution, 0u);
  }
}

TEST(Track, SettingSourceIsFlaggedBelowTheElevationLimit) {
  const xy::XyMount mount = presets::rpa_xy_mount();
  Observer obs(presets::site("hcro"), hcro_weather(), EarthOrientation{});
  Source s;
  s.ra = deg_to_rad(83.633);
  s.dec = deg_to_rad(22.0145);
  const xy::Track t = xy::track_source(mount, obs, s, parse_utc("2026-12-14T07:00:00"), 8 * 3600.0, 300.0);
  EXPECT_TRUE(t.flags & xy::kBelowElevationLimit);
  for (const auto& p : t.samples)
    EXPECT_EQ(bool(p.flags & xy::kBelowElevationLimit), p.elevation < mount.description().elevation_limit);
  EXPECT_EQ(xy::flag_names(xy::kBelowElevationLimit | xy::kSpeedExceeded),
            "below_elevation_limit|speed_exceeded");
  EXPECT_THROW((void)xy::track_source(mount, obs, s, parse_utc("2026-12-14T07:00:00"), 10, 0), InputError);
}

TEST(TrackFile, GoodRows) {
  const auto rows = xy::parse_azel_track(
      "# pass of a satellite\ntime,az_deg,el_deg\n2026-12-13T20:00:00Z, 100.0, 10.0\n"
      "2026-12-13T20:00:01Z 101.0 12.0\n\n2026-12-13T20:00:02Z\t102.0\t14.0  # comment\n",
      "pass.csv");
  ASSERT_EQ(rows.size(), 3u);
  EXPECT_EQ(rows[1].line, 4);
}

TEST(TrackFile, SpeedsAreTheChainRuleOfTheDirectionsRates) {
  // A pass with known rates (az = 100° + 0.5°/s·t + 0.002°/s²·t², el = 30° + 0.2°/s·t), one row a second. The
  // speeds from the file must be the chain rule through the mount's analytic partials, ẋ = ∂x/∂A·Ȧ + ∂x/∂E·Ė
  // (the partials are checked against finite differences in test_xy_mount.cpp): a second model of the same
  // speed. Central differences over 1 s err by ~h²·x‴/6: measured ≤ 4e-5 relative here; the bound is 2e-4.
  std::string text;
  for (int k = 0; k <= 20; ++k)
    text += fmt::format("2026-12-13T20:00:{:02d} {:.12f} {:.12f}\n", k, 100.0 + 0.5 * k + 0.002 * k * k,
                        30.0 + 0.2 * k);
  const xy::XyMount mount = presets::rpa_xy_mount();
  const xy::Track t = xy::track_azel(mount, xy::parse_azel_track(text, "pass.txt"));
  ASSERT_EQ(t.samples.size(), 21u);
  for (int k = 1; k < 20; ++k) {
    const double az = deg_to_rad(100.0 + 0.5 * k + 0.002 * k * k), el = deg_to_rad(30.0 + 0.2 * k);
    const double az_dot = deg_to_rad(0.5 + 0.004 * k), el_dot = deg_to_rad(0.2);
    const xy::XyPoint p = mount.inverse(az, el);
    const double xdot = p.dx_dA * az_dot + p.dx_dE * el_dot, ydot = p.dy_dA * az_dot + p.dy_dE * el_dot;
    EXPECT_NEAR(t.samples[static_cast<std::size_t>(k)].xdot, xdot, 2e-4 * std::abs(xdot) + 1e-12) << k;
    EXPECT_NEAR(t.samples[static_cast<std::size_t>(k)].ydot, ydot, 2e-4 * std::abs(ydot) + 1e-12) << k;
  }
}

TEST(TrackFile, EachBadRowIsRejectedWithItsLine) {
  struct Bad {
    const char* text;
    int line;
    const char* says;
  } cases[] = {
      {"2026-12-13T20:00:00 100 10\n2026-12-13T20:00:01 abc 10\n", 2, "must be numbers"},
      {"2026-12-13T20:00:00 100\n", 1, "three fields"},
      {"2026-12-13T20:00:00 100 10 5\n", 1, "fourth field"},
      {"2026-12-13T25:00:00 100 10\n", 1, "valid UTC"},
      {"2026-12-13T20:00:01 100 10\n2026-12-13T20:00:00 100 10\n", 2, "does not follow"},
      {"2026-12-13T20:00:00 100 95\n", 1, "outside [-90, 90]"},
      {"2026-12-13T20:00:00 100 nan\n", 1, "finite"},
  };
  for (const Bad& b : cases) {
    try {
      (void)xy::parse_azel_track(b.text, "f.txt");
      ADD_FAILURE() << "accepted: " << b.text;
    } catch (const ConfigError& e) {
      EXPECT_EQ(e.line(), b.line) << e.what();
      EXPECT_NE(std::string(e.what()).find(b.says), std::string::npos) << e.what();
      EXPECT_EQ(std::string(e.what()).rfind("f.txt:" + std::to_string(b.line) + ":", 0), 0u) << e.what();
    }
  }
  EXPECT_THROW((void)xy::parse_azel_track("# nothing\n", "f.txt"), ConfigError);
  // The audit: a row with az 1e308 once passed and corrupted its neighbours' speeds; a "nan" row was taken as
  // a header. Each is refused at its line.
  const std::string head = "time az_deg el_deg\n2026-12-13T20:00:00 10 45\n";
  for (const auto& [row, says] :
       {std::pair{"2026-12-13T20:00:01 1e308 45", "azimuth 1e+308 deg is outside [-360, 720] deg"},
        std::pair{"2026-12-13T20:00:01 nan 45", "must be finite"},
        std::pair{"2026-12-13T20:00:01 10 inf", "must be finite"},
        std::pair{"2026-12-13T20:00:61 10 45", "second 60 or more"},
        std::pair{"2026-12-13T20:00:01 10 \xC3\x28", "not UTF-8 text"}}) {
    try {
      (void)xy::parse_azel_track(head + row + "\n", "f.txt");
      ADD_FAILURE() << row;
    } catch (const ConfigError& e) {
      EXPECT_EQ(e.line(), 3) << e.what();
      EXPECT_NE(std::string(e.what()).find(says), std::string::npos) << e.what();
    }
  }
  try {  // a first row of "nan" is data, not a header
    (void)xy::parse_azel_track("nan 10 45\n", "f.txt");
    ADD_FAILURE();
  } catch (const ConfigError& e) {
    EXPECT_EQ(e.line(), 1) << e.what();
  }
}
