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

#include "dishmotion/core/error.hpp"

namespace dishmotion::config::detail {

/// Parses TOML text; a syntax error is a ConfigError "<source>:<line>: <what>".
inline toml::table parse_or_throw(std::string_view text, std::string_view source) {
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
    return v;
  }

  const toml::table& t_;
  std::string path_;
  std::string source_;
  std::set<std::string> used_;
};

}  // namespace dishmotion::config::detail
