// The command-line tool, run as a user would: names of commands, flags and JSON keys, exit codes, and results
// equal to the library's.

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <sys/wait.h>
#include <algorithm>
#include <array>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

namespace {

struct CliRun {
  int code = -1;
  std::string out;  // stdout and stderr together
};

CliRun run(const std::string& args) {
  const std::string cmd = std::string(DISHMOTION_CLI) + " " + args + " 2>&1";
  CliRun r;
  FILE* pipe = popen(cmd.c_str(), "r");
  if (!pipe) return r;
  std::array<char, 4096> buf{};
  std::size_t n;
  while ((n = fread(buf.data(), 1, buf.size(), pipe)) > 0) r.out.append(buf.data(), n);
  const int status = pclose(pipe);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

nlohmann::json json_of(const CliRun& r) {
  EXPECT_EQ(r.code, 0) << r.out;
  return nlohmann::json::parse(r.out);
}

const std::string kPose = "--x-mm 10 --y-mm -20 --z-mm 15 --theta-x-deg 1.5 --theta-y-deg -2";

}  // namespace

TEST(Cli, VersionIsTheVersionFile) {
  std::ifstream f(std::string(DISHMOTION_SOURCE_DIR) + "/VERSION");
  std::string version;
  f >> version;
  const CliRun r = run("--version");
  EXPECT_EQ(r.code, 0);
  EXPECT_NE(r.out.find(version), std::string::npos) << r.out;
}

TEST(Cli, InverseJsonKeys) {
  for (const char* model : {"linear", "exact"}) {
    const auto j = json_of(run("subreflector inverse " + kPose + " --json --model " + std::string(model)));
    for (const char* k : {"AX_mm", "AY_mm", "AZ1_mm", "AZ2_mm", "AZ3_mm"}) EXPECT_TRUE(j.contains(k)) << k;
    EXPECT_DOUBLE_EQ(j["AX_mm"].get<double>(), 10.0);
  }
}

TEST(Cli, ForwardJsonKeysAndRoundTrip) {
  const auto inv = json_of(run("subreflector inverse " + kPose + " --json"));
  char args[512];
  std::snprintf(args, sizeof args, "--ax-mm %.17g --ay-mm %.17g --az1-mm %.17g --az2-mm %.17g --az3-mm %.17g",
                inv["AX_mm"].get<double>(), inv["AY_mm"].get<double>(), inv["AZ1_mm"].get<double>(),
                inv["AZ2_mm"].get<double>(), inv["AZ3_mm"].get<double>());
  const auto fwd = json_of(run("subreflector forward " + std::string(args) + " --json"));
  for (const char* k :
       {"x_mm", "y_mm", "z_mm", "theta_x_deg", "theta_y_deg", "iterations", "residual_mm", "converged"})
    EXPECT_TRUE(fwd.contains(k)) << k;
  EXPECT_TRUE(fwd["converged"].get<bool>());
  EXPECT_NEAR(fwd["x_mm"].get<double>(), 10.0, 1e-9);
  EXPECT_NEAR(fwd["y_mm"].get<double>(), -20.0, 1e-9);
  EXPECT_NEAR(fwd["z_mm"].get<double>(), 15.0, 1e-9);
  EXPECT_NEAR(fwd["theta_x_deg"].get<double>(), 1.5, 1e-10);
  EXPECT_NEAR(fwd["theta_y_deg"].get<double>(), -2.0, 1e-10);
  const auto lin = json_of(run("subreflector forward " + std::string(args) + " --json --model linear"));
  EXPECT_FALSE(lin.contains("iterations"));
}

TEST(Cli, PivotFocusMovesTheMirrorAboutTheFocus) {
  const auto j =
      json_of(run("subreflector inverse --x-mm 0 --y-mm 0 --z-mm 0 --theta-x-deg 4 --theta-y-deg 0 "
                  "--pivot focus --json"));
  // O moves to z = D(1 − cos 4°) = 0.757 mm and y = D sin 4° = 21.673 mm.
  EXPECT_NEAR(j["pose"]["z_mm"].get<double>(), 0.757, 0.0005);
  EXPECT_NEAR(j["pose"]["y_mm"].get<double>(), 21.673, 0.0005);
}

TEST(Cli, ExitCodes) {
  EXPECT_EQ(run("subreflector inverse --x-mm 1").code, 2);                         // missing flags
  EXPECT_EQ(run("subreflector inverse " + kPose + " --model quadratic").code, 2);  // bad value
  EXPECT_EQ(run("subreflector nonsense").code, 2);
  EXPECT_EQ(run("subreflector inverse --x-mm nan --y-mm 0 --z-mm 0 --theta-x-deg 0 --theta-y-deg 0").code, 2);
  const CliRun lim = run("subreflector inverse --x-mm 75 --y-mm 0 --z-mm 0 --theta-x-deg 0 --theta-y-deg 0");
  EXPECT_EQ(lim.code, 3);
  EXPECT_NE(lim.out.find("x = 75 mm is outside its virtual-axis limit [-70, 70] mm"), std::string::npos)
      << lim.out;
  EXPECT_EQ(run("subreflector forward --ax-mm 0 --ay-mm 0 --az1-mm 130 --az2-mm 0 --az3-mm 0").code, 3);
  const CliRun nc =
      run("subreflector forward --ax-mm 10 --ay-mm 20 --az1-mm 30 --az2-mm 5 --az3-mm 1 "
          "--max-iterations 1 --tolerance-mm 1e-12 --json");
  EXPECT_EQ(nc.code, 4) << nc.out;
  EXPECT_NE(nc.out.find("\"converged\": false"), std::string::npos) << nc.out;
  EXPECT_EQ(run("subreflector feed-table --theta-deg 6").code, 3);
  EXPECT_EQ(run("subreflector feed-table --csv --json").code, 2);
}

TEST(Cli, BadConfigurationFileGivesItsLine) {
  // A syntax error: the file ends inside the array opened on line 3.
  const std::string path = testing::TempDir() + "/bad.toml";
  std::ofstream(path) << "name = \"x\"\n[pivots]\nfocus_distance_mm = [\n";
  const CliRun r = run("subreflector errors --config " + path);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find(path + ":3: "), std::string::npos) << r.out;
  // A value no mechanism can have, on the line the preset gives it (found here in the preset's text).
  std::ifstream in(std::string(DISHMOTION_SOURCE_DIR) + "/presets/medicina-subreflector.toml");
  std::stringstream whole;
  whole << in.rdbuf();
  std::string text = whole.str();
  const std::string key = "focus_distance_mm = 310.7";
  const auto at = text.find(key);
  ASSERT_NE(at, std::string::npos);
  const long line = std::count(text.begin(), text.begin() + static_cast<long>(at), '\n') + 1;
  text.replace(at, key.size(), "focus_distance_mm = -310.7");
  const std::string neg = testing::TempDir() + "/negative-focus.toml";
  std::ofstream(neg) << text;
  const CliRun n = run("subreflector errors --config " + neg);
  EXPECT_EQ(n.code, 2);
  EXPECT_NE(n.out.find(fmt::format("{}:{}: 'pivots.focus_distance_mm' = -310.7: outside the physical range",
                                   neg, line)),
            std::string::npos)
      << n.out;
}

