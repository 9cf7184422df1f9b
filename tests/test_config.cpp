// Configuration files: the presets load; every malformed or incomplete file is an error with its line.

#include <gtest/gtest.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstring>
#include <fstream>
#include <functional>
#include <string>
#include <vector>

#include "dishmotion/config/drives_config.hpp"
#include "dishmotion/config/positioner_config.hpp"
#include "dishmotion/config/receivers_config.hpp"
#include "dishmotion/config/subreflector_config.hpp"
#include "dishmotion/config/xy_config.hpp"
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

// ---- Physical ranges: every number of every preset, set to 1e308 (and, where it must be positive, to -1),
// is a ConfigError at exactly that number's line. The lines are found here from the presets' text, not from
// the readers, so a key that a reader takes without a range check fails this test.

namespace {

struct PresetFile {
  std::string name;
  std::string text;
  std::function<void(const std::string&)> parse;
};

std::vector<PresetFile> all_presets() {
  return {
      {"medicina-subreflector", preset(),
       [](const std::string& t) { (void)config::parse_subreflector(t, "f.toml"); }},
      {"hexapod", std::string(presets::hexapod_example_toml()),
       [](const std::string& t) { (void)config::parse_subreflector(t, "f.toml"); }},
      {"rpa-xy-mount", std::string(presets::rpa_xy_mount_toml()),
       [](const std::string& t) { (void)config::parse_xy_mount(t, "f.toml"); }},
      {"sites", std::string(presets::sites_toml()),
       [](const std::string& t) { (void)config::parse_sites(t, "f.toml"); }},
      {"medicina-drives", std::string(presets::medicina_drives_toml()),
       [](const std::string& t) { (void)config::parse_drives(t, "f.toml"); }},
      {"motor-catalog", std::string(presets::motor_catalog_toml()),
       [](const std::string& t) { (void)config::parse_motor_catalog(t, "f.toml"); }},
      {"medicina-positioner", std::string(presets::medicina_positioner_toml()),
       [](const std::string& t) { (void)config::parse_positioner(t, "f.toml"); }},
      {"medicina-receivers", std::string(presets::medicina_receivers_toml()),
       [](const std::string& t) { (void)config::parse_receivers(t, "f.toml"); }},
  };
}

// Each "key = <number>" line (a plain number, not an array or a string) of a TOML text: (line, key, value
// span).
struct NumberAt {
  int line;
  std::string key;
  std::size_t begin, end;  // of the number in the text
};
std::vector<NumberAt> numbers_of(const std::string& text) {
  // Plain scanning rather than <regex> (whose GCC 12 code trips -Wmaybe-uninitialized under the sanitizers).
  auto is_key_char = [](char c) { return std::isalnum(static_cast<unsigned char>(c)) || c == '_'; };
  std::vector<NumberAt> out;
  std::size_t pos = 0;
  int line = 0;
  while (pos < text.size()) {
    const std::size_t eol = std::min(text.find('\n', pos), text.size());
    ++line;
    std::size_t i = pos;
    while (i < eol && is_key_char(text[i])) ++i;
    const std::string key = text.substr(pos, i - pos);
    while (i < eol && (text[i] == ' ' || text[i] == '\t')) ++i;
    if (!key.empty() && !std::isdigit(static_cast<unsigned char>(key[0])) && i < eol && text[i] == '=') {
      ++i;
      while (i < eol && (text[i] == ' ' || text[i] == '\t')) ++i;
      const std::size_t begin = i;
      if (i < eol && (text[i] == '-' || text[i] == '+')) ++i;
      if (i < eol && std::isdigit(static_cast<unsigned char>(text[i]))) {
        while (i < eol &&
               (std::isdigit(static_cast<unsigned char>(text[i])) || std::strchr("_.eE+-", text[i])))
          ++i;
        const std::size_t end = i;
        while (i < eol && (text[i] == ' ' || text[i] == '\t')) ++i;
        if (i == eol || text[i] == '#') out.push_back({line, key, begin, end});
      }
    }
    pos = eol + 1;
  }
  return out;
}

}  // namespace

