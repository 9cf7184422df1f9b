#pragma once
/// @file
/// The error figures of the report's chapter 3 (spec subreflector.md §3–5), computed from a configured
/// subreflector and set beside the report's printed values. Each figure is given in the unit its name ends
/// with (mm, deg, per_mm2, or none), the units in which the report prints it.

#include <optional>
#include <string>
#include <vector>

#include "dishmotion/subreflector/subreflector.hpp"

namespace dishmotion::subreflector {

struct Figure {
  std::string name;              ///< key, ending with its unit, e.g. "arc_y_mm"
  std::string description;       ///< what it is, with the report section
  double value = 0.0;            ///< computed, in the unit of the name
  std::optional<double> report;  ///< the report's printed value, in the same unit, where it gives one
};

/// The figures, computed for `s` (which must have a linear model): the §3.4 arc, the §3.5 pivot and
/// feed-circle figures, the determinant of §3.3, the drift of the report's rounded coefficients, and how far
/// the exact model departs from the linear one.
std::vector<Figure> section5_figures(const Subreflector& s);

}  // namespace dishmotion::subreflector