TEST(Cli, HexapodConfiguration) {
  const std::string cfg =
      " --config " + std::string(DISHMOTION_SOURCE_DIR) + "/presets/examples/hexapod.toml";
  const auto inv = json_of(run("subreflector inverse " + kPose + " --theta-z-deg 0.5 --json" + cfg));
  EXPECT_TRUE(inv.contains("L6_mm"));
  const auto fwd = json_of(run("subreflector forward --strokes-mm 1,2,3,4,5,6 --json" + cfg));
  EXPECT_TRUE(fwd.contains("theta_z_deg"));
  EXPECT_EQ(run("subreflector forward --ax-mm 1" + cfg).code, 2);
  EXPECT_EQ(run("subreflector inverse " + kPose + " --model linear" + cfg).code, 2);  // no linear model
}

TEST(Cli, FeedTableFormats) {
  const CliRun csv = run("subreflector feed-table --csv");
  EXPECT_EQ(csv.code, 0);
  EXPECT_EQ(std::count(csv.out.begin(), csv.out.end(), '\n'), 1 + 1 + 36);  // convention, header, rows
  EXPECT_NE(csv.out.find("phi_deg,theta_x_deg,theta_y_deg"), std::string::npos);
  const auto j = json_of(run("subreflector feed-table --json --step-deg 30"));
  EXPECT_EQ(j["rows"].size(), 12u);
  EXPECT_TRUE(j.contains("convention"));
  const CliRun text = run("subreflector feed-table");
  EXPECT_NE(text.out.find("Table 2"), std::string::npos);
  EXPECT_NE(text.out.find("Table 1"), std::string::npos);
}

