#include "dishmotion/core/range.hpp"

#include <fmt/format.h>

#include <cmath>
#include <string>

#include "dishmotion/core/error.hpp"

namespace dishmotion {

namespace detail {

void fail_finite(std::string_view name, double value) {
  throw InputError(fmt::format("{} = {}: not a finite number", name, value));
}

void fail_within(std::string_view name, double value, const Range& range, double scale, std::string_view unit,
                 std::string_view what) {
  if (!std::isfinite(value)) fail_finite(name, value);
  const std::string u = unit.empty() ? std::string() : fmt::format(" {}", unit);
  throw LimitError(fmt::format("{} = {:.6g}{} is outside its {} [{:.6g}, {:.6g}]{}", name, value * scale, u,
                               what, range.lower * scale, range.upper * scale, u),
                   std::string(name), value, range.lower, range.upper);
}

}  // namespace detail

std::size_t checked_count(std::string_view what, double count, std::size_t max, std::string_view how) {
  const double whole = std::floor(count);
  if (!(whole >= 1.0 && whole <= static_cast<double>(max)))  // also a NaN
    throw InputError(fmt::format("{}: {:.6g} ({}) must lie in [1, {}]", what, count, how, max));
  return static_cast<std::size_t>(whole);
}

}  // namespace dishmotion
