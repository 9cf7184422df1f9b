#pragma once
// Strict reading of TOML tables: every key is accounted for, every error carries "<source>:<line>:".
// Internal to the library (not installed).

#include <fmt/format.h>

#include <toml++/toml.h>
#include <optional>
#include <set>
#include <string>
#include <string_view>
#include <vector>

#include "../core/text_file.hpp"
#include "dishmotion/core/error.hpp"

namespace dishmotion::config::detail {

/// The physical range of a configuration key, in the key's own unit: what any mechanism of this kind can
/// have (a 100 m mechanism, a 1 MN force, a 1000 K winding), not what a good design has. Every number read
/// is checked against it, so that no 1e308 or negative radius reaches a model. `open_lower`: the lower bound
/// itself is excluded (a length that must be > 0).
struct KeyRange {
  std::string_view key;  ///< an exact key, or a suffix starting with '_'
  double lower, upper;
  bool open_lower;
  std::string_view unit;
};

// Exact keys first (they override their suffix), then suffixes; the first match wins.
inline constexpr KeyRange kKeyRanges[] = {
    {"radius_mm", 0, 1e5, true, "mm"},
    {"focus_distance_mm", 0, 1e5, true, "mm"},
    {"vertex_circle_distance_mm", 0, 1e5, true, "mm"},
    {"triangle_height_mm", 0, 1e5, true, "mm"},
    {"length_mm", 0, 1e5, true, "mm"},
    {"lead_mm", 0, 1e3, true, "mm"},
    {"switch_gap_mm", 0, 1e4, true, "mm"},
    {"position_tolerance_mm", 0, 1e3, true, "mm"},
    {"inclination_deg", 0, 90, false, "deg"},
    {"y_inclination_deg", -90, 90, false, "deg"},
    {"latitude_deg", -90, 90, false, "deg"},
    {"longitude_deg", -360, 360, false, "deg"},
    {"elevation_limit_deg", 0, 90, false, "deg"},
    {"keyhole_warning_deg", 0, 90, false, "deg"},
    {"elevation_range_deg", 0, 90, false, "deg"},
    {"height_m", -500, 1e4, false, "m"},
    {"encoder_counts_per_rev", 1, 1e9, false, "counts"},
    {"max_inertia_ratio", 0, 1e6, true, "1"},
    {"ratio", 0, 1e6, true, "1"},
    {"efficiency", 0, 1, true, "1"},
    {"reverse_efficiency", -1, 1, false, "1"},
    {"gravity_sin", -1, 1, false, "1"},
    {"gravity_cos", -1, 1, false, "1"},
    {"viscosity_exponent", 0, 10, false, "1"},
    {"mass_kg", 0, 1e6, false, "kg"},
    {"external_force_n", -1e7, 1e7, false, "N"},
    {"torque_constant_nm_per_a", 0, 1e3, true, "N·m/A"},
    {"back_emf_constant_v_s_per_rad", 0, 1e3, true, "V·s/rad"},
    {"resistance_ohm", 0, 1e4, false, "Ω"},
    {"inductance_mh", 0, 1e5, false, "mH"},
    {"continuous_torque_nm", 0, 1e6, true, "N·m"},
    {"peak_torque_nm", 0, 1e6, true, "N·m"},
    {"continuous_current_a", 0, 1e4, true, "A"},
    {"peak_current_a", 0, 1e4, true, "A"},
    {"bus_voltage_v", 0, 1e5, true, "V"},
    {"max_speed_rpm", 0, 1e6, true, "rpm"},
    {"rated_temperature_rise_k", 0, 1000, true, "K"},
    {"thermal_time_constant_min", 0, 1e5, true, "min"},
    {"rated_ambient_c", -100, 200, false, "°C"},
    {"max_winding_temperature_c", -100, 1000, false, "°C"},
    {"oil_temperature_c", -100, 300, false, "°C"},
    {"c0_nm", 0, 1e6, false, "N·m"},
    {"c1_nm_per_krpm", 0, 1e6, false, "N·m/krpm"},
    {"c2_nm_per_krpm2", 0, 1e6, false, "N·m/krpm²"},
    {"reaction_time_ms", 0, 1e5, false, "ms"},
    {"control_period_s", 0, 10, true, "s"},
    {"track_interval_s", 0, 3600, true, "s"},
    {"settle_s", 0, 3600, false, "s"},
    {"dwell_s", 0, 1e6, false, "s"},
    {"C_rad", -7, 7, false, "rad"},
    {"_mm_s3", 0, 1e9, false, "mm/s³"},
    {"_mm_s2", 0, 1e7, false, "mm/s²"},
    {"_mm_s", 0, 1e5, false, "mm/s"},
    {"_in_s", 0, 4e3, false, "in/s"},
    {"_kg_cm2", 0, 1e8, false, "kg·cm²"},
    {"_mm", -1e5, 1e5, false, "mm"},  // 100 m either way
    {"_in", -4e3, 4e3, false, "in"},
    {"_deg", -360, 360, false, "deg"},
    {"_rad", -7, 7, false, "rad"},
};
/// Any other number (a dimensionless coordinate, a polynomial coefficient).
inline constexpr KeyRange kAnyNumber{"", -1e9, 1e9, false, ""};

inline const KeyRange& key_range(std::string_view key) {
  for (const KeyRange& k : kKeyRanges)
    if (k.key == key) return k;
  for (const KeyRange& k : kKeyRanges)
    if (k.key.starts_with('_') && key.ends_with(k.key)) return k;
  return kAnyNumber;
}

/// Parses TOML text; a syntax error is a ConfigError "<source>:<line>: <what>".
inline toml::table parse_or_throw(std::string_view text, std::string_view source) {
  dishmotion::detail::check_utf8(text, source);
  try {
    return toml::parse(text, source);
  } catch (const toml::parse_error& e) {
    const int line = static_cast<int>(e.source().begin.line);
    throw ConfigError(fmt::format("{}:{}: {}", source, line, e.description()), std::string(source), line);
  }
}

/// Line of a node, or 0 when toml++ does not know it.
inline int line_of(const toml::node& n) { return static_cast<int>(n.source().begin.line); }

/// A view of one table that records which keys were read; finish() rejects the others.
class TableReader {
 public:
  TableReader(const toml::table& table, std::string path, std::string source)
      : t_(table), path_(std::move(path)), source_(std::move(source)) {}