TEST(Cli, ErrorsJsonNamesEachFigureWithTheReportsValue) {
  const auto j = json_of(run("subreflector errors --json"));
  bool found = false;
  for (const auto& f : j) {
    EXPECT_TRUE(f.contains("name") && f.contains("value") && f.contains("report"));
    if (f["name"] == "arc_y_mm") {
      found = true;
      EXPECT_NEAR(f["value"].get<double>(), 0.596, 0.0005);
      EXPECT_DOUBLE_EQ(f["report"].get<double>(), 0.6);
    }
  }
  EXPECT_TRUE(found);
}

TEST(Cli, SummaryAndHelp) {
  EXPECT_EQ(run("summary").code, 0);
  // The unit convention of the edges: every length flag ends in -mm and says [mm], every angle flag ends in
  // -deg and says [deg]; a help text that breaks it fails here.
  for (const char* cmd :
       {"subreflector inverse", "subreflector forward", "subreflector feed-table", "subreflector errors",
        "plan setup", "plan beam-switch", "plan track", "simulate", "xy inverse", "xy map", "summary"}) {
    const CliRun r = run(std::string(cmd) + " --help");
    EXPECT_EQ(r.code, 0) << cmd;
    // One entry per option: its line and CLI11's continuation lines (indented, without "--").
    std::vector<std::string> options;
    std::istringstream lines(r.out);
    for (std::string l; std::getline(lines, l);) {
      if (l.find("--") != std::string::npos)
        options.push_back(l);
      else if (!options.empty() && l.starts_with("   "))
        options.back() += l;
    }
    int flags_with_units = 0;
    for (const std::string& l : options) {
      const auto dash = l.find("--");
      const std::string flag = l.substr(dash, l.find_first_of(" ,=", dash) - dash);
      const std::string rest = l.substr(dash + flag.size());
      for (const auto& [suffix, unit] : {std::pair{"-mm", "[mm]"}, std::pair{"-deg", "[deg]"}})
        if (flag.size() > std::string(suffix).size() && flag.ends_with(suffix)) {
          ++flags_with_units;
          EXPECT_NE(rest.find(unit), std::string::npos)
              << cmd << ": " << flag << " does not say " << unit << ": " << l;
        }
    }
    if (std::string(cmd) == "subreflector inverse") {
      EXPECT_GE(flags_with_units, 5) << r.out;
    }
  }
}

TEST(CliXy, InverseJsonKeysAndTheZenith) {
  const auto j = json_of(run("xy inverse --az-deg 0 --el-deg 90 --json"));
  for (const char* k : {"alpha_deg", "beta_deg", "x_m", "y_m", "x_in", "y_in", "dalpha_daz_deg_per_deg",
                        "dalpha_del_deg_per_deg", "dbeta_daz_deg_per_deg", "dbeta_del_deg_per_deg",
                        "dx_daz_in_per_deg", "dx_del_in_per_deg", "dy_daz_in_per_deg", "dy_del_in_per_deg"})
    EXPECT_TRUE(j.contains(k)) << k;
  EXPECT_NEAR(j["x_in"].get<double>(), 40.181, 0.0005);
  EXPECT_NEAR(j["y_in"].get<double>(), 21.628, 0.0005);
  EXPECT_NEAR(j["x_m"].get<double>(), j["x_in"].get<double>() * 0.0254, 1e-15);
}