TEST(ConfigRanges, EveryNumberOfEveryPresetHasAPhysicalRange) {
  int checked = 0;
  for (const PresetFile& f : all_presets()) {
    ASSERT_NO_THROW(f.parse(f.text)) << f.name;
    for (const NumberAt& n : numbers_of(f.text)) {
      for (const char* bad : {"1e308", "-1e308"}) {
        std::string t = f.text;
        t.replace(n.begin, n.end - n.begin, bad);
        try {
          f.parse(t);
          ADD_FAILURE() << f.name << ":" << n.line << ": " << n.key << " = " << bad << " was accepted";
        } catch (const ConfigError& e) {
          EXPECT_EQ(e.source(), "f.toml");
          EXPECT_EQ(e.line(), n.line) << f.name << " " << n.key << ": " << e.what();
          EXPECT_NE(std::string(e.what()).find(n.key), std::string::npos) << e.what();
        }
        ++checked;
      }
    }
  }
  EXPECT_GT(checked, 1000)
      << checked;  // the presets hold 675 plain numbers (two values each); a scan matching none would pass
}

TEST(ConfigRanges, ValuesNoMechanismCanHaveAreRefused) {
  // The audit's cases, each at its line, in the units of the file.
  struct Case {
    std::string file, from, to, says;
  };
  const std::vector<Case> cases = {
      {"medicina-subreflector", "focus_distance_mm = 310.7", "focus_distance_mm = -310.7", "(0, 100000] mm"},
      {"medicina-subreflector", "vertex_circle_distance_mm = 10030.4", "vertex_circle_distance_mm = -10030.4",
       "(0, 100000] mm"},
      {"medicina-drives", "encoder_counts_per_rev = 4096", "encoder_counts_per_rev = 0", "[1, 1e+09] counts"},
      {"medicina-subreflector", "radius_mm = 1194", "radius_mm = -1194", "(0, 100000] mm"},
      {"medicina-subreflector", "inclination_deg = 8            #", "inclination_deg = 1e308 #",
       "[0, 90] deg"},
  };
  for (const Case& c : cases) {
    for (const PresetFile& f : all_presets()) {
      if (f.name != c.file) continue;
      const std::string t = replaced(f.text, c.from, c.to);
      try {
        f.parse(t);
        ADD_FAILURE() << c.to << " accepted";
      } catch (const ConfigError& e) {
        EXPECT_EQ(e.line(), line_of(f.text, c.from)) << e.what();
        EXPECT_NE(std::string(e.what()).find(c.says), std::string::npos) << e.what();
      }
    }
  }
}

TEST(ConfigRanges, ModelErrorsFoundAfterParsingNameTheFileAndThePartsLine) {
  // A leg whose pivot is its joint (the mechanism finds it, not the reader): at the leg's [[mechanism.leg]].
  const std::string hex(presets::hexapod_example_toml());
  const auto legs = hex.find("[[mechanism.leg]]");
  ASSERT_NE(legs, std::string::npos);
  // The first leg's block: give its pivot the joint's coordinates.
  const auto joint = hex.find("joint_", legs), pivot = hex.find("pivot_", legs);
  ASSERT_TRUE(joint != std::string::npos && pivot != std::string::npos);
  const std::string joint_line = hex.substr(joint, hex.find('\n', joint) - joint);
  std::string t = hex;
  const auto pivot_end = t.find('\n', pivot);
  t.replace(pivot, pivot_end - pivot, "pivot_" + joint_line.substr(std::string("joint_").size()));
  try {
    (void)config::parse_subreflector(t, "hex.toml");
    FAIL() << "a leg of zero length was accepted";
  } catch (const ConfigError& e) {
    EXPECT_EQ(e.source(), "hex.toml");
    EXPECT_EQ(e.line(), line_of(hex, "[[mechanism.leg]]")) << e.what();
    EXPECT_NE(std::string(e.what()).find("pivot and joint coincide"), std::string::npos) << e.what();
  }
  // A park position outside its stroke (the positioner finds it): at [focus_change] of the positioner file.
  const std::string pos(presets::medicina_positioner_toml());
  const std::string park = "receiver_park_mm = { YP = 0,";
  ASSERT_NE(pos.find(park), std::string::npos);
  const std::string bad = replaced(pos, park, "receiver_park_mm = { YP = 9000,");
  presets::PositionerFiles files;
  files.positioner = testing::TempDir() + "/park.toml";
  std::ofstream(files.positioner) << bad;
  try {
    (void)presets::positioner(files);
    FAIL() << "a park position outside its stroke was accepted";
  } catch (const ConfigError& e) {
    EXPECT_EQ(e.source(), files.positioner);
    EXPECT_EQ(e.line(), line_of(pos, "[focus_change]")) << e.what();
    EXPECT_NE(std::string(e.what()).find("YP = 9000 mm is outside its stroke"), std::string::npos)
        << e.what();
  }
}
