// Units (the one place, as in C++: core/units.hpp) and ranges.

#include <fmt/format.h>

#include "bindings.hpp"
#include "dishmotion/core/range.hpp"
#include "dishmotion/core/units.hpp"

namespace dishmotion::python {

void bind_core(py::module_& m) {
  py::class_<Range>(m, "Range", "A closed interval [lower, upper] in SI units.")
      .def(py::init([](double lo, double hi) {
             return Range{lo, hi};
           }),
           py::arg("lower"), py::arg("upper"))
      .def_readwrite("lower", &Range::lower)
      .def_readwrite("upper", &Range::upper)
      .def("contains", &Range::contains)
      .def("__repr__",
           [](const Range& r) { return fmt::format("Range({:.10g}, {:.10g})", r.lower, r.upper); });

  py::module_ u =
      m.def_submodule("units", "Conversions at the edges (the library is SI and radians inside).");
  u.attr("METRE_PER_MM") = units::kMetrePerMillimetre;
  u.attr("METRE_PER_INCH") = units::kMetrePerInch;
  u.attr("RADIAN_PER_DEGREE") = units::kRadianPerDegree;
  u.def("mm_to_m", py::vectorize(units::mm_to_m), "millimetres → metres");
  u.def("m_to_mm", py::vectorize(units::m_to_mm), "metres → millimetres");
  u.def("in_to_m", py::vectorize(units::in_to_m), "inches → metres");
  u.def("m_to_in", py::vectorize(units::m_to_in), "metres → inches");
  u.def("deg_to_rad", py::vectorize(units::deg_to_rad), "degrees → radians");
  u.def("rad_to_deg", py::vectorize(units::rad_to_deg), "radians → degrees");
  u.def("celsius_to_kelvin", py::vectorize(units::celsius_to_kelvin), "°C → K");
  u.def("kelvin_to_celsius", py::vectorize(units::kelvin_to_celsius), "K → °C");
}

}  // namespace dishmotion::python
