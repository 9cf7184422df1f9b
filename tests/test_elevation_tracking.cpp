// Elevation tracking from measured data (spec subreflector.md §6): the laser-tracker importer, the receivers
// preset, the conversion of actuator polynomials to pose polynomials and back, and the pivot distance.

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>

#include "dishmotion/config/receivers_config.hpp"
#include "dishmotion/core/error.hpp"
#include "dishmotion/core/units.hpp"
#include "dishmotion/presets.hpp"
#include "dishmotion/subreflector/elevation_tracking.hpp"
#include "dishmotion/subreflector/pivot.hpp"
#include "test_support.hpp"

using namespace dishmotion;
using namespace dishmotion::subreflector;
using units::deg_to_rad;
using units::mm_to_m;

namespace {

const Subreflector& medicina() { return test::medicina_subreflector(); }

const ReceiverTrack& receiver(const std::vector<ReceiverTrack>& all, const std::string& code) {
  for (const auto& r : all)
    if (r.code == code) return r;
  throw std::runtime_error("no receiver " + code);
}

std::vector<ReceiverTrack> cassegrain() {
  std::vector<ReceiverTrack> out;
  for (const auto& r : presets::medicina_receivers())
    if (r.focus == "secondary") out.push_back(r);
  return out;
}

// The measured file, where the workplace provides it (it is not part of the project's tree: its licence
// forbids copying it).
std::string measured_file() {
  const std::filesystem::path p = std::filesystem::path(DISHMOTION_SOURCE_DIR) / ".." / "shared" / "data" /
                                  "medicina" / "laser-tracker-axis-positions.txt";
  std::ifstream in(p);
  if (!in) return {};
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// The line number a ConfigError names, or -1.
int error_line(const std::string& text) {
  try {
    (void)parse_laser_tracker(text, "t.txt");
  } catch (const ConfigError& e) {
    return e.line();
  }
  return -1;
}

}  // namespace

TEST(LaserTracker, ReadsTermsInAnyOrderWithDecimalCommas) {
  const auto t = parse_laser_tracker(
      "P9\n"
      "Z1 = 1,5*El°^2 - 0,25*El° + 10,0\n"
      "X = 2,0 + 3,0*El - 0,5*El°^4\n"  // "El" without the degree sign, constant first
      "Y = 1\nZ2 = 2\nZ3 = 3\n",
      "t.txt");
  ASSERT_EQ(t.size(), 1u);
  EXPECT_EQ(t[0].code, "P9");
  ASSERT_EQ(t[0].actuators, (std::vector<std::string>{"AZ1", "AX", "AY", "AZ2", "AZ3"}));
  const auto z1 = polynomial_to_mm_per_deg(t[0].polynomials[0]);
  EXPECT_NEAR(z1[0], 10.0, 1e-12);
  EXPECT_NEAR(z1[1], -0.25, 1e-12);
  EXPECT_NEAR(z1[2], 1.5, 1e-12);
  const auto x = polynomial_to_mm_per_deg(t[0].polynomials[1]);
  EXPECT_NEAR(x[0], 2.0, 1e-12);
  EXPECT_NEAR(x[1], 3.0, 1e-12);
  EXPECT_NEAR(x[4], -0.5, 1e-12);
  // Evaluated in SI: at 10°, Z1 = 150 − 2.5 + 10 mm.
  EXPECT_NEAR(t[0].polynomials[0](deg_to_rad(10.0)), mm_to_m(157.5), 1e-12);
}

TEST(LaserTracker, MalformedLinesNameTheirLine) {
  EXPECT_EQ(error_line("Z1 = 1,0\n"), 1);                // before any feed position
  EXPECT_EQ(error_line("P0\n\nZ1 = 1,0*Eq + 2\n"), 3);   // unknown term
  EXPECT_EQ(error_line("P0\nZ1 = 1,0\nZ2 = abc\n"), 3);  // not a number
  EXPECT_EQ(error_line("P0\nZ1 = 1,0*El°^7\n"), 2);      // degree above 4
  EXPECT_EQ(error_line("P0\nZ1 = 1,0\nZ1 = 2,0\n"), 3);  // given twice
  EXPECT_EQ(error_line("P0\nZ1 =\n"), 2);                // empty
  EXPECT_EQ(error_line("P0\nZ1 = 1,0*El°^\n"), 2);       // power without a digit
  EXPECT_EQ(error_line("P0\nZ1 = 1,0 2,0\n"), 2);        // two numbers, no operator
  EXPECT_EQ(error_line("P0\n(garbage line)\n"), 2);
  EXPECT_EQ(error_line("P0\nZ1 = 1,0 + -2,0*El\n"), 2);  // two signs in a row
  EXPECT_EQ(error_line(""), 1);                          // no feed positions at all
  EXPECT_EQ(error_line("P0\n\n\n"), 1);                  // ... and at the end of a longer file, its last line
  EXPECT_EQ(error_line("\n\n\n"), 3);
  try {
    (void)parse_laser_tracker("P0\nZ1 = 1,0*Eq\n", "axis.txt");
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("axis.txt:2:"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("Eq"), std::string::npos) << e.what();
  }
}

TEST(LaserTracker, FormatThenParseGivesThePresetBack) {
  const auto preset = cassegrain();
  const std::string text = format_laser_tracker(preset);
  EXPECT_NE(text.find("El\xC2\xB0^4"), std::string::npos);
  EXPECT_NE(text.find(','), std::string::npos);
  const auto back = parse_laser_tracker(text, "formatted");
  ASSERT_EQ(back.size(), preset.size());
  for (std::size_t r = 0; r < preset.size(); ++r) {
    EXPECT_EQ(back[r].code, preset[r].feed_position);
    ASSERT_EQ(back[r].actuators, preset[r].actuators);
    for (std::size_t a = 0; a < preset[r].polynomials.size(); ++a)
      for (std::size_t k = 0; k < 5; ++k)
        EXPECT_NEAR(back[r].polynomials[a].c[k], preset[r].polynomials[a].c[k],
                    1e-15 * (1 + std::abs(preset[r].polynomials[a].c[k])));
  }
}

TEST(LaserTracker, TheMeasuredFileEqualsThePreset) {
  const std::string text = measured_file();
  if (text.empty()) GTEST_SKIP() << "../shared/data/medicina/laser-tracker-axis-positions.txt is not here";
  const auto file = parse_laser_tracker(text, "laser-tracker-axis-positions.txt");
  const auto preset = cassegrain();
  ASSERT_EQ(file.size(), 5u);
  ASSERT_EQ(preset.size(), 5u);
  for (std::size_t r = 0; r < 5; ++r) {
    EXPECT_EQ(file[r].code, preset[r].feed_position);
    for (const std::string& name : preset[r].actuators) {
      const auto fi = std::find(file[r].actuators.begin(), file[r].actuators.end(), name);
      ASSERT_NE(fi, file[r].actuators.end()) << name;
      const auto pi = std::find(preset[r].actuators.begin(), preset[r].actuators.end(), name);
      const Polynomial& fp = file[r].polynomials[static_cast<std::size_t>(fi - file[r].actuators.begin())];
      const Polynomial& pp =
          preset[r].polynomials[static_cast<std::size_t>(pi - preset[r].actuators.begin())];
      for (double el = 0; el <= 90; el += 5)
        EXPECT_NEAR(fp(deg_to_rad(el)), pp(deg_to_rad(el)), 1e-12) << preset[r].code << " " << name;
    }
  }
}

TEST(Receivers, PresetHasTheFiveFeedsAndThePrimaryReceivers) {
  const auto all = presets::medicina_receivers();
  ASSERT_EQ(all.size(), 7u);
  const std::vector<std::pair<std::string, std::string>> feeds = {
      {"KQW", "P0"}, {"KKC0", "P3a"}, {"KKC1", "P3b"}, {"CCC", "P8"}, {"CHC", "P6"}};
  for (const auto& [code, fp] : feeds) {
    const auto& r = receiver(all, code);
    EXPECT_EQ(r.feed_position, fp);
    EXPECT_EQ(r.focus, "secondary");
    EXPECT_EQ(r.actuators.size(), 5u);
  }
  const auto& xxp = receiver(all, "XXP");
  EXPECT_EQ(xxp.focus, "primary");
  EXPECT_NEAR(xxp.polynomials[0](0.7), mm_to_m(-331.09), 1e-15);
  EXPECT_NEAR(xxp.polynomials[1](0.7), mm_to_m(-306.92), 1e-15);
  const auto& llp = receiver(all, "LLP");
  EXPECT_NEAR(llp.polynomials[0](0.1), mm_to_m(-5.09), 1e-15);
  EXPECT_NEAR(llp.polynomials[1](0.1), mm_to_m(-302.32), 1e-15);
  // KQW's Z1 at 45° by hand from the coefficients (mm, El in degrees).
  const double e = 45.0;
  const double z1 = -0.00000003530387 * std::pow(e, 4) + 0.00001035559033 * std::pow(e, 3) +
                    0.001023215313 * e * e - 0.22416462984294 * e + 10.4780417597702;
  const ActuatorVector a = readings_at(medicina(), receiver(all, "KQW"), deg_to_rad(45.0));
  EXPECT_NEAR(units::m_to_mm(a[2]), z1, 1e-9);  // AZ1 is the third actuator
}

TEST(Receivers, MalformedFilesNameTheLine) {
  auto line_of = [](const std::string& text) {
    try {
      (void)config::parse_receivers(text, "r.toml");
    } catch (const ConfigError& e) {
      return e.line();
    }
    return -1;
  };
  EXPECT_EQ(line_of("[[receiver]]\ncode = \"A\"\nfocus = \"tertiary\"\n"), 3);
  EXPECT_EQ(line_of("[[receiver]]\ncode = \"A\"\nfocus = \"secondary\"\n[receiver.polynomials_mm]\n"
                    "AZ1 = [1, 2, 3]\n"),
            5);  // three coefficients, five needed
  EXPECT_EQ(line_of("[[receiver]]\ncode = \"A\"\nfocus = \"primary\"\ncolour = 1\n[receiver.positions_mm]\n"
                    "YP = 1\nZP = 2\n"),
            4);  // unknown key
  // A syntax error: the array opened on line 5 is never closed; toml++ reports its line.
  EXPECT_EQ(line_of("[[receiver]]\ncode = \"A\"\nfocus = \"primary\"\n[receiver.positions_mm]\nYP = [1\n"),
            5);
}

TEST(ElevationTracking, OutsideTheRangeIsRefusedNotClamped) {
  const auto all = presets::medicina_receivers();
  const auto& kqw = receiver(all, "KQW");
  EXPECT_THROW((void)readings_at(medicina(), kqw, deg_to_rad(91.0)), LimitError);
  EXPECT_THROW((void)readings_at(medicina(), kqw, deg_to_rad(-1.0)), LimitError);
  EXPECT_THROW((void)readings_at(medicina(), kqw, std::nan("")), InputError);
  // A receiver whose polynomial leaves the stroke: AZ1 at 128 mm (limit ±125 mm) is refused with both.
  ReceiverTrack bad = kqw;
  const auto az1 = std::find(bad.actuators.begin(), bad.actuators.end(), "AZ1") - bad.actuators.begin();
  bad.polynomials[static_cast<std::size_t>(az1)].c[0] += mm_to_m(125.0);
  try {
    (void)readings_at(medicina(), bad, deg_to_rad(45.0));
    FAIL();
  } catch (const LimitError& e) {
    EXPECT_NE(std::string(e.what()).find("AZ1"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("125"), std::string::npos) << e.what();
    EXPECT_DOUBLE_EQ(e.upper(), mm_to_m(125.0));
  }
  // A missing actuator is an input error, not a zero.
  ReceiverTrack partial = kqw;
  partial.actuators.pop_back();
  partial.polynomials.pop_back();
  EXPECT_THROW((void)readings_at(medicina(), partial, deg_to_rad(45.0)), InputError);
}

TEST(ElevationTracking, PurePistonGivesZeroTilt) {
  const Subreflector& s = medicina();
  for (Model m : {Model::kLinear, Model::kExact}) {
    for (double dz : {-65.0, -1.0, 0.5, 37.0, 69.0}) {  // within z's ±70 mm
      ActuatorVector a = s.readings_from_strokes(ActuatorVector::Zero(5));
      for (int i = 2; i < 5; ++i) a[i] += mm_to_m(dz);
      const ForwardSolution f = s.forward(a, m);
      ASSERT_TRUE(f.converged);
      EXPECT_NEAR(f.pose.theta_x, 0.0, 1e-14) << model_name(m) << " " << dz;
      EXPECT_NEAR(f.pose.theta_y, 0.0, 1e-14) << model_name(m) << " " << dz;
      EXPECT_NEAR(f.pose.x, 0.0, 1e-12);
      EXPECT_NEAR(f.pose.y, 0.0, 1e-12);
    }
  }
  // The linear model is a superposition: adding a piston to a receiver's readings changes no tilt.
  const auto all = presets::medicina_receivers();
  const ReceiverTrack& kqw = receiver(all, "KQW");
  ActuatorVector a = readings_at(s, kqw, deg_to_rad(30.0));
  const Pose before = s.forward(a, Model::kLinear).pose;
  for (int i = 2; i < 5; ++i) a[i] += mm_to_m(5.0);
  const Pose after = s.forward(a, Model::kLinear).pose;
  EXPECT_NEAR(after.theta_x, before.theta_x, 1e-15);
  EXPECT_NEAR(after.theta_y, before.theta_y, 1e-15);
}

TEST(ElevationTracking, PosePolynomialAt45DegThroughTheInverseIsTheRawReading) {
  const Subreflector& s = medicina();
  for (const ReceiverTrack& r : cassegrain()) {
    for (Model m : {Model::kLinear, Model::kExact}) {
      const PosePolynomials pp = to_pose_polynomials(s, m, r, 0.0, deg_to_rad(90.0));
      ASSERT_TRUE(pp.converged);
      // The pose is nearly quartic in elevation: measured misfits ≤ 3 nm and ≤ 2.2e-9 rad (0.5 mas).
      EXPECT_LT(pp.position_fit_error, 1e-8) << r.code;  // [m]
      EXPECT_LT(pp.angle_fit_error, 1e-8) << r.code;     // [rad]
      const double e = deg_to_rad(45.0);
      Pose p;
      for (int k = 0; k < 5; ++k) p[static_cast<Dof>(k)] = pp.pose[static_cast<std::size_t>(k)](e);
      const ActuatorVector through = s.inverse(p, m);
      const ActuatorVector raw = readings_at(s, r, e);
      for (int i = 0; i < 5; ++i)
        EXPECT_NEAR(through[i], raw[i], 1e-8) << r.code << " " << model_name(m) << " axis " << i;  // 10 nm
    }
  }
}

TEST(ElevationTracking, ActuatorToPoseAndBackRoundTrip) {
  const Subreflector& s = medicina();
  std::mt19937_64 rng(20261214);
  std::uniform_real_distribution<double> el(0.0, 90.0);
  for (const ReceiverTrack& r : cassegrain()) {
    const PosePolynomials pp = to_pose_polynomials(s, Model::kExact, r, 0.0, deg_to_rad(90.0));
    ASSERT_TRUE(pp.converged);
    double fit = -1;
    const ReceiverTrack back =
        to_actuator_polynomials(s, Model::kExact, pp, r.code, 0.0, deg_to_rad(90.0), &fit);
    EXPECT_GE(fit, 0.0);
    EXPECT_LT(fit, 1e-8);  // [m]; measured ≤ 2.8 nm
    for (int k = 0; k < 200; ++k) {
      const double e = deg_to_rad(el(rng));
      const ActuatorVector a = readings_at(s, r, e), b = readings_at(s, back, e);
      for (int i = 0; i < 5; ++i) ASSERT_NEAR(a[i], b[i], 2e-8) << r.code;
    }
  }
  // The conversion goes through the model, not through constants: a fit over a range that is out of the
  // mechanism's reach fails with the limit, and a bad range is an input error.
  EXPECT_THROW((void)to_pose_polynomials(s, Model::kExact, cassegrain()[0], 0.5, 0.4), InputError);
  EXPECT_THROW((void)to_pose_polynomials(s, Model::kExact, cassegrain()[0], 0.0, deg_to_rad(100.0)),
               LimitError);
}

TEST(ElevationTracking, PivotEstimatorRecoversAKnownDistance) {
  // Synthetic receivers made by rotating one pose about a pivot at 310.7 mm: the estimator must give it back.
  const Subreflector& s = medicina();
  const double D = mm_to_m(310.7);
  std::vector<ReceiverTrack> synthetic;
  for (auto [tx, ty] : {std::pair{0.0, 0.0}, {2.0, 1.0}, {-1.5, 3.0}, {3.5, -2.0}, {-2.5, -3.0}}) {
    Pose rot;
    rot.theta_x = deg_to_rad(tx);
    rot.theta_y = deg_to_rad(ty);
    rot.z = mm_to_m(3.0);
    const Pose p = rotate_about(rot, Eigen::Vector3d(0, 0, D));
    const ActuatorVector a = s.inverse(p, Model::kExact);
    ReceiverTrack t{.code = std::string("synthetic"),
                    .feed_position = {},
                    .focus = "secondary",
                    .description = {},
                    .actuators = {},
                    .polynomials = {}};
    t.actuators = s.actuator_names();
    for (int i = 0; i < 5; ++i) {
      Polynomial c;
      c.c[0] = a[i];
      c.c[1] = mm_to_m(0.01);  // the same gravity term for all: differences do not see it
      t.polynomials.push_back(c);
    }
    synthetic.push_back(t);
  }
  const PivotFit fit = fit_pivot_distance(s, Model::kExact, synthetic, 0.0);
  ASSERT_TRUE(fit.converged);
  // The rotation moves O by D·sin θ (and tilts the path in z), the estimator assumes D·θ: at these angles
  // (≤ 3.5° from their mean) that costs 0.085 %; 0.15 % is the bound. One pivot: the per-axis fits agree.
  EXPECT_NEAR(fit.joint.distance, D, 0.0015 * D);
  ASSERT_TRUE(fit.theta_x && fit.theta_y);
  EXPECT_NEAR(fit.theta_x->distance, D, 0.0015 * D);
  EXPECT_NEAR(fit.theta_y->distance, D, 0.0015 * D);
  EXPECT_GE(fit.joint.residual, 0.0);
  EXPECT_LT(fit.joint.residual, mm_to_m(0.05));
  EXPECT_EQ(fit.receivers, 5);
  EXPECT_THROW((void)fit_pivot_distance(s, Model::kExact, {synthetic[0]}, 0.0), InputError);
}

TEST(ElevationTracking, PerAxisPivotFitsSeparateTwoPivots) {
  // Feeds placed by tilting about x around a point at D1 and about y around a point at D2: the θx fit must
  // find D1, the θy fit D2 (each to the 0.15 % of the small-angle approximation), the joint one in between.
  const Subreflector& s = medicina();
  const double D1 = mm_to_m(250.0), D2 = mm_to_m(400.0);
  std::vector<ReceiverTrack> feeds;
  for (auto [tx, ty] : {std::pair{0.0, 0.0}, {2.0, 1.0}, {-1.5, 3.0}, {3.5, -2.0}, {-2.5, -3.0}}) {
    Pose p;
    p.theta_x = deg_to_rad(tx);
    p.theta_y = deg_to_rad(ty);
    // Small-angle placement: Δy = D1·θx, Δx = −D2·θy (the estimator's own model, exact here).
    p.y = D1 * p.theta_x;
    p.x = -D2 * p.theta_y;
    const ActuatorVector a = s.inverse(p, Model::kExact);
    ReceiverTrack t;
    t.code = "two-pivot";
    t.actuators = s.actuator_names();
    for (int i = 0; i < 5; ++i) {
      Polynomial c;
      c.c[0] = a[i];
      t.polynomials.push_back(c);
    }
    feeds.push_back(t);
  }
  const PivotFit fit = fit_pivot_distance(s, Model::kExact, feeds, 0.0);
  ASSERT_TRUE(fit.converged && fit.theta_x && fit.theta_y);
  EXPECT_NEAR(fit.theta_x->distance, D1, 1e-9);
  EXPECT_NEAR(fit.theta_y->distance, D2, 1e-9);
  EXPECT_LT(fit.theta_x->residual, 1e-9);
  EXPECT_LT(fit.theta_y->residual, 1e-9);
  EXPECT_GT(fit.joint.distance, D1);
  EXPECT_LT(fit.joint.distance, D2);
  EXPECT_GT(fit.joint.residual, mm_to_m(1.0));  // one pivot cannot explain both
}

TEST(ElevationTracking, TheMeasuredFeedsAreNotARotationAboutTheFocus) {
  // The five measured Cassegrain feeds (presets/medicina-receivers.toml). Two models against each other: the
  // linear and the exact kinematics see the same offsets, so their pivot fits agree to 1 mm. The fit explains
  // the offsets to 0.2 mm rms, and yet the pivot it finds is not the focus (D = 310.7 mm, report §5): more
  // than 5 % away, far beyond what the residual allows — the feeds were placed by measurement.
  const Subreflector& s = medicina();
  const PivotFit lin = fit_pivot_distance(s, Model::kLinear, cassegrain(), deg_to_rad(45.0));
  const PivotFit ex = fit_pivot_distance(s, Model::kExact, cassegrain(), deg_to_rad(45.0));
  ASSERT_TRUE(lin.converged && ex.converged);
  EXPECT_NEAR(lin.joint.distance, ex.joint.distance, mm_to_m(1.0));
  EXPECT_LT(ex.joint.residual, mm_to_m(0.2));
  const double D = s.description().focus_distance;
  EXPECT_GT(std::abs(ex.joint.distance - D), 0.05 * D);
  EXPECT_GT(std::abs(ex.joint.distance - D), 20 * ex.joint.residual);
}

TEST(LaserTracker, RefusesWhatNoMeasurementGives) {
  // The audit's cases, each at its line: numbers that are not finite, axes that are not the file's five,
  // a feed missing an axis, two terms of one degree (once summed silently), bytes that are not UTF-8.
  const std::string full = "Y = 1\nZ1 = 1\nZ2 = 2\nZ3 = 3\n";
  struct Case {
    std::string text, says;
    int line;
  };
  const std::vector<Case> cases = {
      {"P0\nX = nan\n" + full, "coefficient 'nan' is not a finite number", 2},
      {"P0\nX = 1,0 + inf*El°\n" + full, "coefficient 'inf'", 2},
      {"P0\nX = 1e400\n" + full, "cannot read a coefficient at '1e400'", 2},
      {"P0\nX = 1e7\n" + full, "within ±1e+06", 2},
      {"P0\nQ = 1\n" + full, "'Q' is not an axis", 2},
      {"P0\nZ4 = 1\n" + full, "'Z4' is not an axis", 2},
      {"P0\nz1 = 1\n", "'z1' is not an axis", 2},
      {"P0\n= 1\n", "'' is not an axis", 2},
      {"P0\nX = 1\nY = 1\nZ1 = 1\nZ2 = 1\n", "feed position P0 has no polynomial for Z3", 1},
      {"P0\n" + full + "X = 1\nP1\nX = 1\n", "feed position P1 has no polynomial for Y", 7},
      {"P0\nX = 1,0*El° + 2,0*El°\n" + full, "two terms of degree 1", 2},
      {"P0\nX = 1 + 2\n" + full, "two terms of degree 0", 2},
      {"P0\nX = 1\n" + full + "\xFF\n", "not UTF-8 text (byte 0xFF at column 1)", 7},
      {"P0\nX = 1,0*El\xC2\n", "not UTF-8 text", 2},
  };
  for (const Case& c : cases) {
    try {
      (void)parse_laser_tracker(c.text, "lt.txt");
      ADD_FAILURE() << "accepted: " << c.text;
    } catch (const ConfigError& e) {
      EXPECT_EQ(e.line(), c.line) << e.what();
      EXPECT_NE(std::string(e.what()).find(c.says), std::string::npos) << e.what();
      EXPECT_EQ(std::string(e.what()).rfind("lt.txt:" + std::to_string(c.line) + ": ", 0), 0u) << e.what();
    }
  }
}
