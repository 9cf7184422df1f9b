#include "dishmotion/config/subreflector_config.hpp"

#include <cmath>

#include "../core/text_file.hpp"
#include "dishmotion/core/units.hpp"
#include "toml_reader.hpp"

namespace dishmotion::config {
namespace {

using detail::TableReader;
using subreflector::Dof;
using units::deg_to_rad;
using units::mm_to_m;

Eigen::Vector3d vec(const std::vector<double>& v) { return {v[0], v[1], v[2]}; }
Eigen::Vector3d vec_mm(const std::vector<double>& v) { return vec(v) * units::kMetrePerMillimetre; }

// A range [lower, upper] from a two-number array, converted by `to_si`.
Range range_of(TableReader& r, std::string_view key, double (*to_si)(double)) {
  const toml::node* n = r.node(key);
  if (!n) r.missing(key, "[lower, upper]");
  const toml::array* a = n->as_array();
  if (!a || a->size() != 2 || !(*a)[0].is_number() || !(*a)[1].is_number())
    r.fail_at(*n, fmt::format("'{}' must be [lower, upper], two numbers", r.where(key)));
  const double lo = *(*a)[0].value<double>(), hi = *(*a)[1].value<double>();
  if (!std::isfinite(lo) || !std::isfinite(hi) || lo > hi)
    r.fail_at(*n, fmt::format("'{}' = [{}, {}]: must be finite with lower <= upper", r.where(key), lo, hi));
  return Range{to_si(lo), to_si(hi)};
}

// A point given as `<key>_mm = [x, y, z]` or `<key>_polar = { radius_mm, angle_deg, z_mm }`.
std::optional<Eigen::Vector3d> point_of(TableReader& r, const std::string& key) {
  const bool cart = r.has(key + "_mm"), polar = r.has(key + "_polar");
  if (cart && polar)
    r.fail(r.line(), fmt::format("'{}': give either {}_mm or {}_polar, not both", r.path(), key, key));
  if (cart) return vec_mm(r.numbers(key + "_mm", 3));
  if (!polar) return std::nullopt;
  const toml::table& t = r.table(key + "_polar");
  TableReader p(t, r.where(key + "_polar"), r.source());
  const double radius = mm_to_m(p.number("radius_mm"));
  const double angle = deg_to_rad(p.number("angle_deg"));
  const double z = mm_to_m(p.optional_number("z_mm").value_or(0.0));
  p.finish({"radius_mm", "angle_deg", "z_mm"});
  return Eigen::Vector3d(radius * std::cos(angle), radius * std::sin(angle), z);
}

// A unit direction: `direction = [..]`, optionally inclined by `inclination_deg` towards `inclined_towards`.
Eigen::Vector3d direction_of(TableReader& r) {
  const toml::node* n = r.node("direction");
  if (!n) r.missing("direction", "an array of 3 numbers");
  Eigen::Vector3d d = vec(r.numbers("direction", 3));
  if (!(d.norm() > 0.0)) r.fail_at(*n, fmt::format("'{}' must not be the zero vector", r.where("direction")));
  d.normalize();
  if (auto incl = r.optional_number("inclination_deg")) {
    const toml::node* tn = r.node("inclined_towards");
    if (!tn) r.missing("inclined_towards", "the direction the inclination turns towards");
    Eigen::Vector3d t = vec(r.numbers("inclined_towards", 3));
    if (!(t.norm() > 0.0) || std::abs(t.normalized().dot(d)) > 1e-12)
      r.fail_at(*tn, fmt::format("'{}' must be a non-zero vector perpendicular to 'direction'",
                                 r.where("inclined_towards")));
    t.normalize();
    const double a = deg_to_rad(*incl);
    d = std::cos(a) * d + std::sin(a) * t;
  } else if (r.has("inclined_towards")) {
    r.fail_at(*r.node("inclined_towards"),
              fmt::format("'{}' needs 'inclination_deg'", r.where("inclined_towards")));
  }
  return d;
}

int axis_of(TableReader& r) {
  const toml::node* n = r.node("axis");
  const std::string a = r.string("axis");
  if (a == "x") return 0;
  if (a == "y") return 1;
  if (a == "z") return 2;
  r.fail_at(*n, fmt::format("'{}' = \"{}\": must be \"x\", \"y\" or \"z\"", r.where("axis"), a));
}

subreflector::Actuator actuator_of(TableReader& r, const std::string& name) {
  subreflector::Actuator a;
  a.name = name;
  a.stroke = range_of(r, "stroke_mm", &units::mm_to_m);
  a.home = mm_to_m(r.optional_number("home_mm").value_or(0.0));
  return a;
}

}  // namespace

subreflector::SubreflectorDescription parse_subreflector(std::string_view text, std::string_view source) {
  const std::string src(source);
  const toml::table root = detail::parse_or_throw(text, source);
  subreflector::SubreflectorDescription d;
  TableReader top(root, "", src);
  Origin& origin = d.mechanism.origin;
  origin.file = src;
  origin.add("", 1);
  d.name = top.string("name");
  d.source = top.optional_string("source").value_or("");

  if (const toml::table* lt = top.optional_table("linear_model")) {
    TableReader r(*lt, "linear_model", src);
    origin.add("linear_model", r.line());
    subreflector::LinearModelParameters p;
    const double height = r.number("triangle_height_mm");
    if (!(height > 0))
      r.fail(r.line(), fmt::format("'linear_model.triangle_height_mm' = {}: must be > 0", height));
    p.triangle_height = mm_to_m(height);
    const double incl = r.number("y_inclination_deg");
    if (!(std::abs(incl) < 90))
      r.fail(r.line(), fmt::format("'linear_model.y_inclination_deg' = {}: must lie in (-90, 90)", incl));
    p.y_inclination = deg_to_rad(incl);
    r.finish({"triangle_height_mm", "y_inclination_deg"});
    d.linear = p;
  }
  {
    TableReader r(top.table("pivots"), "pivots", src);
    origin.add("pivots", r.line());
    d.focus_distance = mm_to_m(r.number("focus_distance_mm"));
    d.vertex_circle_distance = mm_to_m(r.number("vertex_circle_distance_mm"));
    r.finish({"focus_distance_mm", "vertex_circle_distance_mm"});
  }

  TableReader mech(top.table("mechanism"), "mechanism", src);
  const toml::node* order = mech.node("rotation_order");
  if (mech.string("rotation_order") != "xyz")
    mech.fail_at(*order,
                 "'mechanism.rotation_order': only \"xyz\" (R = Rx(theta_x)·Ry(theta_y)·Rz(theta_z)) is "
                 "supported");
  d.mechanism.name = d.name;
  d.mechanism.free_rotations = {false, false, false};
  const toml::node* fr = mech.node("free_rotations");
  for (const std::string& s : mech.strings("free_rotations")) {
    if (s == "theta_x")
      d.mechanism.free_rotations[0] = true;
    else if (s == "theta_y")
      d.mechanism.free_rotations[1] = true;
    else if (s == "theta_z")
      d.mechanism.free_rotations[2] = true;
    else
      mech.fail_at(*fr, fmt::format("'mechanism.free_rotations': unknown rotation \"{}\" (theta_x, theta_y, "
                                    "theta_z)",
                                    s));
  }
  int index = 0;
  for (const toml::table* t : mech.tables("stage")) {
    TableReader r(*t, fmt::format("mechanism.stage[{}]", ++index), src);
    subreflector::Stage s;
    s.name = r.string("name");
    origin.add("stage:" + s.name, r.line());
    origin.add("actuator:" + s.name, r.line());
    s.direction = direction_of(r);
    d.actuators.push_back(actuator_of(r, s.name));
    r.finish({"name", "direction", "inclination_deg", "inclined_towards", "stroke_mm", "home_mm"});
    d.mechanism.stages.push_back(std::move(s));
  }
  index = 0;
  for (const toml::table* t : mech.tables("guide")) {
    TableReader r(*t, fmt::format("mechanism.guide[{}]", ++index), src);
    subreflector::Guide g;
    origin.add(fmt::format("guide:{}", index), r.line());
    g.axis = axis_of(r);
    if (r.has("point_mm")) g.point = vec_mm(r.numbers("point_mm", 3));
    r.finish({"axis", "point_mm"});
    d.mechanism.guides.push_back(g);
  }
  index = 0;
  for (const toml::table* t : mech.tables("leg")) {
    TableReader r(*t, fmt::format("mechanism.leg[{}]", ++index), src);
    subreflector::Leg l;
    l.name = r.string("name");
    origin.add("leg:" + l.name, r.line());
    origin.add("actuator:" + l.name, r.line());
    const auto joint = point_of(r, "joint");
    if (!joint) r.missing("joint_mm", "the mirror joint: joint_mm = [x, y, z] or joint_polar = {...}");
    l.joint = *joint;
    if (const auto pivot = point_of(r, "pivot")) {
      if (r.has("length_mm"))
        r.fail(r.line(),
               fmt::format("'{}': give the pivot (pivot_mm / pivot_polar) or length_mm with direction, "
                           "not both",
                           r.path()));
      l.pivot = *pivot;
    } else {
      const toml::node* ln = r.node("length_mm");
      if (!ln)
        r.missing("pivot_mm", "the carriage pivot: pivot_mm, pivot_polar, or length_mm with direction");
      const double len = r.number("length_mm");
      if (!(len > 0)) r.fail_at(*ln, fmt::format("'{}' = {}: must be > 0", r.where("length_mm"), len));
      l.pivot = l.joint - mm_to_m(len) * direction_of(r);
    }
    d.actuators.push_back(actuator_of(r, l.name));
    r.finish({"name", "joint_mm", "joint_polar", "pivot_mm", "pivot_polar", "length_mm", "direction",
              "stroke_mm", "home_mm"});
    d.mechanism.legs.push_back(std::move(l));
  }
  mech.finish({"rotation_order", "free_rotations", "stage", "guide", "leg"});

  {
    TableReader r(top.table("virtual_axes"), "virtual_axes", src);
    origin.add("virtual_axes", r.line());
    std::vector<std::string_view> keys = {"x_mm", "y_mm", "z_mm"};
    for (int i = 0; i < 3; ++i) d.pose_limits[i] = range_of(r, keys[i], &units::mm_to_m);
    const char* angle_keys[3] = {"theta_x_deg", "theta_y_deg", "theta_z_deg"};
    for (int i = 0; i < 3; ++i) {
      keys.push_back(angle_keys[i]);
      if (d.mechanism.free_rotations[i]) {
        d.pose_limits[3 + i] = range_of(r, angle_keys[i], &units::deg_to_rad);
      } else if (const toml::node* n = r.node(angle_keys[i])) {
        r.fail_at(*n, fmt::format("'virtual_axes.{}': theta_{} is not among mechanism.free_rotations",
                                  angle_keys[i], "xyz"[i]));
      }
    }
    r.finish(keys);
  }
  top.finish({"name", "source", "linear_model", "pivots", "mechanism", "virtual_axes"});

  // Model-level consistency (counts, singular layouts, the pivots' sense) is checked by ExactModel and
  // Subreflector, which report it at the file and line of the part (d.mechanism.origin).
  (void)subreflector::Subreflector(d);
  return d;
}

subreflector::SubreflectorDescription load_subreflector_file(const std::string& path) {
  return parse_subreflector(dishmotion::detail::read_text_file(path, "configuration file"), path);
}

}  // namespace dishmotion::config
