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
  require_finite(name, value);
  if (range.contains(value)) return;
  const char* unit = units::display_unit(quantity);
  throw LimitError(
      fmt::format("{} = {:.6g} {} is outside its {} [{:.6g}, {:.6g}] {}", name,
                  units::to_display(quantity, value), unit, what, units::to_display(quantity, range.lower),
                  units::to_display(quantity, range.upper), unit),
      std::string(name), value, range.lower, range.upper);
}

}  // namespace dishmotion
