// Configuration files: the presets load; every malformed or incomplete file is an error with its line.

#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "dishmotion/config/subreflector_config.hpp"
#include "dishmotion/core/units.hpp"
#include "dishmotion/presets.hpp"

using namespace dishmotion;
using namespace dishmotion::subreflector;

namespace {

std::string preset() { return std::string(presets::medicina_subreflector_toml()); }

std::string replaced(std::string text, const std::string& from, const std::string& to) {
  const auto at = text.find(from);
  EXPECT_NE(at, std::string::npos) << "the preset no longer contains: " << from;
  if (at != std::string::npos) text.replace(at, from.size(), to);
  return text;
}

int line_of(const std::string& text, const std::string& needle) {
  const auto at = text.find(needle);
  return 1 + static_cast<int>(std::count(text.begin(), text.begin() + static_cast<long>(at), '\n'));
}

// Parses `text`, expects a ConfigError, returns it.
ConfigError error_of(const std::string& text) {
  try {
    (void)config::parse_subreflector(text, "test.toml");
  } catch (const ConfigError& e) {
    return e;
  }
  ADD_FAILURE() << "no ConfigError";
  return ConfigError("", "", -1);
}

}  // namespace

TEST(Config, MedicinaPresetDescribesTheReportsLayout) {
  const SubreflectorDescription d = config::parse_subreflector(preset(), "preset");
  ASSERT_TRUE(d.linear.has_value());
  EXPECT_DOUBLE_EQ(d.linear->triangle_height, 1.791);
  EXPECT_DOUBLE_EQ(d.linear->y_inclination, units::deg_to_rad(8));
  EXPECT_DOUBLE_EQ(d.focus_distance, 0.3107);
  EXPECT_DOUBLE_EQ(d.vertex_circle_distance, 10.0304);
  ASSERT_EQ(d.mechanism.legs.size(), 3u);
  // Joints on the triangle: Z1 = (0, r − f), Z2 = (−l/2, −f), Z3 = (l/2, −f), from joint_polar.
  const double r = 1.791, f = r / 3, l = 2 * r / std::sqrt(3.0);
  EXPECT_NEAR(d.mechanism.legs[0].joint.x(), 0.0, 1e-15);
  EXPECT_NEAR(d.mechanism.legs[0].joint.y(), r - f, 1e-15);
  EXPECT_NEAR(d.mechanism.legs[1].joint.x(), -l / 2, 1e-6);  // the preset gives 1194 mm, not 2r/3 exactly
  EXPECT_NEAR(d.mechanism.legs[2].joint.y(), -f, 1e-6);
  EXPECT_NEAR((d.mechanism.legs[0].joint - d.mechanism.legs[0].pivot).norm(), 1.2, 1e-15);
}

TEST(Config, HexapodExampleLoads) {
  const Subreflector s = presets::hexapod_example();
  EXPECT_EQ(s.axis_count(), 6);
  EXPECT_FALSE(s.has_linear());
}

TEST(Config, LoadsFromAFile) {
  const Subreflector s(config::load_subreflector_file(std::string(DISHMOTION_SOURCE_DIR) +
                                                      "/presets/medicina-subreflector.toml"));
  EXPECT_EQ(s.name(), "Medicina 32 m subreflector");
  EXPECT_THROW((void)config::load_subreflector_file("/nonexistent/file.toml"), ConfigError);
}

TEST(Config, SyntaxErrorGivesTheLine) {
  const std::string text = replaced(preset(), "y_inclination_deg = 8 ", "y_inclination_deg = = 8 ");
  const ConfigError e = error_of(text);
  EXPECT_EQ(e.line(), line_of(text, "y_inclination_deg = = 8"));
  EXPECT_EQ(std::string(e.what()).rfind("test.toml:" + std::to_string(e.line()) + ":", 0), 0u) << e.what();
}

