// `dishmotion plan ...` and `dishmotion simulate`: thin fronts on dishmotion::operations and the drive
// simulation. mm, deg, °C at this edge; SI below.

#include <fmt/format.h>

#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "commands.hpp"
#include "dishmotion/config/positioner_config.hpp"
#include "dishmotion/core/units.hpp"
#include "dishmotion/drives/simulation.hpp"
#include "dishmotion/operations/plans.hpp"
#include "dishmotion/presets.hpp"
#include "output.hpp"

namespace dishmotion::cli {
namespace {

using nlohmann::ordered_json;
using units::deg_to_rad;
using units::m_to_mm;
using units::rad_to_deg;

operations::Positioner load(const std::string& path) {
  presets::PositionerFiles files;
  files.positioner = path;
  return presets::positioner(files);
}

// Where the axes start: a receiver's positions at an elevation, or the rest state at the secondary focus.
operations::AxisPositions start_state(const operations::Positioner& p, const std::string& receiver,
                                      double el_deg) {
  if (receiver.empty()) return p.rest_at_secondary();
  return p.positions_for(p.receiver(receiver), deg_to_rad(el_deg));
}

ordered_json positions_json(const operations::Positioner& p, const operations::AxisPositions& q) {
  ordered_json j;
  for (std::size_t i = 0; i < q.size(); ++i) j[p.axes()[i].name + "_mm"] = m_to_mm(q[i]);
  return j;
}

int print_move_plan(const operations::Positioner& p, const operations::MovePlan& m, bool json) {
  if (json) {
    ordered_json j;
    j["state"] = m.state;
    j["receiver"] = m.receiver;
    j["el_deg"] = rad_to_deg(m.elevation);
    j["from"] = positions_json(p, m.from);
    j["targets"] = positions_json(p, m.to);
    j["steps"] = ordered_json::array();
    for (const auto& s : m.steps) {
      ordered_json js{{"what", s.what}, {"why", s.why}, {"start_s", s.start}, {"duration_s", s.duration}};
      js["moves"] = ordered_json::array();
      for (const auto& mv : s.moves)
        js["moves"].push_back({{"axis", mv.axis},
                               {"from_mm", m_to_mm(mv.from)},
                               {"to_mm", m_to_mm(mv.to)},
                               {"duration_s", mv.duration},
                               {"peak_speed_mm_s", m_to_mm(mv.peak_speed)}});
      j["steps"].push_back(js);
    }
    j["total_time_s"] = m.total_time;
    fmt::print("{}\n", j.dump(2));
    return kOk;
  }
  fmt::print("{} for {} at {:.2f}° elevation ({})\n\n", m.state, m.receiver, rad_to_deg(m.elevation),
             p.description().name);
  fmt::print("{:<6} {:>12} {:>12}\n", "axis", "from [mm]", "target [mm]");
  for (std::size_t i = 0; i < m.to.size(); ++i)
    fmt::print("{:<6} {:>12.3f} {:>12.3f}\n", p.axes()[i].name, m_to_mm(m.from[i]) + 0.0,
               m_to_mm(m.to[i]) + 0.0);
  if (m.steps.empty()) fmt::print("\nalready there: nothing moves\n");
  int k = 0;
  for (const auto& s : m.steps) {
    fmt::print("\n{}. {} (t = {:.2f} s, {:.2f} s)\n   why: {}\n", ++k, s.what, s.start, s.duration, s.why);
    for (const auto& mv : s.moves)
      fmt::print("   {:<4} {:>9.3f} → {:>9.3f} mm in {:6.2f} s, peak {:.2f} mm/s\n", mv.axis,
                 m_to_mm(mv.from) + 0.0, m_to_mm(mv.to) + 0.0, mv.duration, m_to_mm(mv.peak_speed));
  }
  fmt::print("\ntotal {:.2f} s (each step includes {:.2f} s of settling)\n", m.total_time,
             p.description().settle_time);
  return kOk;
}

int run_setup(const std::string& config, const std::string& receiver, double el_deg,
              const std::string& from_receiver, double from_el_deg, bool json) {
  const operations::Positioner p = load(config);
  const auto from = start_state(p, from_receiver, from_el_deg);
  return print_move_plan(p, operations::plan_setup(p, from, receiver, deg_to_rad(el_deg)), json);
}

int run_focus_change(const std::string& config, const std::string& to, const std::string& receiver,
                     double el_deg, const std::string& from_receiver, double from_el_deg, bool json) {
  const operations::Positioner p = load(config);
  const operations::Focus focus =
      to == "primary" ? operations::Focus::kPrimary : operations::Focus::kSecondary;
  // By default from the other focus's default receiver (KQW going to the primary, XXP to the secondary).
  const auto from = from_receiver.empty()
                        ? operations::default_focus_change_start(p, focus, deg_to_rad(from_el_deg))
                        : start_state(p, from_receiver, from_el_deg);
  return print_move_plan(p, operations::plan_focus_change(p, from, focus, deg_to_rad(el_deg), receiver),
                         json);
}

int run_beam_switch(const std::string& config, const std::string& receiver, double el_deg, double throw_deg,
                    double dwell, int cycles, const std::string& about, double ambient_c, bool json) {
  const operations::Positioner p = load(config);
  const operations::BeamSwitchPlan b =
      operations::plan_beam_switch(p, receiver, deg_to_rad(el_deg), deg_to_rad(throw_deg), dwell, cycles,
                                   about.at(0), units::celsius_to_kelvin(ambient_c));
  if (!b.converged) {
    print_error(fmt::format("the forward model found no pose for {}'s readings at {:g}°: no beam switch",
                            b.receiver, el_deg));
    return kNotConverged;
  }
  if (json) {
    ordered_json j{{"receiver", b.receiver},       {"el_deg", el_deg},
                   {"throw_deg", throw_deg},       {"about", std::string(1, b.about)},
                   {"dwell_s", b.dwell},           {"cycles", b.cycles},
                   {"move_time_s", b.move_time},   {"settle_time_s", b.settle_time},
                   {"cycle_time_s", b.cycle_time}, {"on_source_fraction", b.on_source_fraction},
                   {"total_time_s", b.total_time}};
    j["plus"] = positions_json(p, b.plus);
    j["minus"] = positions_json(p, b.minus);
    j["z_checks"] = ordered_json::array();
    for (const auto& r : b.z_checks) {
      ordered_json jr{{"actuator", r.actuator}, {"duty", drives::duty_name(r.duty)}, {"pass", r.pass}};
      jr["checks"] = ordered_json::array();
      for (const auto& c : r.checks)
        jr["checks"].push_back({{"name", c.name},
                                {"value", c.value},
                                {"limit", c.limit},
                                {"unit", c.unit},
                                {"margin", c.margin},
                                {"pass", c.pass}});
      j["z_checks"].push_back(jr);
    }
    j["sustainable"] = b.sustainable;
    j["limiting"] = b.limiting;
    j["min_dwell_s"] = b.min_dwell ? ordered_json(*b.min_dwell) : ordered_json(nullptr);
    j["fastest_cycle_s"] = b.fastest_cycle ? ordered_json(*b.fastest_cycle) : ordered_json(nullptr);
    fmt::print("{}\n", j.dump(2));
    return kOk;
  }
  fmt::print(
      "beam switch with {} at {:.2f}°: ±{:g}° about {} through the primary focus, {:g} s dwell, {} "
      "cycle(s)\n\n",
      b.receiver, el_deg, throw_deg, b.about, b.dwell, b.cycles);
  fmt::print("{:<6} {:>12} {:>12}\n", "axis", "+throw [mm]", "-throw [mm]");
  for (int k = 0; k < p.subreflector().axis_count(); ++k) {
    const auto I = static_cast<std::size_t>(p.subreflector_axis(k));
    fmt::print("{:<6} {:>12.3f} {:>12.3f}\n", p.axes()[I].name, m_to_mm(b.plus[I]) + 0.0,
               m_to_mm(b.minus[I]) + 0.0);
  }
  fmt::print(
      "\nmove {:.3f} s + settle {:.3f} s + dwell {:.3f} s, twice: cycle {:.3f} s, on source {:.1f} %, total "
      "{:.1f} s\n",
      b.move_time, b.settle_time, b.dwell, b.cycle_time, 100 * b.on_source_fraction, b.total_time);
  fmt::print("\nS5 checks of the Z motors for this cycle:\n");
  for (const auto& r : b.z_checks) {
    fmt::print("  {:<3} {}", r.actuator,
               r.pass ? "passes all ten" : fmt::format("FAILS {}", r.first_failure));
    for (const auto& c : r.checks)
      if (c.name == "rms_torque") fmt::print(" (rms torque {:.3f} of {:.3f} N·m)", c.value, c.limit);
    fmt::print("\n");
  }
  if (b.sustainable)
    fmt::print("the Z motors can sustain this cycle\n");
  else if (b.fastest_cycle)
    fmt::print(
        "the Z motors cannot sustain it ({}): the fastest cycle they can is {:.2f} s, with {:.2f} s dwell\n",
        b.limiting, *b.fastest_cycle, *b.min_dwell);
  else
    fmt::print("the Z motors cannot sustain it ({}), with any dwell: reduce the throw or the speeds\n",
               b.limiting);
  return kOk;
}

int run_track(const std::string& config, const std::string& receiver, double from_deg, double to_deg,
              double rate, double step, const std::string& csv, bool json) {
  const operations::Positioner p = load(config);
  const operations::TrackPlan t =
      operations::plan_track(p, receiver, deg_to_rad(from_deg), deg_to_rad(to_deg), deg_to_rad(rate), step);
  if (!csv.empty()) {
    std::ofstream f(csv);
    if (!f) throw InputError(fmt::format("cannot write {}", csv));
    f << "time_s,el_deg";
    for (const auto& a : t.axes) f << ',' << a << "_mm";
    for (const auto& a : t.axes) f << ',' << a << "_speed_mm_s";
    f << '\n';
    for (const auto& s : t.samples) {
      f << s.time << ',' << rad_to_deg(s.elevation);
      for (double v : s.position) f << ',' << fmt::format("{:.6f}", m_to_mm(v));
      for (double v : s.speed) f << ',' << fmt::format("{:.6g}", m_to_mm(v));
      f << '\n';
    }
  }
  if (json) {
    ordered_json j{{"receiver", t.receiver}, {"duration_s", t.duration}};
    j["samples"] = ordered_json::array();
    for (const auto& s : t.samples) {
      ordered_json js{{"time_s", s.time}, {"el_deg", rad_to_deg(s.elevation)}};
      for (std::size_t k = 0; k < t.axes.size(); ++k) js[t.axes[k] + "_mm"] = m_to_mm(s.position[k]);
      for (std::size_t k = 0; k < t.axes.size(); ++k) js[t.axes[k] + "_speed_mm_s"] = m_to_mm(s.speed[k]);
      j["samples"].push_back(js);
    }
    j["axes"] = ordered_json::array();
    for (std::size_t k = 0; k < t.axes.size(); ++k)
      j["axes"].push_back(
          {{"axis", t.axes[k]},
           {"peak_speed_mm_s", m_to_mm(t.peak_speed[k])},
           {"max_lag_mm", k < t.lag.size() ? m_to_mm(t.lag[k].max_lag) : 0.0},
           {"time_beyond_tolerance_s", k < t.lag.size() ? t.lag[k].time_beyond_tolerance : 0.0}});
    j["flags"] = t.flags;
    j["within_tolerance"] = t.within_tolerance;
    fmt::print("{}\n", j.dump(2));
    return kOk;
  }
  fmt::print("tracking {} from {:g}° to {:g}° at {:g}°/s: {:.1f} s, {} samples{}\n\n", t.receiver, from_deg,
             to_deg, rate, t.duration, t.samples.size(),
             csv.empty() ? "" : fmt::format(" (written to {})", csv));
  fmt::print("{:<6} {:>12} {:>12} {:>16} {:>14}\n", "axis", "from [mm]", "to [mm]", "peak speed [mm/s]",
             "max lag [mm]");
  for (std::size_t k = 0; k < t.axes.size(); ++k)
    fmt::print("{:<6} {:>12.3f} {:>12.3f} {:>16.4f} {:>14.5f}\n", t.axes[k],
               m_to_mm(t.samples.front().position[k]), m_to_mm(t.samples.back().position[k]),
               m_to_mm(t.peak_speed[k]), k < t.lag.size() ? m_to_mm(t.lag[k].max_lag) : 0.0);
  fmt::print("\nprogram track every {:g} s followed with a {:g} s control period: {}\n",
             p.description().track_interval, p.description().control_period,
             t.within_tolerance
                 ? fmt::format("within the {:g} mm tolerance", m_to_mm(p.description().position_tolerance))
                 : "LAGS beyond the tolerance");
  for (const auto& f : t.flags) fmt::print("note: {}\n", f);
  return kOk;
}

int run_simulate(const std::string& config, const std::string& axis_name, double from_mm, double to_mm,
                 double el_deg, double ambient_c, bool trapezoidal, const std::string& dir) {
  const operations::Positioner p = load(config);
  const operations::Axis& ax = p.axis(axis_name);
  const double a = units::mm_to_m(from_mm), b = units::mm_to_m(to_mm);
  require_within(ax.name + " start", a, ax.stroke, units::Quantity::kLength, "stroke limit");
  require_within(ax.name + " target", b, ax.stroke, units::Quantity::kLength, "stroke limit");
  motion::Limits lim = ax.limits;
  if (trapezoidal) lim.jerk = std::numeric_limits<double>::infinity();
  const motion::ScalarProfile prof(std::abs(b - a), lim);
  const drives::Actuator& act = p.drive_of(ax).actuator;
  const double ambient = units::celsius_to_kelvin(ambient_c);
  const drives::Simulation sim =
      drives::simulate(act, prof, a, b >= a ? 1 : -1, deg_to_rad(el_deg), ambient, 0.005, 1.0);
  const drives::PreLimitStop stop = drives::prelimit_stop(act, ax.limits.velocity, ambient);
  namespace fs = std::filesystem;
  fs::create_directories(dir);
  auto write = [&](const std::string& name, const std::vector<drives::SimulationSample>& samples) {
    std::ofstream f(fs::path(dir) / name);
    f << "time_s,position_mm,speed_mm_s,acceleration_mm_s2,motor_speed_rpm,torque_nm,current_a,winding_c\n";
    for (const auto& s : samples)
      f << fmt::format("{:.5f},{:.6f},{:.6f},{:.6f},{:.3f},{:.6f},{:.6f},{:.4f}\n", s.time,
                       m_to_mm(s.position), m_to_mm(s.velocity), m_to_mm(s.acceleration),
                       units::rad_s_to_rpm(s.motor_speed), s.torque, s.current,
                       units::kelvin_to_celsius(s.temperature));
  };
  write("simulation.csv", sim.samples);
  write("prelimit-stop.csv", stop.samples);
  const std::string script =
      fmt::format(R"(# Generated by dishmotion simulate; data in simulation.csv.
set datafile separator ','
set terminal pngcairo size 1300,900 font 'DejaVu Sans,11'
set output 'simulation_{0}.png'
set multiplot layout 2,2 title "{0} ({1}) from {2:g} to {3:g} mm at {4:g}° elevation, {5:g} °C"
set grid
set xlabel 'time [s]'
set title 'position and speed'
set ylabel 'position [mm]'
set y2label 'speed [mm/s]'
set y2tics
plot 'simulation.csv' every ::1 using 1:2 with lines lw 2 title 'position', '' every ::1 using 1:3 axes x1y2 with lines lw 2 title 'speed'
unset y2tics
unset y2label
set title 'motor torque (dashed: continuous, peak)'
set ylabel 'torque [N·m]'
plot 'simulation.csv' every ::1 using 1:6 with lines lw 2 notitle, {6} with lines dt 2 lc rgb 'gray' notitle, -{6} with lines dt 2 lc rgb 'gray' notitle, {7} with lines dt 2 lc rgb 'red' notitle, -{7} with lines dt 2 lc rgb 'red' notitle
set title 'motor current (dashed: drive limit)'
set ylabel 'current [A]'
plot 'simulation.csv' every ::1 using 1:7 with lines lw 2 notitle, {8} with lines dt 2 lc rgb 'red' notitle, -{8} with lines dt 2 lc rgb 'red' notitle
set title 'winding temperature'
set ylabel 'temperature [°C]'
plot 'simulation.csv' every ::1 using 1:8 with lines lw 2 notitle
unset multiplot
)",
                  ax.name, act.motor.name, from_mm, to_mm, el_deg, ambient_c, act.motor.continuous_torque,
                  act.motor.peak_torque, sim.current_limit);
  run_gnuplot(dir, "simulation.gp", script);
  fmt::print("{} ({}): {:g} → {:g} mm in {:.3f} s ({}), at {:g}° elevation and {:g} °C\n", ax.name,
             act.motor.name, from_mm, to_mm, prof.duration(), trapezoidal ? "trapezoidal" : "jerk-limited",
             el_deg, ambient_c);
  fmt::print(
      "  peak torque {:.3f} N·m, rms {:.3f} N·m, peak current {:.2f} A (limit {:.2f} A), peak speed {:.0f} "
      "rpm, "
      "winding up to {:.2f} °C: {}\n",
      sim.peak_torque, sim.rms_torque, sim.peak_current, sim.current_limit,
      units::rad_s_to_rpm(sim.peak_motor_speed), units::kelvin_to_celsius(sim.max_temperature),
      sim.within_limits ? "within the drive's limits" : "OUTSIDE the drive's limits");
  fmt::print(
      "  pre-limit stop at {:g} mm/s: {:.3f} mm reacting + {:.3f} mm braking = {:.3f} mm in {:.3f} s, gap to "
      "the "
      "final limit {:.3f} mm: {}\n",
      m_to_mm(stop.speed), m_to_mm(stop.reaction_distance), m_to_mm(stop.braking_distance),
      m_to_mm(stop.distance), stop.time, m_to_mm(stop.gap),
      stop.stops_before_final_limit ? "stops before the final limit" : "REACHES THE FINAL LIMIT");
  fmt::print(
      "wrote {0}/simulation_{1}.png, {0}/simulation.csv, {0}/prelimit-stop.csv and {0}/simulation.gp\n", dir,
      ax.name);
  return kOk;
}

}  // namespace

