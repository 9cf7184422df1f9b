#include "dishmotion/config/xy_config.hpp"

#include "../core/text_file.hpp"
#include "dishmotion/core/units.hpp"
#include "toml_reader.hpp"

namespace dishmotion::config {
namespace {

using detail::parse_or_throw;
using detail::TableReader;

double positive(TableReader& r, std::string_view key) {
  const toml::node* n = r.node(key);
  const double v = r.number(key);
  if (!(v > 0)) r.fail_at(*n, fmt::format("'{}' = {}: must be > 0", r.where(key), v));
  return v;
}

struct Axis {
  xy::TriangleParameters triangle;
  Range stroke;
  double max_speed;
};

Axis axis_of(TableReader& r) {
  Axis a;
  a.triangle.a = units::in_to_m(positive(r, "a_in"));
  a.triangle.b = units::in_to_m(positive(r, "b_in"));
  a.triangle.C = r.number("C_rad");
  const toml::node* mn = r.node("m_in");
  const double m = r.number("m_in");
  if (!(m >= 0)) r.fail_at(*mn, fmt::format("'{}' = {}: must be >= 0", r.where("m_in"), m));
  a.triangle.m = units::in_to_m(m);
  const toml::node* sn = r.node("stroke_in");
  const auto s = r.numbers("stroke_in", 2);
  if (!(s[0] <= s[1])) r.fail_at(*sn, fmt::format("'{}': lower must not exceed upper", r.where("stroke_in")));
  a.stroke = Range{units::in_to_m(s[0]), units::in_to_m(s[1])};
  a.max_speed = units::in_to_m(positive(r, "max_speed_in_s"));
  r.finish({"a_in", "b_in", "C_rad", "m_in", "stroke_in", "max_speed_in_s"});
  return a;
}

int sign_of(TableReader& r, std::string_view key) {
  const toml::node* n = r.node(key);
  if (!n) return 1;
  const double v = r.number(key);
  if (v != 1 && v != -1) r.fail_at(*n, fmt::format("'{}' = {}: must be 1 or -1", r.where(key), v));
  return static_cast<int>(v);
}

}  // namespace

xy::XyMountDescription parse_xy_mount(std::string_view text, std::string_view source) {
  const std::string src(source);
  const toml::table root = parse_or_throw(text, source);
  TableReader top(root, "", src);
  xy::XyMountDescription d;
  d.origin.file = src;
  d.origin.add("", 1);
  d.name = top.string("name");
  d.source = top.optional_string("source").value_or("");
  const toml::node* on = top.node("orientation");
  const std::string o = top.string("orientation");
  if (o == "XYEW")
    d.orientation = xy::Orientation::kEastWest;
  else if (o == "XYNS")
    d.orientation = xy::Orientation::kNorthSouth;
  else
    top.fail_at(*on, fmt::format("'orientation' = \"{}\": must be \"XYEW\" or \"XYNS\"", o));
  d.alpha_sign = sign_of(top, "alpha_sign");
  d.beta_sign = sign_of(top, "beta_sign");
  {
    TableReader r(top.table("x_axis"), "x_axis", src);
    d.origin.add("axis:x", r.line());
    const Axis a = axis_of(r);
    d.lower = a.triangle;
    d.x_stroke = a.stroke;
    d.max_speed_x = a.max_speed;
  }
  {
    TableReader r(top.table("y_axis"), "y_axis", src);
    d.origin.add("axis:y", r.line());
    const Axis a = axis_of(r);
    d.upper = a.triangle;
    d.y_stroke = a.stroke;
    d.max_speed_y = a.max_speed;
  }
  {
    TableReader r(top.table("limits"), "limits", src);
    d.origin.add("limits", r.line());
    const toml::node* en = r.node("elevation_limit_deg");
    const double el = r.number("elevation_limit_deg");
    if (el < 0 || el > 90)
      r.fail_at(*en, fmt::format("'limits.elevation_limit_deg' = {}: must lie in [0, 90]", el));
    d.elevation_limit = units::deg_to_rad(el);
    const toml::node* kn = r.node("keyhole_warning_deg");
    const double kw = r.number("keyhole_warning_deg");
    if (kw < 0 || kw > 90)
      r.fail_at(*kn, fmt::format("'limits.keyhole_warning_deg' = {}: must lie in [0, 90]", kw));
    d.keyhole_warning = units::deg_to_rad(kw);
    r.finish({"elevation_limit_deg", "keyhole_warning_deg"});
  }
  top.finish({"name", "source", "orientation", "alpha_sign", "beta_sign", "x_axis", "y_axis", "limits"});
  (void)xy::XyMount(d);  // the triangles' geometry, at the line of their axis (d.origin)
  return d;
}

xy::XyMountDescription load_xy_mount_file(const std::string& path) {
  return parse_xy_mount(dishmotion::detail::read_text_file(path, "configuration file"), path);
}

std::vector<sky::Site> parse_sites(std::string_view text, std::string_view source) {
  const std::string src(source);
  const toml::table root = parse_or_throw(text, source);
  TableReader top(root, "", src);
  std::vector<sky::Site> out;
  int index = 0;
  for (const toml::table* t : top.tables("site")) {
    TableReader r(*t, fmt::format("site[{}]", ++index), src);
    sky::Site s;
    s.name = r.string("name");
    (void)r.optional_string("description");
    const toml::node* ln = r.node("latitude_deg");
    const double lat = r.number("latitude_deg");
    if (lat < -90 || lat > 90)
      r.fail_at(*ln, fmt::format("'{}' = {}: must lie in [-90, 90]", r.where("latitude_deg"), lat));
    s.latitude = units::deg_to_rad(lat);
    s.longitude = units::deg_to_rad(r.number("longitude_deg"));
    s.height = r.number("height_m");
    r.finish({"name", "description", "latitude_deg", "longitude_deg", "height_m"});
    out.push_back(s);
  }
  top.finish({"site"});
  return out;
}

}  // namespace dishmotion::config
