#pragma once
/// @file
/// A closed interval of admissible values, and the check that names the value and the limit when it fails.

#include <cmath>
#include <cstddef>
#include <string_view>

#include "dishmotion/core/units.hpp"

namespace dishmotion {

/// Closed interval [lower, upper] in SI units. Invariant: lower <= upper, both finite.
struct Range {
  double lower = 0.0;
  double upper = 0.0;

  constexpr bool contains(double v) const { return v >= lower && v <= upper; }
};

namespace detail {
// The failure paths, out of line: they build the message. The checks below are inline, so that a value within
// its limit costs a comparison (they run on every kinematic call).
[[noreturn]] void fail_finite(std::string_view name, double value);
[[noreturn]] void fail_within(std::string_view name, double value, const Range& range, double display_scale,
                              std::string_view unit, std::string_view what);
}  // namespace detail

/// Throws InputError if `value` is not finite: "<name> = nan: not a finite number".
inline void require_finite(std::string_view name, double value) {
  if (!std::isfinite(value)) [[unlikely]]
    detail::fail_finite(name, value);
}

/// Throws LimitError if `value` (SI) is outside `range`; the message shows both in the unit of the edge, for
/// example "AZ1 = 184.205 mm is outside its stroke limit [-125, 125] mm". `what` names the limit ("stroke
/// limit", "virtual-axis limit"). A NaN is reported as an InputError by require_finite's message.
inline void require_within(std::string_view name, double value, const Range& range, units::Quantity quantity,
                           std::string_view what) {
  if (!range.contains(value)) [[unlikely]]  // also a NaN
    detail::fail_within(name, value, range, units::to_display(quantity, 1.0), units::display_unit(quantity),
                        what);
}

/// The same for any quantity: shown as value·display_scale in `unit` (for example 0.01, "hPa" for a
/// pressure in Pa; 1, "" for a number without unit).
inline void require_within(std::string_view name, double value, const Range& range, double display_scale,
                           std::string_view unit, std::string_view what) {
  if (!range.contains(value)) [[unlikely]]
    detail::fail_within(name, value, range, display_scale, unit, what);
}

/// A count derived from input (a span over a step, a circle over an angle step), checked before anything is
/// computed or allocated, so that no step hangs the caller or fills its memory: InputError "<what>: <count>
/// (<how>) must lie in [1, <max>]" unless 1 ≤ count ≤ max (a NaN or infinite count included). Returns the
/// count, rounded down when it is not whole.
std::size_t checked_count(std::string_view what, double count, std::size_t max, std::string_view how);

}  // namespace dishmotion