int operations_summary() {
  const operations::Positioner p = presets::medicina_positioner();
  fmt::print("{}: operations\n", p.description().name);
  const auto rest = p.rest_at_secondary();
  for (const auto& r : p.receivers()) {
    if (r.focus != "secondary") continue;
    const operations::MovePlan m = operations::plan_setup(p, rest, r.code, deg_to_rad(45.0));
    fmt::print("  setup {:<4} ({:<3}) at 45°: {:5.2f} s from the rest state\n", r.code, r.feed_position,
               m.total_time);
  }
  const auto kqw = p.positions_for(p.receiver("KQW"), deg_to_rad(45.0));
  const auto up = operations::plan_focus_change(p, kqw, operations::Focus::kPrimary, deg_to_rad(45.0));
  const auto down = operations::plan_focus_change(p, up.to, operations::Focus::kSecondary, deg_to_rad(45.0));
  fmt::print("  focus change KQW → XXP: {:.1f} s in {} steps; back: {:.1f} s in {} steps\n", up.total_time,
             up.steps.size(), down.total_time, down.steps.size());
  for (double t : {0.05, 0.1, 0.5}) {
    const auto b = operations::plan_beam_switch(p, "KQW", deg_to_rad(45.0), deg_to_rad(t), 5.0, 1);
    fmt::print(
        "  beam switch ±{:g}° about the focus, 5 s dwell: move {:.3f} s, cycle {:.2f} s, {:.1f} % on source, "
        "Z motors {}\n",
        t, b.move_time, b.cycle_time, 100 * b.on_source_fraction,
        b.sustainable ? "sustain it" : "cannot sustain it (" + b.limiting + ")");
  }
  return kOk;
}