  [[noreturn]] void fail(int line, const std::string& message) const {
    throw ConfigError(fmt::format("{}:{}: {}", source_, line, message), source_, line);
  }
  [[noreturn]] void fail_at(const toml::node& n, const std::string& message) const {
    fail(line_of(n), message);
  }
  int line() const { return line_of(t_); }
  const std::string& path() const { return path_; }
  const std::string& source() const { return source_; }
  std::string where(std::string_view key) const {
    return path_.empty() ? std::string(key) : path_ + "." + std::string(key);
  }

  bool has(std::string_view key) const { return t_.contains(key); }
  const toml::node* node(std::string_view key) {
    used_.insert(std::string(key));
    return t_.get(key);
  }

  /// A finite number (integer or float), or nullopt when absent.
  std::optional<double> optional_number(std::string_view key) {
    const toml::node* n = node(key);
    if (!n) return std::nullopt;
    return as_number(*n, where(key));
  }
  double number(std::string_view key) {
    if (auto v = optional_number(key)) return *v;
    missing(key, "a number");
  }
  std::optional<bool> optional_bool(std::string_view key) {
    const toml::node* n = node(key);
    if (!n) return std::nullopt;
    if (!n->is_boolean()) fail_at(*n, fmt::format("'{}' must be true or false", where(key)));
    return *n->value<bool>();
  }
  std::optional<std::string> optional_string(std::string_view key) {
    const toml::node* n = node(key);
    if (!n) return std::nullopt;
    if (!n->is_string()) fail_at(*n, fmt::format("'{}' must be a string", where(key)));
    return std::string(*n->value<std::string_view>());
  }
  std::string string(std::string_view key) {
    if (auto v = optional_string(key)) return *v;
    missing(key, "a string");
  }
  /// An array of exactly `count` finite numbers (count < 0: any length).
  std::optional<std::vector<double>> optional_numbers(std::string_view key, int count) {
    const toml::node* n = node(key);
    if (!n) return std::nullopt;
    const toml::array* a = n->as_array();
    if (!a) fail_at(*n, fmt::format("'{}' must be an array of {} numbers", where(key), count));
    if (count >= 0 && static_cast<int>(a->size()) != count)
      fail_at(*n, fmt::format("'{}' must have {} numbers, it has {}", where(key), count, a->size()));
    std::vector<double> out;
    for (const toml::node& e : *a) out.push_back(as_number(e, where(key)));
    return out;
  }
  std::vector<double> numbers(std::string_view key, int count) {
    if (auto v = optional_numbers(key, count)) return *v;
    missing(key, fmt::format("an array of {} numbers", count));
  }
  std::vector<std::string> strings(std::string_view key) {
    const toml::node* n = node(key);
    if (!n) missing(key, "an array of strings");
    const toml::array* a = n->as_array();
    if (!a) fail_at(*n, fmt::format("'{}' must be an array of strings", where(key)));
    std::vector<std::string> out;
    for (const toml::node& e : *a) {
      if (!e.is_string()) fail_at(e, fmt::format("'{}' must contain strings only", where(key)));
      out.emplace_back(*e.value<std::string_view>());
    }
    return out;
  }
  const toml::table* optional_table(std::string_view key) {
    const toml::node* n = node(key);
    if (!n) return nullptr;
    if (!n->is_table()) fail_at(*n, fmt::format("'{}' must be a table", where(key)));
    return n->as_table();
  }
  const toml::table& table(std::string_view key) {
    if (const toml::table* t = optional_table(key)) return *t;
    missing(key, "a table");
  }
  /// An array of tables ([[key]]); empty when absent.
  std::vector<const toml::table*> tables(std::string_view key) {
    std::vector<const toml::table*> out;
    const toml::node* n = node(key);
    if (!n) return out;
    const toml::array* a = n->as_array();
    if (!a) fail_at(*n, fmt::format("'{}' must be an array of tables ([[{}]])", where(key), where(key)));
    for (const toml::node& e : *a) {
      if (!e.is_table()) fail_at(e, fmt::format("'{}' must contain tables only", where(key)));
      out.push_back(e.as_table());
    }
    return out;
  }