TEST(CliXy, ForwardRoundTrip) {
  const auto inv = json_of(run("xy inverse --az-deg 30 --el-deg 45 --json"));
  char args[256];
  std::snprintf(args, sizeof args, "xy forward --x-in %.17g --y-m %.17g --json", inv["x_in"].get<double>(),
                inv["y_m"].get<double>());
  const auto fwd = json_of(run(args));
  EXPECT_NEAR(fwd["az_deg"].get<double>(), 30.0, 1e-8);
  EXPECT_NEAR(fwd["el_deg"].get<double>(), 45.0, 1e-8);
  EXPECT_EQ(run("xy forward --x-in 40 --x-m 1 --y-in 20").code, 2);  // x given twice
}

TEST(CliXy, ExitCodes) {
  EXPECT_EQ(run("xy inverse --az-deg 90 --el-deg 0").code, 3);   // keyhole
  EXPECT_EQ(run("xy inverse --az-deg 180 --el-deg 5").code, 3);  // beyond the x triangle
  EXPECT_EQ(run("xy inverse --az-deg 10 --el-deg 95").code, 3);
  EXPECT_EQ(run("xy inverse --az-deg nan --el-deg 45").code, 2);
  EXPECT_EQ(run("xy forward --x-in 70 --y-in 20").code, 3);  // beyond the stroke
}

TEST(CliXy, MapCsvAndTrack) {
  const std::string csv = testing::TempDir() + "/map.csv";
  const CliRun m = run("xy map --step-deg 10 --csv " + csv);
  EXPECT_EQ(m.code, 0) << m.out;
  std::ifstream f(csv);
  const long lines = std::count(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>(), '\n');
  EXPECT_EQ(lines, 1 + 36 * 10);
  const auto t =
      json_of(run("xy track --ra-deg 83.633 --dec-deg 22.0145 --start 2026-12-14T06:00:00 "
                  "--duration-s 600 --step-s 60 --json --site hcro --dut1-s 0.1 --pressure-hpa 880 "
                  "--temperature-c 5 --humidity 0.3 --wavelength-m 0.03"));
  ASSERT_EQ(t.size(), 11u);
  for (const char* k :
       {"utc", "az_deg", "el_deg", "alpha_deg", "beta_deg", "x_m", "y_m", "xdot_m_s", "ydot_m_s", "flags"})
    EXPECT_TRUE(t[0].contains(k)) << k;
  EXPECT_EQ(t[1]["utc"], "2026-12-14T06:01:00.000Z");
  const std::string bad = testing::TempDir() + "/pass.txt";
  std::ofstream(bad) << "2026-12-13T20:00:00Z 100 10\n2026-12-13T20:00:01Z 101\n";
  const CliRun r = run("xy track --track-file " + bad);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find(bad + ":2:"), std::string::npos) << r.out;
  EXPECT_EQ(run("xy track --ra-deg 10 --start 2026-12-14T06:00:00").code, 2);  // incomplete
  EXPECT_EQ(run("xy track --ra-deg 10 --dec-deg 20 --start 2026-12-14T06:00:00 --duration-s 60 --step-s 10 "
                "--site atlantis")
                .code,
            2);
}

TEST(CliXy, Figures) {
  const std::string dir = testing::TempDir() + "/figs";
  const CliRun r = run("xy figures --out " + dir);
  ASSERT_EQ(r.code, 0) << r.out;
  for (const char* f :
       {"fig2_actuator_lengths.png", "fig3_sky_angle_per_length.png", "fig4_actuator_speed_per_sky_rate.png",
        "reachable_sky.png", "sky_map.csv", "axis_rates.csv"}) {
    std::ifstream in(dir + "/" + f, std::ios::binary);
    EXPECT_TRUE(in.good()) << f;
    in.seekg(0, std::ios::end);
    EXPECT_GT(in.tellg(), 1000) << f;
  }
}