void add_operations_commands(CLI::App& app, Action& action) {
  CLI::App* plan =
      app.add_subcommand("plan", "Plan the positioner's operations: timed, ordered, checked moves");
  plan->require_subcommand(1);
  auto config_opt = [](CLI::App* c, std::shared_ptr<std::string> config) {
    c->add_option("--config", *config,
                  "positioner configuration (TOML; default: the built-in Medicina preset)");
  };
  {
    auto config = std::make_shared<std::string>(), receiver = std::make_shared<std::string>("KQW"),
         from = std::make_shared<std::string>();
    auto el = std::make_shared<double>(45.0), from_el = std::make_shared<double>(45.0);
    auto json = std::make_shared<bool>(false);
    CLI::App* c = plan->add_subcommand(
        "setup", "Every axis to a receiver's position at an elevation, and the move time");
    c->add_option("--receiver", *receiver,
                  "receiver code (KQW, KKC0, KKC1, CCC, CHC, XXP, LLP) or feed position (P0…)");
    c->add_option("--el-deg", *el, "antenna elevation [deg]")->required();
    c->add_option("--from-receiver", *from,
                  "start where this receiver is (default: the rest state at the secondary focus)");
    c->add_option("--from-el-deg", *from_el, "elevation of that start [deg]");
    c->add_flag("--json", *json, "JSON output");
    config_opt(c, config);
    c->callback([=, &action] {
      action = [=] { return run_setup(*config, *receiver, *el, *from, *from_el, *json); };
    });
  }
  {
    auto config = std::make_shared<std::string>(), to = std::make_shared<std::string>(),
         receiver = std::make_shared<std::string>(), from = std::make_shared<std::string>();
    auto el = std::make_shared<double>(45.0), from_el = std::make_shared<double>(45.0);
    auto json = std::make_shared<bool>(false);
    CLI::App* c = plan->add_subcommand("focus-change",
                                       "Secondary ↔ primary focus: ordered, collision-safe moves and times");
    c->add_option("--to", *to, "primary or secondary")
        ->required()
        ->check(CLI::IsMember({"primary", "secondary"}));
    c->add_option("--receiver", *receiver,
                  "receiver at the new focus (default: XXP for primary, KQW for secondary)");
    c->add_option("--el-deg", *el, "antenna elevation [deg] (default 45)");
    c->add_option("--from-receiver", *from,
                  "receiver in use before (default: KQW, or XXP going to the secondary)");
    c->add_option("--from-el-deg", *from_el, "elevation before [deg] (default 45)");
    c->add_flag("--json", *json, "JSON output");
    config_opt(c, config);
    c->callback([=, &action] {
      action = [=] { return run_focus_change(*config, *to, *receiver, *el, *from, *from_el, *json); };
    });
  }
  {
    auto config = std::make_shared<std::string>(), receiver = std::make_shared<std::string>("KQW"),
         about = std::make_shared<std::string>("x");
    auto el = std::make_shared<double>(45.0), throw_deg = std::make_shared<double>(0.0),
         dwell = std::make_shared<double>(0.0), ambient = std::make_shared<double>(20.0);
    auto cycles = std::make_shared<int>(1);
    auto json = std::make_shared<bool>(false);
    CLI::App* c = plan->add_subcommand(
        "beam-switch", "Rotate the mirror about the primary focus between +T and -T; S5 checks");
    c->add_option("--throw-deg", *throw_deg, "throw T [deg], > 0")->required();
    c->add_option("--dwell-s", *dwell, "time on source at each end [s]")->required();
    c->add_option("--cycles", *cycles, "number of cycles (default 1)");
    c->add_option("--receiver", *receiver, "Cassegrain receiver (default KQW)");
    c->add_option("--el-deg", *el, "antenna elevation [deg] (default 45)");
    c->add_option("--about", *about, "rotation axis through the focus: x or y")
        ->check(CLI::IsMember({"x", "y"}));
    c->add_option("--ambient-c", *ambient,
                  "ambient (oil) temperature for the drive checks [°C] (default 20)");
    c->add_flag("--json", *json, "JSON output");
    config_opt(c, config);
    c->callback([=, &action] {
      action = [=] {
        return run_beam_switch(*config, *receiver, *el, *throw_deg, *dwell, *cycles, *about, *ambient, *json);
      };
    });
  }
  {
    auto config = std::make_shared<std::string>(), receiver = std::make_shared<std::string>("KQW"),
         csv = std::make_shared<std::string>();
    auto from = std::make_shared<double>(0.0), to = std::make_shared<double>(0.0),
         rate = std::make_shared<double>(0.0), step = std::make_shared<double>(1.0);
    auto json = std::make_shared<bool>(false);
    CLI::App* c = plan->add_subcommand(
        "track", "Follow elevation with a receiver: axes, speeds and the controllers' lag");
    c->add_option("--receiver", *receiver, "Cassegrain receiver (default KQW)");
    c->add_option("--el-from-deg", *from, "start elevation [deg]")->required();
    c->add_option("--el-to-deg", *to, "end elevation [deg]")->required();
    c->add_option("--rate-deg-s", *rate, "elevation rate [deg/s], > 0")->required();
    c->add_option("--step-s", *step, "sample interval of the output [s] (default 1)");
    auto* csv_opt = c->add_option("--csv", *csv, "write the samples to this CSV file");
    c->add_flag("--json", *json, "JSON output")->excludes(csv_opt);
    config_opt(c, config);
    c->callback([=, &action] {
      action = [=] { return run_track(*config, *receiver, *from, *to, *rate, *step, *csv, *json); };
    });
  }
  {
    auto config = std::make_shared<std::string>(), axis = std::make_shared<std::string>(),
         out = std::make_shared<std::string>();
    auto from = std::make_shared<double>(0.0), to = std::make_shared<double>(0.0),
         el = std::make_shared<double>(45.0), ambient = std::make_shared<double>(20.0);
    auto trap = std::make_shared<bool>(false);
    CLI::App* c = app.add_subcommand(
        "simulate",
        "One axis through a move with its drive: position, speed, torque, current, temperature (CSV, PNG)");
    c->add_option("--axis", *axis, "AX, AY, AZ1, AZ2, AZ3, YP or ZP")->required();
    c->add_option("--from-mm", *from, "start [mm]")->required();
    c->add_option("--to-mm", *to, "target [mm]")->required();
    c->add_option("--out", *out, "folder for the CSV files, the figure and its gnuplot script")->required();
    c->add_option("--el-deg", *el, "antenna elevation, for the load [deg] (default 45)");
    c->add_option("--ambient-c", *ambient, "ambient (oil) temperature [°C] (default 20)");
    c->add_flag("--trapezoidal", *trap, "no jerk limit");
    config_opt(c, config);
    c->callback([=, &action] {
      action = [=] { return run_simulate(*config, *axis, *from, *to, *el, *ambient, *trap, *out); };
    });
  }
}

}  // namespace dishmotion::cli