  /// Rejects every key that was not read, suggesting the expected key with the same stem (unit mistakes).
  void finish(const std::vector<std::string_view>& expected) const {
    for (auto&& [k, v] : t_) {
      const std::string key(k.str());
      if (used_.count(key)) continue;
      std::string hint;
      const std::string stem = key.substr(0, key.rfind('_'));
      for (std::string_view e : expected) {
        const std::string es(e);
        if (es != key && es.substr(0, es.rfind('_')) == stem) {
          hint = fmt::format("; did you mean '{}'? (units are part of the key: {})", es, unit_note(es));
          break;
        }
      }
      if (hint.empty() && !expected.empty())
        hint = fmt::format("; expected one of: {}", fmt::join(expected, ", "));
      fail(static_cast<int>(k.source().begin.line ? k.source().begin.line : v.source().begin.line),
           fmt::format("unknown key '{}'{}", where(key), hint));
    }
  }

  [[noreturn]] void missing(std::string_view key, const std::string& what) const {
    // A key of the same stem with another unit is the likelier mistake: say so, at its line.
    const std::string wanted(key);
    const std::string stem = wanted.substr(0, wanted.rfind('_'));
    for (auto&& [k, v] : t_) {
      const std::string have(k.str());
      if (have != wanted && have.substr(0, have.rfind('_')) == stem)
        fail(static_cast<int>(k.source().begin.line ? k.source().begin.line : v.source().begin.line),
             fmt::format("unknown key '{}'; did you mean '{}'? (units are part of the key: {})", where(have),
                         wanted, unit_note(wanted)));
    }
    fail(line(), fmt::format("missing key '{}' ({}) in {}", where(key), what,
                             path_.empty() ? std::string("the top level") : "[" + path_ + "]"));
  }

 private:
  static std::string unit_note(const std::string& key) {
    if (key.ends_with("_mm")) return "lengths in mm";
    if (key.ends_with("_deg")) return "angles in deg";
    return "see docs/configuration.md";
  }
  double as_number(const toml::node& n, const std::string& name) const {
    if (!n.is_number()) fail_at(n, fmt::format("'{}' must be a number", name));
    const double v = *n.value<double>();
    if (!std::isfinite(v)) fail_at(n, fmt::format("'{}' = {}: not a finite number", name, v));
    const std::string_view key = std::string_view(name).substr(name.rfind('.') + 1);
    const KeyRange& k = key_range(key);
    if (v > k.upper || v < k.lower || (k.open_lower && v == k.lower))
      fail_at(n, fmt::format("'{}' = {}: outside the physical range {}{:g}, {:g}]{}{}", name, v,
                             k.open_lower ? "(" : "[", k.lower, k.upper, k.unit == "1" ? "" : " ",
                             k.unit == "1" ? "" : k.unit));
    return v;
  }

  const toml::table& t_;
  std::string path_;
  std::string source_;
  std::set<std::string> used_;
};

}  // namespace dishmotion::config::detail