TEST(CliDrives, ReportJson) {
  const auto j = json_of(run("drives report --json"));
  ASSERT_EQ(j.size(), 7u);
  for (const auto& a : j) {
    ASSERT_EQ(a["checks"].size(), 10u);
    for (const auto& c : a["checks"])
      for (const char* k : {"name", "value", "limit", "unit", "margin", "pass"})
        EXPECT_TRUE(c.contains(k)) << k;
  }
  EXPECT_EQ(j[0]["checks"][6]["name"], "rms_torque");
  const auto sweep = json_of(run("drives report --json --ambient-c -10:40:10"));
  EXPECT_EQ(sweep.size(), 7u * 6u);
  const CliRun md = run("drives report --markdown --ambient-c 0");
  EXPECT_EQ(md.code, 0);
  EXPECT_NE(md.out.find("| check | value | limit |"), std::string::npos);
  EXPECT_EQ(run("drives report --ambient-c warm").code, 2);
  EXPECT_EQ(run("drives report --json --markdown").code, 2);
}

TEST(CliDrives, FitSelectPlot) {
  const std::string csv = testing::TempDir() + "/friction.csv";
  {
    std::ofstream f(csv);
    f << "speed_rpm,current_a\n";
    for (int n = 200; n <= 3600; n += 200) {
      const double w = n * 2 * 3.141592653589793 / 60, t = 0.05 + 7e-4 * w + 1.8e-6 * w * w;
      f << n << ',' << t / 0.35 << '\n';
    }
  }
  const auto fit =
      json_of(run("drives fit-friction --csv " + csv + " --torque-constant-nm-per-a 0.35 --json"));
  EXPECT_NEAR(fit["c0_nm"].get<double>(), 0.05, 1e-5);  // the CSV holds 6 significant figures
  EXPECT_NEAR(fit["c1_nm_per_krpm"].get<double>(), 7e-4 * 104.71975511965977, 1e-5);
  const auto sel = json_of(run("drives select --actuator Z1 --json"));
  ASSERT_EQ(sel.size(), 1u);
  EXPECT_GT(sel[0]["passing"].size(), 0u);
  EXPECT_TRUE(sel[0]["failing"][0].contains("failed_check"));
  const CliRun unknown =
      run("drives select --actuator Q9");  // no such actuator: an error naming the known ones
  EXPECT_EQ(unknown.code, 2);
  EXPECT_NE(unknown.out.find("no actuator 'Q9'"), std::string::npos) << unknown.out;
  EXPECT_NE(unknown.out.find("Z1"), std::string::npos) << unknown.out;
  const std::string dir = testing::TempDir() + "/drive-plot";
  const CliRun p = run("drives plot --actuator Y --out " + dir);
  ASSERT_EQ(p.code, 0) << p.out;
  std::ifstream png(dir + "/drive_Y.png", std::ios::binary);
  EXPECT_TRUE(png.good());
  EXPECT_EQ(run("drives plot --actuator Q9 --out " + dir).code, 2);
}

TEST(CliPlan, SetupAndFocusChangeJson) {
  const auto s = json_of(run("plan setup --receiver KQW --el-deg 45 --json"));
  EXPECT_EQ(s["state"], "setup");
  for (const char* k : {"AX_mm", "AY_mm", "AZ1_mm", "AZ2_mm", "AZ3_mm", "YP_mm", "ZP_mm"})
    EXPECT_TRUE(s["targets"].contains(k)) << k;
  EXPECT_GT(s["total_time_s"].get<double>(), 0.0);
  const auto f = json_of(run("plan focus-change --to primary --json"));
  EXPECT_EQ(f["state"], "transfer to primary");
  EXPECT_DOUBLE_EQ(f["targets"]["YP_mm"].get<double>(), -331.09);
  ASSERT_EQ(f["steps"].size(), 2u);
  EXPECT_EQ(f["steps"][1]["moves"][0]["axis"], "ZP");
  EXPECT_FALSE(f["steps"][0]["why"].get<std::string>().empty());
  const auto back = json_of(run("plan focus-change --to secondary --receiver CCC --el-deg 30 --json"));
  EXPECT_EQ(back["steps"][0]["moves"][0]["axis"], "ZP");
  // Outside the limits: exit 3 with the value and the limit; unknown receiver: exit 2.
  const CliRun bad = run("plan setup --receiver KQW --el-deg 95");
  EXPECT_EQ(bad.code, 3);
  EXPECT_NE(bad.out.find("95"), std::string::npos) << bad.out;
  EXPECT_NE(bad.out.find("90"), std::string::npos) << bad.out;
  EXPECT_EQ(run("plan setup --receiver XYZ --el-deg 45").code, 2);
  EXPECT_EQ(run("plan focus-change --to tertiary").code, 2);
}

