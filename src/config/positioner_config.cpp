#include "dishmotion/config/positioner_config.hpp"

#include "../core/text_file.hpp"
#include "dishmotion/core/units.hpp"
#include "toml_reader.hpp"

namespace dishmotion::config {
namespace {

using detail::TableReader;

// A positive number.
double positive(TableReader& r, std::string_view key) {
  const double v = r.number(key);
  if (!(v > 0)) r.fail_at(*r.node(key), fmt::format("'{}' = {}: must be > 0", r.where(key), v));
  return v;
}

// `key = { NAME = mm, … }` as (name, metres) in file order.
std::vector<std::pair<std::string, double>> positions_mm(TableReader& r, std::string_view key) {
  const toml::table& t = r.table(key);
  TableReader p(t, r.where(key), r.source());
  std::vector<std::pair<std::string, double>> out;
  std::vector<std::string> names;
  for (auto&& [k, v] : t) names.emplace_back(k.str());
  for (const std::string& n : names) out.emplace_back(n, units::mm_to_m(p.number(n)));
  return out;
}

}  // namespace

operations::PositionerDescription parse_positioner(std::string_view text, std::string_view source) {
  const std::string src(source);
  const toml::table root = detail::parse_or_throw(text, source);
  TableReader top(root, "", src);
  operations::PositionerDescription d;
  d.origin.file = src;
  d.origin.add("", 1);
  d.name = top.string("name");
  d.source = top.optional_string("source").value_or("");
  d.position_tolerance = units::mm_to_m(positive(top, "position_tolerance_mm"));
  d.settle_time = top.number("settle_s");
  if (!(d.settle_time >= 0)) top.fail_at(*top.node("settle_s"), "'settle_s' must be >= 0");
  d.control_period = positive(top, "control_period_s");
  d.track_interval = positive(top, "track_interval_s");
  int index = 0;
  for (const toml::table* t : top.tables("axis")) {
    TableReader r(*t, fmt::format("axis[{}]", ++index), src);
    operations::Axis a;
    a.name = r.string("name");
    d.origin.add("axis:" + a.name, r.line());
    a.drive = r.string("drive");
    const auto stroke = r.numbers("stroke_mm", 2);
    if (!(stroke[0] < stroke[1]))
      r.fail_at(*r.node("stroke_mm"),
                fmt::format("'{}' must be [lower, upper] with lower < upper", r.where("stroke_mm")));
    a.stroke = Range{units::mm_to_m(stroke[0]), units::mm_to_m(stroke[1])};
    const auto speed = r.numbers("speed_mm_s", 2);
    if (!(speed[0] >= 0 && speed[1] > speed[0]))
      r.fail_at(*r.node("speed_mm_s"),
                fmt::format("'{}' must be [min, max] with 0 <= min < max", r.where("speed_mm_s")));
    a.min_speed = units::mm_to_m(speed[0]);
    a.limits.velocity = units::mm_to_m(speed[1]);
    a.limits.acceleration = units::mm_to_m(positive(r, "acceleration_mm_s2"));
    a.limits.jerk = units::mm_to_m(positive(r, "jerk_mm_s3"));
    r.finish({"name", "drive", "stroke_mm", "speed_mm_s", "acceleration_mm_s2", "jerk_mm_s3"});
    d.axes.push_back(a);
  }
  if (d.axes.empty()) top.missing("axis", "at least one [[axis]]");
  if (top.node("focus_change") != nullptr) {  // a subreflector positioner's (an XY mount has none)
    TableReader f(top.table("focus_change"), "focus_change", src);
    d.has_focus_change = true;
    d.origin.add("focus_change", f.line());
    d.focus_change.subreflector_park = positions_mm(f, "subreflector_park_mm");
    d.focus_change.receiver_park = positions_mm(f, "receiver_park_mm");
    d.focus_change.zp_retracted = units::mm_to_m(f.number("zp_retracted_mm"));
    d.focus_change.ay_clear = units::mm_to_m(f.number("ay_clear_mm"));
    d.focus_change.interlock_tolerance = units::mm_to_m(positive(f, "interlock_tolerance_mm"));
    f.finish({"subreflector_park_mm", "receiver_park_mm", "zp_retracted_mm", "ay_clear_mm",
              "interlock_tolerance_mm"});
  }
  top.finish({"name", "source", "position_tolerance_mm", "settle_s", "control_period_s", "track_interval_s",
              "axis", "focus_change"});
  return d;
}

operations::PositionerDescription load_positioner_file(const std::string& path) {
  return parse_positioner(dishmotion::detail::read_text_file(path, "positioner configuration"), path);
}

}  // namespace dishmotion::config
