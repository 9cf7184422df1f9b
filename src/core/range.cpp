#include "dishmotion/core/range.hpp"

#include <fmt/format.h>

#include <string>

#include "dishmotion/core/error.hpp"

namespace dishmotion {

void require_finite(std::string_view name, double value) {
  if (!std::isfinite(value)) throw InputError(fmt::format("{} = {}: not a finite number", name, value));
}

void require_within(std::string_view name, double value, const Range& range, units::Quantity quantity,
                    std::string_view what) {
  require_within(name, value, range, units::to_display(quantity, 1.0), units::display_unit(quantity), what);
}

void require_within(std::string_view name, double value, const Range& range, double scale,
                    std::string_view unit, std::string_view what) {
  require_finite(name, value);
  if (range.contains(value)) return;
  const std::string u = unit.empty() ? std::string() : fmt::format(" {}", unit);
  throw LimitError(fmt::format("{} = {:.6g}{} is outside its {} [{:.6g}, {:.6g}]{}", name, value * scale, u,
                               what, range.lower * scale, range.upper * scale, u),
                   std::string(name), value, range.lower, range.upper);
}

}  // namespace dishmotion