TEST(CliPlan, BeamSwitchAndTrack) {
  const auto b = json_of(run("plan beam-switch --throw-deg 0.1 --dwell-s 5 --cycles 3 --json"));
  // By hand from the plan's own move time and the preset's 0.2 s settle: three cycles of two moves.
  EXPECT_NEAR(b["total_time_s"].get<double>(), 3 * 2 * (b["move_time_s"].get<double>() + 0.2 + 5.0), 1e-9);
  EXPECT_NEAR(b["on_source_fraction"].get<double>(),
              10.0 / (2 * (b["move_time_s"].get<double>() + 0.2 + 5.0)), 1e-12);
  EXPECT_EQ(b["z_checks"].size(), 3u);
  EXPECT_EQ(b["z_checks"][0]["checks"].size(), 10u);
  EXPECT_TRUE(b["sustainable"].get<bool>());
  EXPECT_TRUE(b["fastest_cycle_s"].is_null());
  EXPECT_EQ(run("plan beam-switch --throw-deg 6 --dwell-s 1").code, 3);
  EXPECT_EQ(run("plan beam-switch --throw-deg 0.1 --dwell-s -1").code, 2);
  const auto t =
      json_of(run("plan track --receiver KQW --el-from-deg 10 --el-to-deg 80 --rate-deg-s 1 --json"));
  EXPECT_EQ(t["samples"].size(), 71u);
  EXPECT_TRUE(t["samples"][0].contains("AZ1_speed_mm_s"));
  EXPECT_TRUE(t["within_tolerance"].get<bool>());
  const std::string csv = testing::TempDir() + "/track-test.csv";
  ASSERT_EQ(run("plan track --el-from-deg 10 --el-to-deg 20 --rate-deg-s 0.5 --csv " + csv).code, 0);
  std::ifstream f(csv);
  std::string header;
  std::getline(f, header);
  EXPECT_EQ(header.rfind("time_s,el_deg,AX_mm", 0), 0u) << header;
}

TEST(CliSimulate, WritesTheCsvAndTheFigure) {
  const std::string dir = testing::TempDir() + "/simulate-test";
  const CliRun r = run("simulate --axis AZ1 --from-mm 0 --to-mm 40 --out " + dir);
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("stops before the final limit"), std::string::npos) << r.out;
  for (const char* file : {"simulation.csv", "prelimit-stop.csv", "simulation.gp", "simulation_AZ1.png"}) {
    std::ifstream f(dir + "/" + file);
    EXPECT_TRUE(f.good()) << file;
  }
  std::ifstream csv(dir + "/simulation.csv");
  std::string header;
  std::getline(csv, header);
  EXPECT_EQ(header,
            "time_s,position_mm,speed_mm_s,acceleration_mm_s2,motor_speed_rpm,torque_nm,current_a,winding_c");
  const CliRun out = run("simulate --axis AZ1 --from-mm 0 --to-mm 130 --out " + dir);
  EXPECT_EQ(out.code, 3);
  EXPECT_NE(out.out.find("125"), std::string::npos) << out.out;
  EXPECT_EQ(run("simulate --axis AW --from-mm 0 --to-mm 1 --out " + dir).code, 2);
}

