// `dishmotion subreflector ...` and `dishmotion summary`: thin fronts on dishmotion::subreflector. Units are
// converted here, at the edge, through dishmotion/core/units.hpp; everything below is SI.

#include <fmt/format.h>

#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "commands.hpp"
#include "dishmotion/config/subreflector_config.hpp"
#include "dishmotion/core/units.hpp"
#include "dishmotion/presets.hpp"
#include "dishmotion/subreflector/feed_table.hpp"
#include "dishmotion/subreflector/figures.hpp"
#include "dishmotion/subreflector/subreflector.hpp"
#include "output.hpp"

namespace dishmotion::cli {
namespace {

using nlohmann::ordered_json;
using subreflector::ActuatorVector;
using subreflector::Dof;
using subreflector::Model;
using subreflector::Pose;
using subreflector::Subreflector;
using units::deg_to_rad;
using units::m_to_mm;
using units::mm_to_m;
using units::rad_to_deg;

Subreflector load(const std::string& config) {
  if (config.empty()) return presets::medicina_subreflector();
  return Subreflector(config::load_subreflector_file(config));
}

void add_config_option(CLI::App* cmd, std::string& config) {
  cmd->add_option("--config", config,
                  "Subreflector configuration file (TOML; default: the built-in Medicina preset)")
      ->check(CLI::ExistingFile);
}

Model parse_model(const std::string& s) { return s == "linear" ? Model::kLinear : Model::kExact; }

std::string model_assumptions(const Subreflector& s, Model m) { return s.assumptions(m); }

std::string key_of(Dof d) {
  return fmt::format("{}_{}", subreflector::dof_name(d), is_angle(d) ? "deg" : "mm");
}
double display(Dof d, double si) { return is_angle(d) ? rad_to_deg(si) : m_to_mm(si); }
/// For printed tables: a value that rounds to zero is shown as 0, not -0.
double tidy(double v) { return std::abs(v) < 5e-10 ? 0.0 : v; }

void put_pose(ordered_json& j, const Subreflector& s, const Pose& p, const std::string& prefix = "") {
  for (Dof d : s.dofs()) j[prefix + key_of(d)] = display(d, p[d]);
}
void put_readings(ordered_json& j, const Subreflector& s, const ActuatorVector& a,
                  const std::string& prefix = "") {
  for (int i = 0; i < a.size(); ++i) j[prefix + s.actuator_names()[i] + "_mm"] = m_to_mm(a[i]);
}

std::string pose_text(const Subreflector& s, const Pose& p) {
  std::string out;
  for (Dof d : s.dofs())
    out += fmt::format("  {:<12} {:>16.9f} {}\n", subreflector::dof_name(d), display(d, p[d]),
                       is_angle(d) ? "deg" : "mm");
  return out;
}
std::string readings_text(const Subreflector& s, const ActuatorVector& a) {
  std::string out;
  for (int i = 0; i < a.size(); ++i)
    out += fmt::format("  {:<12} {:>16.9f} mm\n", s.actuator_names()[i], m_to_mm(a[i]));
  return out;
}

// ---- inverse ---------------------------------------------------------------------------------------------
struct InverseOptions {
  std::string config, model = "exact", pivot = "origin";
  double x_mm = 0, y_mm = 0, z_mm = 0, theta_x_deg = 0, theta_y_deg = 0, theta_z_deg = 0;
  bool json = false;
};

int run_inverse(const InverseOptions& o) {
  const Subreflector s = load(o.config);
  const Model model = parse_model(o.model);
  const auto pivot =
      o.pivot == "focus" ? subreflector::PivotChoice::kFocus : subreflector::PivotChoice::kOrigin;
  const Pose request{mm_to_m(o.x_mm),           mm_to_m(o.y_mm),           mm_to_m(o.z_mm),
                     deg_to_rad(o.theta_x_deg), deg_to_rad(o.theta_y_deg), deg_to_rad(o.theta_z_deg)};
  for (int i = 0; i < 6; ++i) require_finite(key_of(static_cast<Dof>(i)), request[static_cast<Dof>(i)]);
  const Pose pose = s.resolve(request, pivot, model);
  const ActuatorVector a = s.inverse(pose, model);
  if (o.json) {
    ordered_json j;
    put_readings(j, s, a);
    j["model"] = o.model;
    j["pivot"] = o.pivot;
    ordered_json jp;
    put_pose(jp, s, pose);
    j["pose"] = jp;
    fmt::print("{}\n", j.dump(2));
  } else {
    fmt::print("{}: inverse, {}\npivot: {}\npose of O:\n{}actuator readings:\n{}", s.name(),
               model_assumptions(s, model),
               o.pivot == "focus" ? fmt::format("primary focus F = (0, 0, {} mm)", m_to_mm(s.focus().z()))
                                  : std::string("O (the pose as given)"),
               pose_text(s, pose), readings_text(s, a));
  }
  return kOk;
}

// ---- forward ---------------------------------------------------------------------------------------------
struct ForwardOptions {
  std::string config, model = "exact";
  std::map<std::string, double> named;  // actuator name → reading [mm], from --ax-mm etc.
  std::vector<double> strokes_mm;
  int max_iterations = subreflector::SolverOptions{}.max_iterations;
  double tolerance_mm = units::m_to_mm(subreflector::SolverOptions{}.tolerance);
  bool json = false;
};

int run_forward(const ForwardOptions& o) {
  const Subreflector s = load(o.config);
  const Model model = parse_model(o.model);
  const auto& names = s.actuator_names();
  ActuatorVector a(s.axis_count());
  if (!o.strokes_mm.empty()) {
    if (!o.named.empty()) throw InputError("give either --strokes-mm or the per-actuator flags, not both");
    if (static_cast<int>(o.strokes_mm.size()) != s.axis_count())
      throw InputError(fmt::format("--strokes-mm: {} values given, '{}' has {} actuators ({})",
                                   o.strokes_mm.size(), s.name(), s.axis_count(), fmt::join(names, ", ")));
    for (int i = 0; i < a.size(); ++i) a[i] = mm_to_m(o.strokes_mm[i]);
  } else {
    std::vector<std::string> missing;
    for (int i = 0; i < a.size(); ++i) {
      const auto it = o.named.find(names[i]);
      if (it == o.named.end())
        missing.push_back(names[i]);
      else
        a[i] = mm_to_m(it->second);
    }
    for (const auto& [k, v] : o.named)
      if (std::find(names.begin(), names.end(), k) == names.end())
        throw InputError(fmt::format("'{}' has no actuator {} (its actuators: {}); use --strokes-mm",
                                     s.name(), k, fmt::join(names, ", ")));
    if (!missing.empty()) {
      std::string flag = missing.front();
      for (auto& ch : flag) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
      throw InputError(
          fmt::format("missing readings for {} (give --{}-mm ..., or --strokes-mm with {} values)",
                      fmt::join(missing, ", "), flag, s.axis_count()));
    }
  }
  for (int i = 0; i < a.size(); ++i) require_finite(names[i], a[i]);
  if (!(o.tolerance_mm > 0))
    throw InputError(fmt::format("--tolerance-mm = {}: must be > 0", o.tolerance_mm));
  if (o.max_iterations < 0)
    throw InputError(fmt::format("--max-iterations = {}: must be >= 0", o.max_iterations));
  const subreflector::ForwardSolution sol =
      s.forward(a, model, Pose{}, subreflector::SolverOptions{mm_to_m(o.tolerance_mm), o.max_iterations});
  if (o.json) {
    ordered_json j;
    put_pose(j, s, sol.pose);
    if (model == Model::kExact) {
      j["iterations"] = sol.iterations;
      j["residual_mm"] = m_to_mm(sol.residual);
      j["converged"] = sol.converged;
    }
    j["model"] = o.model;
    fmt::print("{}\n", j.dump(2));
  } else {
    fmt::print("{}: forward, {}\nactuator readings:\n{}pose of O:\n{}", s.name(), model_assumptions(s, model),
               readings_text(s, a), pose_text(s, sol.pose));
    if (model == Model::kExact)
      fmt::print("solver: {} after {} Newton steps, residual {:.3g} mm\n",
                 sol.converged ? "converged" : "DID NOT CONVERGE", sol.iterations, m_to_mm(sol.residual));
  }
  if (!sol.converged) {
    print_error(fmt::format("the forward solver did not converge: residual {:.3g} mm after {} steps",
                            m_to_mm(sol.residual), sol.iterations));
    return kNotConverged;
  }
  return kOk;
}

// ---- feed-table
// --------------------------------------------------------------------------------------------
struct FeedTableCliOptions {
  std::string config;
  double theta_deg = 4.0, step_deg = 10.0;
  bool csv = false, json = false;
};

constexpr const char* kConvention =
    "feed at polar angle phi on the vertex circle of angular radius Theta: theta_x = Theta*cos(phi), "
    "theta_y = Theta*sin(phi), rotation about the primary focus F = (0, 0, D); report method: linear model "
    "with the section 3.5 pose (-D*tan(theta_y), D*tan(theta_x), 0); exact method: rigid rotation about F "
    "and the exact mechanism";

// All columns of one row, in order, with unit-named keys (shared by CSV and JSON).
std::vector<std::pair<std::string, double>> feed_columns(const Subreflector& s,
                                                         const subreflector::FeedRow& r) {
  std::vector<std::pair<std::string, double>> c;
  const auto& names = s.actuator_names();
  c.emplace_back("phi_deg", rad_to_deg(r.phi));
  c.emplace_back("theta_x_deg", rad_to_deg(r.theta_x));
  c.emplace_back("theta_y_deg", rad_to_deg(r.theta_y));
  for (int i = 0; i < r.simple_x.size(); ++i)
    c.emplace_back("simple_x_" + names[i] + "_mm", m_to_mm(r.simple_x[i]));
  for (int i = 0; i < r.simple_y.size(); ++i)
    c.emplace_back("simple_y_" + names[i] + "_mm", m_to_mm(r.simple_y[i]));
  for (int i = 0; i < r.combined.size(); ++i) c.emplace_back(names[i] + "_mm", m_to_mm(r.combined[i]));
  for (Dof d : s.dofs()) c.emplace_back("direct_" + key_of(d), display(d, r.direct_pose[d]));
  c.emplace_back("direct_simple_theta_x_deg", rad_to_deg(r.simple_theta_x));
  c.emplace_back("direct_simple_theta_y_deg", rad_to_deg(r.simple_theta_y));
  for (Dof d : s.dofs()) c.emplace_back("exact_" + key_of(d), display(d, r.exact_pose[d]));
  for (int i = 0; i < r.exact.size(); ++i) c.emplace_back("exact_" + names[i] + "_mm", m_to_mm(r.exact[i]));
  return c;
}

void print_feed_text(const Subreflector& s, const subreflector::FeedTable& t) {
  const auto& names = s.actuator_names();
  const int n = s.axis_count();
  // Actuators that move for a simple rotation, as in the report's columns.
  std::vector<int> moves_x, moves_y;
  for (int i = 0; i < n; ++i) {
    bool mx = false, my = false;
    for (const auto& r : t.rows) {
      mx = mx || std::abs(r.simple_x[i] - s.description().actuators[i].home) > 1e-12;
      my = my || std::abs(r.simple_y[i] - s.description().actuators[i].home) > 1e-12;
    }
    if (mx) moves_x.push_back(i);
    if (my) moves_y.push_back(i);
  }
  fmt::print("{}: vertex-room feed tables, Θ = {} deg, every {} deg\nconvention: {}\n\n", s.name(),
             rad_to_deg(t.options.theta), rad_to_deg(t.options.step), kConvention);
  fmt::print("Table 2 (inverse, report method): imposed rotation and actuator readings [mm]\n");
  std::string h = fmt::format("{:>7} {:>8} {:>8} |", "phi", "θx", "θy");
  for (int i : moves_x) h += fmt::format(" {:>9}", "θx:" + names[i]);
  h += " |";
  for (int i : moves_y) h += fmt::format(" {:>9}", "θy:" + names[i]);
  h += " |";
  for (int i = 0; i < n; ++i) h += fmt::format(" {:>9}", names[i]);
  fmt::print("{}\n", h);
  for (const auto& r : t.rows) {
    std::string line = fmt::format("{:7.1f} {:8.4f} {:8.4f} |", rad_to_deg(r.phi),
                                   tidy(rad_to_deg(r.theta_x)), tidy(rad_to_deg(r.theta_y)));
    for (int i : moves_x) line += fmt::format(" {:9.4f}", tidy(m_to_mm(r.simple_x[i])));
    line += " |";
    for (int i : moves_y) line += fmt::format(" {:9.4f}", tidy(m_to_mm(r.simple_y[i])));
    line += " |";
    for (int i = 0; i < n; ++i) line += fmt::format(" {:9.4f}", tidy(m_to_mm(r.combined[i])));
    fmt::print("{}\n", line);
  }
  fmt::print("\nTable 1 (direct): the readings above through the direct equations [mm, deg]\n");
  h = fmt::format("{:>7} |", "phi");
  for (Dof d : s.dofs()) h += fmt::format(" {:>10}", subreflector::dof_name(d));
  h += fmt::format(" | {:>10} {:>10}", "θx simple", "θy simple");
  fmt::print("{}\n", h);
  for (const auto& r : t.rows) {
    std::string line = fmt::format("{:7.1f} |", rad_to_deg(r.phi));
    for (Dof d : s.dofs()) line += fmt::format(" {:10.4f}", tidy(display(d, r.direct_pose[d])));
    line += fmt::format(" | {:10.4f} {:10.4f}", tidy(rad_to_deg(r.simple_theta_x)),
                        tidy(rad_to_deg(r.simple_theta_y)));
    fmt::print("{}\n", line);
  }
  fmt::print("\nExact method: O after the rigid rotation about F, and the exact mechanism's readings [mm]\n");
  h = fmt::format("{:>7} | {:>9} {:>9} {:>9} |", "phi", "x", "y", "z");
  for (int i = 0; i < n; ++i) h += fmt::format(" {:>9}", names[i]);
  h += fmt::format(" | {:>10}", "max diff");
  fmt::print("{}\n", h);
  for (const auto& r : t.rows) {
    std::string line =
        fmt::format("{:7.1f} | {:9.4f} {:9.4f} {:9.4f} |", rad_to_deg(r.phi), tidy(m_to_mm(r.exact_pose.x)),
                    tidy(m_to_mm(r.exact_pose.y)), tidy(m_to_mm(r.exact_pose.z)));
    for (int i = 0; i < n; ++i) line += fmt::format(" {:9.4f}", tidy(m_to_mm(r.exact[i])));
    line += fmt::format(" | {:10.4f}", m_to_mm((r.exact - r.combined).cwiseAbs().maxCoeff()));
    fmt::print("{}\n", line);
  }
  fmt::print(
      "\nTables 1 and 2 agree to {:.3g} mm and {:.3g} deg; the exact method differs from the report's by up "
      "to {:.4f} mm of stroke.\n",
      m_to_mm(t.position_disagreement), rad_to_deg(t.angle_disagreement), m_to_mm(t.max_exact_difference));
}

int run_feed_table(const FeedTableCliOptions& o) {
  const Subreflector s = load(o.config);
  const auto t = subreflector::feed_table(s, {deg_to_rad(o.theta_deg), deg_to_rad(o.step_deg)});
  if (o.csv) {
    fmt::print("# {}\n", kConvention);
    bool header = true;
    for (const auto& r : t.rows) {
      const auto cols = feed_columns(s, r);
      if (header) {
        std::vector<std::string> keys;
        for (const auto& c : cols) keys.push_back(c.first);
        fmt::print("{}\n", fmt::join(keys, ","));
        header = false;
      }
      std::vector<std::string> vals;
      for (const auto& c : cols) vals.push_back(fmt::format("{:.9g}", c.second));
      fmt::print("{}\n", fmt::join(vals, ","));
    }
  } else if (o.json) {
    ordered_json j;
    j["configuration"] = s.name();
    j["convention"] = kConvention;
    j["theta_deg"] = o.theta_deg;
    j["step_deg"] = o.step_deg;
    j["focus_distance_mm"] = m_to_mm(s.description().focus_distance);
    j["position_disagreement_mm"] = m_to_mm(t.position_disagreement);
    j["angle_disagreement_deg"] = rad_to_deg(t.angle_disagreement);
    j["max_exact_difference_mm"] = m_to_mm(t.max_exact_difference);
    ordered_json rows = ordered_json::array();
    for (const auto& r : t.rows) {
      ordered_json row;
      for (const auto& [k, v] : feed_columns(s, r)) row[k] = v;
      rows.push_back(row);
    }
    j["rows"] = rows;
    fmt::print("{}\n", j.dump(2));
  } else {
    print_feed_text(s, t);
  }
  return kOk;
}

// ---- errors
// ------------------------------------------------------------------------------------------------
int run_errors(const std::string& config, bool json) {
  const Subreflector s = load(config);
  const auto figures = subreflector::section5_figures(s);
  if (json) {
    ordered_json j = ordered_json::array();
    for (const auto& f : figures) {
      ordered_json e;
      e["name"] = f.name;
      e["value"] = f.value;
      e["report"] = f.report ? ordered_json(*f.report) : ordered_json(nullptr);
      e["description"] = f.description;
      j.push_back(e);
    }
    fmt::print("{}\n", j.dump(2));
    return kOk;
  }
  fmt::print("{}: error figures of the report's chapter 3 (spec subreflector.md §3-5)\n", s.name());
  fmt::print("{:<38} {:>14} {:>12}  {}\n", "figure", "computed", "report", "what");
  for (const auto& f : figures)
    fmt::print("{:<38} {:>14.6g} {:>12}  {}\n", f.name, f.value,
               f.report ? fmt::format("{:.6g}", *f.report) : "-", f.description);
  return kOk;
}

}  // namespace

void add_subreflector_commands(CLI::App& app, Action& action) {
  CLI::App* sub =
      app.add_subcommand("subreflector", "Kinematics of the subreflector (Medicina preset by default)");
  sub->require_subcommand(1);

  {
    auto o = std::make_shared<InverseOptions>();
    CLI::App* c = sub->add_subcommand("inverse", "Pose of the mirror → actuator readings [mm]");
    c->add_option("--x-mm", o->x_mm, "x of O, East [mm]")->required();
    c->add_option("--y-mm", o->y_mm, "y of O, South [mm]")->required();
    c->add_option("--z-mm", o->z_mm, "z of O, towards the primary [mm]")->required();
    c->add_option("--theta-x-deg", o->theta_x_deg, "right-hand rotation about +x [deg]")->required();
    c->add_option("--theta-y-deg", o->theta_y_deg, "right-hand rotation about +y [deg]")->required();
    c->add_option("--theta-z-deg", o->theta_z_deg, "right-hand rotation about +z [deg] (hexapods only)");
    c->add_option("--model", o->model, "linear (report §3) or exact (mechanism as built)")
        ->check(CLI::IsMember({"linear", "exact"}))
        ->capture_default_str();
    c->add_option("--pivot", o->pivot, "angles about O (origin) or about the primary focus (focus)")
        ->check(CLI::IsMember({"origin", "focus"}))
        ->capture_default_str();
    c->add_flag("--json", o->json, "print JSON (keys <actuator>_mm)");
    add_config_option(c, o->config);
    c->callback([o, &action] { action = [o] { return run_inverse(*o); }; });
  }
  {
    auto o = std::make_shared<ForwardOptions>();
    auto values = std::make_shared<std::map<std::string, double>>();
    CLI::App* c = sub->add_subcommand("forward", "Actuator readings [mm] → pose of the mirror");
    for (const char* name : {"AX", "AY", "AZ1", "AZ2", "AZ3"}) {
      std::string flag = std::string("--") + name + "-mm";
      for (auto& ch : flag) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
      c->add_option_function<double>(
          flag, [values, n = std::string(name)](double v) { (*values)[n] = v; },
          fmt::format("reading of {} [mm]", name));
    }
    c->add_option("--strokes-mm", o->strokes_mm, "all readings in actuator order [mm] (any configuration)")
        ->delimiter(',');
    c->add_option("--model", o->model, "linear (report §3) or exact (mechanism as built)")
        ->check(CLI::IsMember({"linear", "exact"}))
        ->capture_default_str();
    c->add_option("--tolerance-mm", o->tolerance_mm, "exact model: largest stroke residual [mm]")
        ->capture_default_str();
    c->add_option("--max-iterations", o->max_iterations, "exact model: most Newton steps")
        ->capture_default_str();
    c->add_flag("--json", o->json,
                "print JSON (keys x_mm … theta_y_deg, iterations, residual_mm, converged)");
    add_config_option(c, o->config);
    c->callback([o, values, &action] {
      o->named = *values;
      action = [o] { return run_forward(*o); };
    });
  }
  {
    auto o = std::make_shared<FeedTableCliOptions>();
    CLI::App* c =
        sub->add_subcommand("feed-table", "Tables 1 and 2 of the report: pointing vertex-room feeds");
    c->add_option("--theta-deg", o->theta_deg, "angular radius Θ of the feed circle [deg]")
        ->capture_default_str();
    c->add_option("--step-deg", o->step_deg, "step of the feed's polar angle [deg]")->capture_default_str();
    auto* csv = c->add_flag("--csv", o->csv, "print CSV, one row per feed, unit-named columns");
    auto* json = c->add_flag("--json", o->json, "print JSON");
    csv->excludes(json);
    add_config_option(c, o->config);
    c->callback([o, &action] { action = [o] { return run_feed_table(*o); }; });
  }
  {
    auto config = std::make_shared<std::string>();
    auto json = std::make_shared<bool>(false);
    CLI::App* c =
        sub->add_subcommand("errors", "The report's error figures (spec §3-5), computed and as printed");
    c->add_flag("--json", *json, "print JSON: [{name, value, report, description}]");
    add_config_option(c, *config);
    c->callback([config, json, &action] { action = [config, json] { return run_errors(*config, *json); }; });
  }
}

void add_summary_command(CLI::App& app, Action& action) {
  auto config = std::make_shared<std::string>();
  CLI::App* c = app.add_subcommand("summary",
                                   "The main job on the built-in presets: the Medicina subreflector's "
                                   "feed tables and error figures, the RPA over the sky, the drive checks, "
                                   "the operations");
  add_config_option(c, *config);
  c->callback([config, &action] {
    action = [config] {
      FeedTableCliOptions o;
      o.config = *config;
      const int rc = run_feed_table(o);
      if (rc != kOk) return rc;
      fmt::print("\n");
      const int rc2 = run_errors(*config, false);
      if (rc2 != kOk) return rc2;
      fmt::print("\n");
      const int rc3 = xy_summary();
      if (rc3 != kOk) return rc3;
      fmt::print("\n");
      const int rc4 = drives_summary();
      if (rc4 != kOk) return rc4;
      fmt::print("\n");
      return operations_summary();
    };
  });
}

}  // namespace dishmotion::cli