TEST(Config, MissingKeyNamesTheKeyAndTable) {
  const std::string text = replaced(preset(), "focus_distance_mm = 310.7", "");
  const ConfigError e = error_of(text);
  EXPECT_NE(std::string(e.what()).find("missing key 'pivots.focus_distance_mm'"), std::string::npos)
      << e.what();
  EXPECT_EQ(e.line(), line_of(text, "[pivots]"));
}

TEST(Config, WrongUnitIsAnUnknownKeyWithAHint) {
  const std::string text = replaced(preset(), "triangle_height_mm = 1791", "triangle_height_m = 1.791");
  const ConfigError e = error_of(text);
  const std::string msg = e.what();
  EXPECT_NE(msg.find("unknown key 'linear_model.triangle_height_m'"), std::string::npos) << msg;
  EXPECT_NE(msg.find("did you mean 'triangle_height_mm'"), std::string::npos) << msg;
  EXPECT_EQ(e.line(), line_of(text, "triangle_height_m ="));
}

TEST(Config, UnknownKeyInALegGivesTheLine) {
  const std::string text = replaced(preset(), "name = \"AZ2\"", "name = \"AZ2\"\ncolour = \"red\"");
  const ConfigError e = error_of(text);
  EXPECT_NE(std::string(e.what()).find("unknown key 'mechanism.leg[2].colour'"), std::string::npos)
      << e.what();
  EXPECT_EQ(e.line(), line_of(text, "colour"));
}

TEST(Config, WrongTypesAndNonFiniteValues) {
  EXPECT_NE(
      std::string(
          error_of(replaced(preset(), "focus_distance_mm = 310.7", "focus_distance_mm = \"310.7\"")).what())
          .find("must be a number"),
      std::string::npos);
  EXPECT_NE(
      std::string(error_of(replaced(preset(), "focus_distance_mm = 310.7", "focus_distance_mm = nan")).what())
          .find("not a finite number"),
      std::string::npos);
  EXPECT_NE(std::string(error_of(replaced(preset(), "x_mm = [-70, 70]", "x_mm = [70, -70]")).what())
                .find("lower <= upper"),
            std::string::npos);
  EXPECT_NE(std::string(error_of(replaced(preset(), "x_mm = [-70, 70]", "x_mm = [-70]")).what())
                .find("[lower, upper]"),
            std::string::npos);
  EXPECT_NE(std::string(error_of(replaced(preset(), "axis = \"x\"", "axis = \"w\"")).what())
                .find("must be \"x\", \"y\" or \"z\""),
            std::string::npos);
  EXPECT_NE(
      std::string(
          error_of(replaced(preset(), "triangle_height_mm = 1791", "triangle_height_mm = -1791")).what())
          .find("'linear_model.triangle_height_mm' = -1791: outside the physical range (0, 100000] mm"),
      std::string::npos);
}

TEST(Config, InconsistentMechanismIsAConfigError) {
  // Removing a guide leaves two stages and one guide.
  const std::string text = replaced(preset(), "[[mechanism.guide]]\naxis = \"y\"", "");
  const ConfigError e = error_of(text);
  EXPECT_NE(std::string(e.what()).find("2 prismatic stages but 1 guides"), std::string::npos) << e.what();
}

TEST(Config, RotationAboutZForAFiveAxisMechanismIsRefused) {
  const std::string text =
      replaced(preset(), "theta_y_deg = [-5, 5]", "theta_y_deg = [-5, 5]\ntheta_z_deg = [-1, 1]");
  EXPECT_NE(std::string(error_of(text).what()).find("not among mechanism.free_rotations"), std::string::npos);
}

TEST(Config, InclinationNeedsAPerpendicularDirection) {
  const std::string text =
      replaced(preset(), "inclined_towards = [0, 0, -1]", "inclined_towards = [0, 1, 0]");
  EXPECT_NE(std::string(error_of(text).what()).find("perpendicular"), std::string::npos);
}