// The bad-input audit (issue "One-way layers…"): each input once hung, filled the memory, or was taken with
// exit 0. Each must now end at once (the run is bounded by `timeout`) with its exit code and a message that
// names the value and the limit.
TEST(CliBadInput, EveryAuditCaseIsRefusedAtOnceWithItsLimit) {
  const std::string out = testing::TempDir() + "/audit-sim";
  struct Case {
    std::string args;
    int code;
    std::string says;
  };
  const std::vector<Case> cases = {
      {"xy map --step-deg 0.001", 2,
       "sky grid directions: 3.24004e+10 (azimuths times elevations) must lie in [1, 10000000]"},
      {"xy map --step-deg 0.01", 2, "sky grid directions"},
      {"xy map --step-deg 400", 2,
       "sky grid azimuths: 0.9 (360° over the azimuth step) must lie in [1, 360000]"},
      {"plan track --el-from-deg 10 --el-to-deg 80 --rate-deg-s 0.5 --step-s 1e-9", 2,
       "track plan samples: 1.4e+11"},
      {"plan track --el-from-deg 10 --el-to-deg 80 --rate-deg-s 1e-9", 2, "track plan samples: 7e+10"},
      {"plan track --el-from-deg 10 --el-to-deg 1e308 --rate-deg-s 0.5", 3,
       "el_to = 1e+308 deg is outside its range [0, 90] deg"},
      {"subreflector feed-table --step-deg 1e-6", 2,
       "feed table rows: 3.6e+08 (360° over the step) must lie in [1, 36000]"},
      {"subreflector feed-table --step-deg 1e-9", 2, "feed table rows: 3.6e+11"},
      {"plan beam-switch --throw-deg 0.1 --dwell-s 5 --ambient-c nan", 2,
       "ambient = nan °C: must lie in [-100, 150] °C"},
      {"drives report --ambient-c -300", 2, "ambient = -300 °C: must lie in [-100, 150] °C"},
      {"subreflector forward --strokes-mm 1 1 1 1 1 --tolerance-mm inf", 2,
       "solver tolerance = inf mm: must lie in (0, 1] mm"},
      {"drives select --actuator nonexistent", 2, "no actuator 'nonexistent'"},
      {"simulate --axis AX --from-mm 0 --to-mm 10 --el-deg 200 --out " + out, 3,
       "elevation = 200 deg is outside its range [0, 90] deg"},
      {"xy track --ra-deg 10 --dec-deg 20 --start 2026-01-01T05:00:61 --duration-s 10 --step-s 1", 2,
       "'2026-01-01T05:00:61': not a valid UTC date and time (second 60 or more on a day without a leap "
       "second)"},
      {"xy track --ra-deg 10 --dec-deg 20 --start 2026-02-30T05:00:00 --duration-s 10 --step-s 1", 2,
       "day outside its month"},
  };
  for (const Case& c : cases) {
    const CliRun r =
        run("--version > /dev/null; timeout 30 " + std::string(DISHMOTION_CLI) + " " + c.args);  // bounded
    EXPECT_EQ(r.code, c.code) << c.args << "\n" << r.out;
    EXPECT_NE(r.out.find(c.says), std::string::npos) << c.args << "\n" << r.out;
    EXPECT_EQ(r.out.find("dishmotion: error:"), r.out.rfind("dishmotion: error:")) << c.args;  // one message
  }
  // The report prints nothing before refusing a temperature (no half table).
  EXPECT_EQ(run("drives report --ambient-c -300").out.find("ambient -300"), std::string::npos);
  // A subnormal move is a move: finite times, no "inf" anywhere.
  const CliRun tiny = run("simulate --axis AX --from-mm 0 --to-mm 1e-320 --out " + out);
  EXPECT_EQ(tiny.code, 0) << tiny.out;
  EXPECT_EQ(tiny.out.find("inf"), std::string::npos) << tiny.out;
  EXPECT_EQ(tiny.out.find("nan"), std::string::npos) << tiny.out;
}

