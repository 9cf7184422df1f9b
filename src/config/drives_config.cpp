#include "dishmotion/config/drives_config.hpp"

#include <cmath>

#include "../core/text_file.hpp"
#include "dishmotion/core/units.hpp"
#include "toml_reader.hpp"

namespace dishmotion::config {
namespace {

using detail::parse_or_throw;
using detail::TableReader;
using units::kKgM2PerKgCm2;

// Re-throws a validation error of the library as a ConfigError at the table's line.
template <class F>
void at_line(TableReader& r, F&& f) {
  try {
    f();
  } catch (const ConfigError&) {
    throw;
  } catch (const Error& e) {
    r.fail(r.line(), e.what());
  }
}

drives::Motor motor_of(TableReader& r) {
  drives::Motor m;
  m.name = r.string("name");
  m.torque_constant = r.number("torque_constant_nm_per_a");
  m.back_emf_constant = r.number("back_emf_constant_v_s_per_rad");
  m.resistance = r.number("resistance_ohm");
  m.inductance = r.number("inductance_mh") * 1e-3;
  m.rotor_inertia = r.number("rotor_inertia_kg_cm2") * kKgM2PerKgCm2;
  m.continuous_torque = r.number("continuous_torque_nm");
  m.peak_torque = r.number("peak_torque_nm");
  m.continuous_current = r.number("continuous_current_a");
  m.peak_current = r.number("peak_current_a");
  m.max_speed = units::rpm_to_rad_s(r.number("max_speed_rpm"));
  m.rated_temperature_rise = r.number("rated_temperature_rise_k");
  m.rated_ambient = units::celsius_to_kelvin(r.number("rated_ambient_c"));
  m.thermal_time_constant = units::min_to_s(r.number("thermal_time_constant_min"));
  m.max_winding_temperature = units::celsius_to_kelvin(r.number("max_winding_temperature_c"));
  r.finish({"name", "torque_constant_nm_per_a", "back_emf_constant_v_s_per_rad", "resistance_ohm",
            "inductance_mh", "rotor_inertia_kg_cm2", "continuous_torque_nm", "peak_torque_nm",
            "continuous_current_a", "peak_current_a", "max_speed_rpm", "rated_temperature_rise_k",
            "rated_ambient_c", "thermal_time_constant_min", "max_winding_temperature_c"});
  at_line(r, [&] { drives::validate(m); });
  return m;
}

drives::DutyType duty_of(TableReader& r) {
  const toml::node* n = r.node("duty");
  const std::string d = r.string("duty");
  if (d == "S1") return drives::DutyType::kS1;
  if (d == "S2") return drives::DutyType::kS2;
  if (d == "S5") return drives::DutyType::kS5;
  r.fail_at(*n, fmt::format("'{}' = \"{}\": must be \"S1\", \"S2\" or \"S5\"", r.where("duty"), d));
}

drives::ReducerKind kind_of(TableReader& r) {
  const toml::node* n = r.node("kind");
  const std::string k = r.string("kind");
  if (k == "worm") return drives::ReducerKind::kWormGear;
  if (k == "epicyclic") return drives::ReducerKind::kEpicyclic;
  if (k == "spur") return drives::ReducerKind::kSpur;
  r.fail_at(*n,
            fmt::format("'{}' = \"{}\": must be \"worm\", \"epicyclic\" or \"spur\"", r.where("kind"), k));
}

drives::DriveActuator actuator_of(TableReader& top, const toml::table& t, int index) {
  const std::string src = top.source();
  TableReader r(t, fmt::format("actuator[{}]", index), src);
  drives::DriveActuator out;
  drives::Actuator& a = out.actuator;
  a.name = r.string("name");
  out.description = r.optional_string("description").value_or("");
  a.encoder_counts = r.optional_number("encoder_counts_per_rev").value_or(0.0);
  a.max_inertia_ratio = r.optional_number("max_inertia_ratio").value_or(10.0);
  {
    TableReader c(r.table("cycle"), r.where("cycle"), src);
    out.cycle.duty = duty_of(c);
    out.cycle.stroke = units::mm_to_m(c.number("stroke_mm"));
    out.cycle.speed = units::mm_to_m(c.number("speed_mm_s"));
    out.cycle.acceleration = units::mm_to_m(c.number("acceleration_mm_s2"));
    out.cycle.dwell = c.number("dwell_s");
    c.finish({"duty", "stroke_mm", "speed_mm_s", "acceleration_mm_s2", "dwell_s"});
    at_line(c, [&] { (void)drives::timing(out.cycle); });
  }
  {
    TableReader m(r.table("motor"), r.where("motor"), src);
    a.motor = motor_of(m);
  }
  {
    TableReader g(r.table("reducer"), r.where("reducer"), src);
    a.reducer.kind = kind_of(g);
    a.reducer.ratio = g.number("ratio");
    a.reducer.efficiency = g.number("efficiency");
    a.reducer.reverse_efficiency = g.number("reverse_efficiency");
    a.reducer.inertia = g.number("inertia_kg_cm2") * kKgM2PerKgCm2;
    a.reducer.self_locking = g.optional_bool("self_locking").value_or(false);
    g.finish({"kind", "ratio", "efficiency", "reverse_efficiency", "inertia_kg_cm2", "self_locking"});
  }
  {
    TableReader s(r.table("screw"), r.where("screw"), src);
    a.screw.lead = units::mm_to_m(s.number("lead_mm"));
    a.screw.efficiency = s.number("efficiency");
    a.screw.inertia = s.number("inertia_kg_cm2") * kKgM2PerKgCm2;
    s.finish({"lead_mm", "efficiency", "inertia_kg_cm2"});
  }
  {
    TableReader l(r.table("load"), r.where("load"), src);
    a.load.mass = l.number("mass_kg");
    a.load.external_force = l.optional_number("external_force_n").value_or(0.0);
    a.load.gravity_sin = l.optional_number("gravity_sin").value_or(0.0);
    a.load.gravity_cos = l.optional_number("gravity_cos").value_or(0.0);
    const toml::node* en = l.node("elevation_range_deg");
    const auto e = l.numbers("elevation_range_deg", 2);
    if (!(e[0] <= e[1] && e[0] >= 0 && e[1] <= 90))
      l.fail_at(*en,
                fmt::format("'{}' must be [lower, upper] within [0, 90]", l.where("elevation_range_deg")));
    a.load.elevation_min = units::deg_to_rad(e[0]);
    a.load.elevation_max = units::deg_to_rad(e[1]);
    l.finish({"mass_kg", "external_force_n", "gravity_sin", "gravity_cos", "elevation_range_deg"});
  }
  {
    TableReader d(r.table("drive"), r.where("drive"), src);
    a.drive.peak_current = d.number("peak_current_a");
    a.drive.bus_voltage = d.number("bus_voltage_v");
    d.finish({"peak_current_a", "bus_voltage_v"});
  }
  {
    TableReader s(r.table("limits"), r.where("limits"), src);
    a.limits.gap = units::mm_to_m(s.number("switch_gap_mm"));
    a.limits.reaction_time = s.number("reaction_time_ms") * 1e-3;
    s.finish({"switch_gap_mm", "reaction_time_ms"});
  }
  {
    TableReader f(r.table("friction"), r.where("friction"), src);
    constexpr double krpm = units::rpm_to_rad_s(1000.0);  // [rad/s] per [krpm]
    a.friction.c0 = f.number("c0_nm");
    a.friction.c1 = f.number("c1_nm_per_krpm") / krpm;
    a.friction.c2 = f.number("c2_nm_per_krpm2") / (krpm * krpm);
    a.friction.reference_temperature = units::celsius_to_kelvin(f.number("oil_temperature_c"));
    const toml::node* vn = f.node("viscosity_mm2_s_at_c");
    if (vn) {
      const toml::array* arr = vn->as_array();
      auto point = [&](std::size_t k) -> std::pair<double, double> {
        const toml::array* p = arr && k < arr->size() ? (*arr)[k].as_array() : nullptr;
        if (!p || p->size() != 2 || !(*p)[0].is_number() || !(*p)[1].is_number())
          f.fail_at(*vn, fmt::format("'{}' must be [[temperature_c, viscosity_mm2_s], [..., ...]]",
                                     f.where("viscosity_mm2_s_at_c")));
        return {*(*p)[0].value<double>(), *(*p)[1].value<double>()};
      };
      if (!arr || arr->size() != 2) point(99);
      const auto [t1, n1] = point(0);
      const auto [t2, n2] = point(1);
      try {
        a.friction_model.viscosity = drives::ViscosityLaw(units::celsius_to_kelvin(t1), n1 * 1e-6,
                                                          units::celsius_to_kelvin(t2), n2 * 1e-6);
      } catch (const Error& e) {
        f.fail_at(*vn, e.what());
      }
    }
    a.friction_model.viscosity_exponent = f.optional_number("viscosity_exponent").value_or(1.0);
    f.finish({"c0_nm", "c1_nm_per_krpm", "c2_nm_per_krpm2", "oil_temperature_c", "viscosity_mm2_s_at_c",
              "viscosity_exponent"});
  }
  r.finish({"name", "description", "encoder_counts_per_rev", "max_inertia_ratio", "cycle", "motor", "reducer",
            "screw", "load", "drive", "limits", "friction"});
  at_line(r, [&] { drives::validate(a); });
  return out;
}

}  // namespace

drives::DriveSet parse_drives(std::string_view text, std::string_view source) {
  const std::string src(source);
  const toml::table root = parse_or_throw(text, source);
  TableReader top(root, "", src);
  drives::DriveSet set;
  set.name = top.string("name");
  set.source = top.optional_string("source").value_or("");
  int index = 0;
  for (const toml::table* t : top.tables("actuator")) set.actuators.push_back(actuator_of(top, *t, ++index));
  if (set.actuators.empty()) top.missing("actuator", "at least one [[actuator]]");
  top.finish({"name", "source", "actuator"});
  return set;
}

drives::DriveSet load_drives_file(const std::string& path) {
  return parse_drives(dishmotion::detail::read_text_file(path, "drives configuration"), path);
}

std::vector<drives::Motor> parse_motor_catalog(std::string_view text, std::string_view source) {
  const std::string src(source);
  const toml::table root = parse_or_throw(text, source);
  TableReader top(root, "", src);
  std::vector<drives::Motor> out;
  int index = 0;
  for (const toml::table* t : top.tables("motor")) {
    TableReader r(*t, fmt::format("motor[{}]", ++index), src);
    out.push_back(motor_of(r));
  }
  if (out.empty()) top.missing("motor", "at least one [[motor]]");
  top.finish({"motor"});
  return out;
}

std::vector<drives::Motor> load_motor_catalog_file(const std::string& path) {
  return parse_motor_catalog(dishmotion::detail::read_text_file(path, "motor catalogue"), path);
}

}  // namespace dishmotion::config
