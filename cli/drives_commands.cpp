// `dishmotion drives ...`: thin fronts on dishmotion::drives. °C, mm, rpm at this edge; SI below.

#include <fmt/format.h>

#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "commands.hpp"
#include "dishmotion/config/drives_config.hpp"
#include "dishmotion/core/units.hpp"
#include "dishmotion/drives/profile.hpp"
#include "dishmotion/drives/selection.hpp"
#include "dishmotion/drives/thermal.hpp"
#include "dishmotion/presets.hpp"
#include "output.hpp"

namespace dishmotion::cli {
namespace {

using nlohmann::ordered_json;
using units::celsius_to_kelvin;
using units::kelvin_to_celsius;

// "20" or "-10:40:10" [°C] → temperatures [K].
std::vector<double> ambients(const std::string& spec) {
  auto num = [&](const std::string& s) {
    std::size_t used = 0;
    double v = 0;
    try {
      v = std::stod(s, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != s.size() || !std::isfinite(v))
      throw InputError(fmt::format("--ambient-c '{}': a temperature or FROM:TO:STEP in °C", spec));
    return v;
  };
  // Every temperature is checked before anything is printed.
  auto checked = [](std::vector<double> t) {
    for (double k : t) drives::check_ambient(k);
    return t;
  };
  const auto c1 = spec.find(':');
  if (c1 == std::string::npos) return checked({celsius_to_kelvin(num(spec))});
  const auto c2 = spec.find(':', c1 + 1);
  if (c2 == std::string::npos) throw InputError(fmt::format("--ambient-c '{}': FROM:TO:STEP", spec));
  const double from = num(spec.substr(0, c1)), to = num(spec.substr(c1 + 1, c2 - c1 - 1)),
               step = num(spec.substr(c2 + 1));
  if (!(step > 0) || to < from || (to - from) / step > 1000)
    throw InputError(
        fmt::format("--ambient-c '{}': needs FROM <= TO and a positive STEP (at most 1000 values)", spec));
  std::vector<double> out;
  for (double t = from; t <= to + 1e-9; t += step) out.push_back(celsius_to_kelvin(t));
  return checked(out);
}

// Values shown in the units people read them in: N·m, A, mm, V, °C, rpm.
double shown(const drives::Check& c) {
  if (c.unit == "m") return units::m_to_mm(c.value);
  if (c.unit == "K") return kelvin_to_celsius(c.value);
  if (c.unit == "rad/s") return units::rad_s_to_rpm(c.value);
  return c.value;
}
double shown_limit(const drives::Check& c) {
  drives::Check d = c;
  d.value = c.limit;
  return shown(d);
}
std::string_view shown_unit(const drives::Check& c) {
  if (c.unit == "m") return "mm";
  if (c.unit == "K") return "°C";
  if (c.unit == "rad/s") return "rpm";
  return c.unit;
}

ordered_json report_json(const drives::ActuatorReport& r) {
  ordered_json j;
  j["actuator"] = r.actuator;
  j["motor"] = r.motor;
  j["duty"] = std::string(drives::duty_name(r.duty));
  j["ambient_c"] = kelvin_to_celsius(r.ambient);
  j["pass"] = r.pass;
  j["first_failure"] = std::string(r.first_failure);
  ordered_json checks = ordered_json::array();
  for (const auto& c : r.checks) {
    ordered_json e;
    e["name"] = std::string(c.name);
    e["value"] = c.value;
    e["limit"] = c.limit;
    e["unit"] = std::string(c.unit);
    e["margin"] = std::isfinite(c.margin) ? ordered_json(c.margin) : ordered_json(nullptr);
    e["pass"] = c.pass;
    checks.push_back(e);
  }
  j["checks"] = checks;
  j["rms_torque_nm"] = r.rms_torque;
  j["max_temperature_c"] = kelvin_to_celsius(r.max_temperature);
  j["overload_time_s"] =
      std::isfinite(r.overload_time) ? ordered_json(r.overload_time) : ordered_json(nullptr);
  j["supply_voltage_v"] = r.supply_voltage;
  j["move_time_s"] = r.move_time;
  j["linear_resolution_um"] = r.linear_resolution * 1e6;
  return j;
}

int run_report(const std::string& config, const std::string& ambient, bool json, bool markdown) {
  const drives::DriveSet set = presets::drives_or_preset(config);
  const std::vector<double> temps = ambients(ambient);
  ordered_json all = ordered_json::array();
  bool all_pass = true;
  if (!json) fmt::print("{}{}\n", markdown ? "# " : "", set.name);
  for (double t : temps) {
    if (!json) fmt::print("\n{}ambient {:g} °C\n", markdown ? "## " : "", kelvin_to_celsius(t));
    for (const auto& da : set.actuators) {
      const drives::ActuatorReport r = drives::verify(da.actuator, da.cycle, t);
      all_pass = all_pass && r.pass;
      if (json) {
        all.push_back(report_json(r));
        continue;
      }
      if (markdown) {
        fmt::print(
            "\n### {} ({}, {}): {}\n\n| check | value | limit | unit | margin | "
            "|\n|---|---:|---:|---|---:|---|\n",
            r.actuator, r.motor, drives::duty_name(r.duty),
            r.pass ? "passes" : "FAILS: " + std::string(r.first_failure));
        for (const auto& c : r.checks)
          fmt::print("| {} | {:.4g} | {:.4g} | {} | {:+.0f} % | {} |\n", c.name, shown(c), shown_limit(c),
                     shown_unit(c), 100 * c.margin, c.pass ? "ok" : "**fail**");
      } else {
        fmt::print("{:<4} {:<12} {}  {}\n", r.actuator, r.motor, drives::duty_name(r.duty),
                   r.pass ? "passes" : "FAILS (" + std::string(r.first_failure) + ")");
        for (const auto& c : r.checks)
          fmt::print("     {:<24} {:>10.4g} {:<4} limit {:>10.4g}  margin {:>+6.0f} %  {}\n", c.name,
                     shown(c), shown_unit(c), shown_limit(c), 100 * c.margin, c.pass ? "ok" : "FAIL");
        fmt::print(
            "     supply voltage {:.1f} V of {:.0f} V; move {:.2f} s; overload time at this rms {}; "
            "resolution {:.3f} µm/count\n",
            r.supply_voltage, r.bus_voltage, r.move_time,
            std::isfinite(r.overload_time) ? fmt::format("{:.0f} s", r.overload_time)
                                           : std::string("unlimited"),
            r.linear_resolution * 1e6);
      }
    }
  }
  if (json) fmt::print("{}\n", all.dump(2));
  return kOk;  // a failing check is a result, reported above, not an error
}

int run_fit(const std::string& csv, double oil_c, const std::string& config, const std::string& actuator,
            std::optional<double> kt, bool json) {
  const auto samples = drives::read_friction_csv_file(csv);
  const drives::DriveSet set = presets::drives_or_preset(config);
  const drives::DriveActuator& da = set.find(actuator);
  const double k_t = kt ? *kt : da.actuator.motor.torque_constant;
  const drives::FrictionFit fit = drives::fit_friction(samples, k_t, celsius_to_kelvin(oil_c));
  constexpr double krpm = units::rpm_to_rad_s(1000.0);
  auto at = [&](double c) {
    return drives::at_temperature(fit.friction, da.actuator.friction_model, celsius_to_kelvin(c));
  };
  if (json) {
    ordered_json j;
    j["c0_nm"] = fit.friction.c0;
    j["c1_nm_per_krpm"] = fit.friction.c1 * krpm;
    j["c2_nm_per_krpm2"] = fit.friction.c2 * krpm * krpm;
    j["oil_temperature_c"] = oil_c;
    j["torque_constant_nm_per_a"] = k_t;
    j["samples"] = fit.samples;
    j["rms_residual_nm"] = fit.rms_residual;
    j["max_residual_nm"] = fit.max_residual;
    j["r_squared"] = fit.r_squared;
    j["condition"] = fit.condition;
    fmt::print("{}\n", j.dump(2));
    return kOk;
  }
  fmt::print("friction fit of {} samples (K_t = {} N·m/A), oil at {} °C:\n", fit.samples, k_t, oil_c);
  fmt::print("  T_v = {:.5g} N·m + {:.5g} N·m/krpm · n + {:.5g} N·m/krpm² · n²\n", fit.friction.c0,
             fit.friction.c1 * krpm, fit.friction.c2 * krpm * krpm);
  fmt::print("  rms residual {:.3g} N·m, max {:.3g} N·m, R² {:.6f}, condition {:.3g}\n", fit.rms_residual,
             fit.max_residual, fit.r_squared, fit.condition);
  fmt::print("  with {}'s viscosity law (exponent {}), at 3000 rpm:", actuator,
             da.actuator.friction_model.viscosity_exponent);
  for (double c : {40.0, 20.0, 0.0, -10.0})
    fmt::print("  {:g} °C {:.3g} N·m", c, at(c).torque(units::rpm_to_rad_s(3000)));
  fmt::print("\n");
  return kOk;
}

int run_select(const std::string& catalog_path, const std::string& config, const std::string& only,
               const std::string& ambient, bool json) {
  const auto catalog = presets::motor_catalog_or_preset(catalog_path);
  const drives::DriveSet set = presets::drives_or_preset(config);
  if (!only.empty()) (void)set.find(only);  // an unknown name is an error naming the known ones, not []
  const auto temps = ambients(ambient);
  ordered_json all = ordered_json::array();
  for (const auto& da : set.actuators) {
    if (!only.empty() && da.actuator.name != only) continue;
    for (double t : temps) {
      const drives::Selection s = drives::select_motors(da.actuator, da.cycle, t, catalog);
      if (json) {
        ordered_json j;
        j["actuator"] = da.actuator.name;
        j["ambient_c"] = kelvin_to_celsius(t);
        ordered_json pass = ordered_json::array(), fail = ordered_json::array();
        for (const auto& c : s.passing)
          pass.push_back({{"motor", catalog[static_cast<std::size_t>(c.index)].name},
                          {"continuous_torque_nm", c.continuous_torque},
                          {"rms_margin", c.rms_margin},
                          {"max_temperature_c", kelvin_to_celsius(c.temperature)}});
        for (const auto& r : s.failing)
          fail.push_back(
              {{"motor", catalog[static_cast<std::size_t>(r.index)].name},
               {"failed_check", std::string(r.failed_check)},
               {"margin", std::isfinite(r.margin) ? ordered_json(r.margin) : ordered_json(nullptr)}});
        j["passing"] = pass;
        j["failing"] = fail;
        all.push_back(j);
        continue;
      }
      fmt::print("{} ({}) at {:g} °C: {} of {} motors pass", da.actuator.name,
                 drives::duty_name(da.cycle.duty), kelvin_to_celsius(t), s.passing.size(), catalog.size());
      if (!s.passing.empty()) {
        const auto& best = s.passing.front();
        fmt::print("; smallest: {} ({} N·m continuous, reaches {:.0f} °C)",
                   catalog[static_cast<std::size_t>(best.index)].name, best.continuous_torque,
                   kelvin_to_celsius(best.temperature));
      }
      fmt::print("\n");
      for (const auto& c : s.passing)
        fmt::print("    pass  {:<14} rms margin {:+.0f} %\n", catalog[static_cast<std::size_t>(c.index)].name,
                   100 * c.rms_margin);
      for (const auto& r : s.failing)
        fmt::print("    fail  {:<14} {} ({:+.0f} %)\n", catalog[static_cast<std::size_t>(r.index)].name,
                   r.failed_check, 100 * r.margin);
    }
  }
  if (json) fmt::print("{}\n", all.dump(2));
  return kOk;
}

int run_plot(const std::string& config, const std::string& actuator, const std::string& ambient,
             const std::string& dir) {
  const drives::DriveSet set = presets::drives_or_preset(config);
  const drives::DriveActuator& da = set.find(actuator);
  const double t = ambients(ambient).front();
  const drives::CycleProfile p =
      drives::cycle_profile(da.actuator, da.cycle, t, 0.005, 4 * da.actuator.motor.thermal_time_constant);
  namespace fs = std::filesystem;
  fs::create_directories(dir);
  {
    std::ofstream f(fs::path(dir) / "cycle.csv");
    f << "time_s,position_mm,motor_speed_rpm,torque_nm,current_a\n";
    for (const auto& s : p.cycle)
      f << s.time << ',' << units::m_to_mm(s.position) << ',' << units::rad_s_to_rpm(s.motor_speed) << ','
        << s.torque << ',' << s.current << '\n';
  }
  {
    std::ofstream f(fs::path(dir) / "temperature.csv");
    f << "time_min,winding_temperature_c\n";
    for (const auto& s : p.thermal)
      f << units::s_to_min(s.time) << ',' << kelvin_to_celsius(s.temperature) << '\n';
  }
  const auto& m = da.actuator.motor;
  const std::string script =
      fmt::format(R"(# Generated by dishmotion drives plot; data in cycle.csv and temperature.csv.
set datafile separator ','
set terminal pngcairo size 1300,900 font 'DejaVu Sans,11'
set output 'drive_{0}.png'
set multiplot layout 2,2 title "{0} ({1}, {2}) at {3:g} °C ambient: one cycle, and the winding temperature from cold"
set grid
set xlabel 'time [s]'
set title 'motor speed'
set ylabel 'speed [rpm]'
plot 'cycle.csv' every ::1 using 1:3 with lines lw 2 notitle
set title 'motor torque (dashed: continuous and peak)'
set ylabel 'torque [N·m]'
plot 'cycle.csv' every ::1 using 1:4 with lines lw 2 notitle, {4} with lines dt 2 lc rgb 'gray' notitle, {5} with lines dt 2 lc rgb 'red' notitle, -{4} with lines dt 2 lc rgb 'gray' notitle
set title 'motor current'
set ylabel 'current [A]'
plot 'cycle.csv' every ::1 using 1:5 with lines lw 2 notitle
set title 'winding temperature (dashed: limit)'
set xlabel 'time [min]'
set ylabel 'temperature [°C]'
plot 'temperature.csv' every ::1 using 1:2 with lines lw 2 notitle, {6} with lines dt 2 lc rgb 'red' notitle
unset multiplot
)",
                  actuator, m.name, drives::duty_name(da.cycle.duty), kelvin_to_celsius(t),
                  m.continuous_torque, m.peak_torque, kelvin_to_celsius(m.max_winding_temperature));
  run_gnuplot(dir, "drive.gp", script);
  fmt::print("wrote {}/drive_{}.png with its data cycle.csv, temperature.csv and the script drive.gp\n", dir,
             actuator);
  return kOk;
}

}  // namespace

int drives_summary() {
  const drives::DriveSet set = presets::medicina_drives();
  fmt::print("{}: the ten checks at 20 °C and on a winter day (-10 °C)\n", set.name);
  for (const auto& da : set.actuators) {
    const drives::ActuatorReport warm = drives::verify(da.actuator, da.cycle, celsius_to_kelvin(20));
    const drives::ActuatorReport cold = drives::verify(da.actuator, da.cycle, celsius_to_kelvin(-10));
    fmt::print("  {:<3} {}  20 °C: {:<32} -10 °C: {}\n", da.actuator.name, drives::duty_name(da.cycle.duty),
               warm.pass ? "passes" : "fails (" + std::string(warm.first_failure) + ")",
               cold.pass ? "passes" : "fails (" + std::string(cold.first_failure) + ")");
  }
  return kOk;
}

void add_drives_commands(CLI::App& app, Action& action) {
  CLI::App* sub =
      app.add_subcommand("drives", "Drive sizing and verification: the report's ten checks per actuator");
  sub->require_subcommand(1);
  {
    auto config = std::make_shared<std::string>(), ambient = std::make_shared<std::string>("20");
    auto json = std::make_shared<bool>(false), md = std::make_shared<bool>(false);
    CLI::App* c =
        sub->add_subcommand("report", "The ten checks for every actuator (illustrative Medicina preset)");
    c->add_option("--config", *config, "drives configuration (TOML; default: the built-in Medicina preset)")
        ->check(CLI::ExistingFile);
    c->add_option("--ambient-c", *ambient, "ambient (and oil) temperature [°C], or FROM:TO:STEP")
        ->capture_default_str();
    auto* j = c->add_flag("--json", *json,
                          "print JSON: per actuator, checks with name, value, limit, unit, margin, pass");
    auto* m = c->add_flag("--markdown", *md, "print Markdown tables");
    j->excludes(m);
    c->callback([=, &action] { action = [=] { return run_report(*config, *ambient, *json, *md); }; });
  }
  {
    auto csv = std::make_shared<std::string>(), config = std::make_shared<std::string>();
    auto actuator = std::make_shared<std::string>("Z1");
    auto oil = std::make_shared<double>(20.0);
    auto kt = std::make_shared<std::optional<double>>();
    auto json = std::make_shared<bool>(false);
    CLI::App* c =
        sub->add_subcommand("fit-friction", "Fit T_v = c0 + c1·n + c2·n² to measured (speed, current) rows");
    c->add_option("--csv", *csv, "rows 'speed_rpm,current_a' (header and # comments allowed)")
        ->required()
        ->check(CLI::ExistingFile);
    c->add_option("--oil-temperature-c", *oil, "oil temperature of the measurement [°C]")
        ->capture_default_str();
    c->add_option("--actuator", *actuator, "actuator whose K_t and viscosity law apply")
        ->capture_default_str();
    c->add_option("--torque-constant-nm-per-a", *kt, "K_t [N·m/A] (default: the actuator's motor)");
    c->add_option("--config", *config, "drives configuration (default: the built-in preset)")
        ->check(CLI::ExistingFile);
    c->add_flag("--json", *json, "print JSON");
    c->callback(
        [=, &action] { action = [=] { return run_fit(*csv, *oil, *config, *actuator, *kt, *json); }; });
  }
  {
    auto catalog = std::make_shared<std::string>(), config = std::make_shared<std::string>();
    auto actuator = std::make_shared<std::string>(), ambient = std::make_shared<std::string>("20");
    auto json = std::make_shared<bool>(false);
    CLI::App* c = sub->add_subcommand("select", "Run the checks over every motor of a catalogue");
    c->add_option("--catalog", *catalog,
                  "motor catalogue (TOML; default: the built-in example of fictitious motors)")
        ->check(CLI::ExistingFile);
    c->add_option("--actuator", *actuator, "only this actuator (default: all)");
    c->add_option("--ambient-c", *ambient, "ambient temperature [°C], or FROM:TO:STEP")
        ->capture_default_str();
    c->add_option("--config", *config, "drives configuration (default: the built-in preset)")
        ->check(CLI::ExistingFile);
    c->add_flag("--json", *json,
                "print JSON: passing motors ranked, failing ones with the check that failed");
    c->callback(
        [=, &action] { action = [=] { return run_select(*catalog, *config, *actuator, *ambient, *json); }; });
  }
  {
    auto config = std::make_shared<std::string>(), actuator = std::make_shared<std::string>();
    auto out = std::make_shared<std::string>(), ambient = std::make_shared<std::string>("20");
    CLI::App* c =
        sub->add_subcommand("plot", "Torque, speed, current and temperature over the cycle (gnuplot)");
    c->add_option("--actuator", *actuator, "actuator")->required();
    c->add_option("--out", *out, "folder for the PNG, its CSV data and the gnuplot script")->required();
    c->add_option("--ambient-c", *ambient, "ambient temperature [°C]")->capture_default_str();
    c->add_option("--config", *config, "drives configuration (default: the built-in preset)")
        ->check(CLI::ExistingFile);
    c->callback([=, &action] { action = [=] { return run_plot(*config, *actuator, *ambient, *out); }; });
  }
}

}  // namespace dishmotion::cli