TEST(CliReceivers, ListAndImportAgreeWithTheKinematics) {
  const auto list = json_of(run("receivers list --json"));
  ASSERT_EQ(list.size(), 7u);
  EXPECT_EQ(list[0]["code"], "KQW");
  EXPECT_EQ(list[5]["focus"], "primary");
  // The Cassegrain feeds in the laser-tracker format, imported back.
  const std::string file = testing::TempDir() + "/feeds.txt";
  const CliRun exported = run("receivers list --laser-tracker");
  ASSERT_EQ(exported.code, 0);
  std::ofstream(file) << exported.out;
  const auto imp = json_of(run("receivers import " + file + " --el-deg 30 --json"));
  ASSERT_EQ(imp["receivers"].size(), 5u);
  for (std::size_t i = 0; i < 5; ++i) {
    const auto& r = imp["receivers"][i];
    EXPECT_EQ(r["code"], list[i]["feed_position"]);
    // The same polynomials as the preset's, to the 17 digits the format writes.
    for (const char* ax : {"AX_mm", "AY_mm", "AZ1_mm", "AZ2_mm", "AZ3_mm"})
      for (int k = 0; k < 5; ++k)
        EXPECT_NEAR(r["polynomials_per_deg_n"][ax][k].get<double>(),
                    list[i]["polynomials_mm_per_deg_n"][ax][k].get<double>(),
                    1e-12 * (1 + std::abs(list[i]["polynomials_mm_per_deg_n"][ax][k].get<double>())));
    // The pose it gives at 30° is what `subreflector forward` gives for the readings at 30° (two paths).
    std::string args;
    for (const char* ax : {"AX", "AY", "AZ1", "AZ2", "AZ3"}) {
      double v = 0, e = 1;
      for (int k = 0; k < 5; ++k, e *= 30.0)
        v += e * r["polynomials_per_deg_n"][std::string(ax) + "_mm"][k].get<double>();
      std::string flag = std::string(" --") + ax + "-mm ";
      for (auto& ch : flag) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
      args += flag + fmt::format("{:.12f}", v);
    }
    const auto fwd = json_of(run("subreflector forward" + args + " --json"));
    for (const char* k : {"x_mm", "y_mm", "z_mm"})
      EXPECT_NEAR(r["pose_at_el"][k].get<double>(), fwd[k].get<double>(), 1e-6)
          << r["code"] << " " << k;  // the fit: 3 nm
    for (const char* k : {"theta_x_deg", "theta_y_deg"})
      EXPECT_NEAR(r["pose_at_el"][k].get<double>(), fwd[k].get<double>(), 1e-6) << r["code"] << " " << k;
  }
  const auto& pivot = imp["pivot"];
  ASSERT_TRUE(pivot.is_object());
  EXPECT_EQ(pivot["focus_distance_mm"].get<double>(), 310.7);
  // Per axis and jointly: the joint fit lies between the two per-axis ones (it is their weighted mean).
  const double dx = pivot["theta_x"]["distance_mm"], dy = pivot["theta_y"]["distance_mm"],
               dj = pivot["joint"]["distance_mm"];
  EXPECT_LE(std::min(dx, dy) - 1e-9, dj);
  EXPECT_GE(std::max(dx, dy) + 1e-9, dj);
  EXPECT_EQ(pivot["per_axis_agree"].get<bool>(),
            std::abs(dx - dy) <= 3 * std::hypot(pivot["theta_x"]["uncertainty_mm"].get<double>(),
                                                pivot["theta_y"]["uncertainty_mm"].get<double>()));
  // The text names the meaning of a difference; a bad file names its line; one feed has no pivot.
  const CliRun text = run("receivers import " + file);
  EXPECT_NE(text.out.find("from θx alone"), std::string::npos) << text.out;
  const std::string bad = testing::TempDir() + "/bad-feeds.txt";
  std::ofstream(bad) << "P0\nX = 1\nY = 1\nQ = 1\n";
  const CliRun b = run("receivers import " + bad);
  EXPECT_EQ(b.code, 2);
  EXPECT_NE(b.out.find(bad + ":4: 'Q' is not an axis"), std::string::npos) << b.out;
  const std::string one = testing::TempDir() + "/one-feed.txt";
  std::ofstream(one) << "P0\nX = 1\nY = 1\nZ1 = 1\nZ2 = 1\nZ3 = 1\n";
  const CliRun o = run("receivers import " + one + " --json");
  EXPECT_EQ(o.code, 0) << o.out;
  EXPECT_TRUE(nlohmann::json::parse(o.out)["pivot"].is_null());
}
