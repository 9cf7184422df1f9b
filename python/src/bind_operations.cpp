// Operations: the Medicina positioner and its plans (setup, focus change, beam switch, tracking).

#include <fmt/format.h>

#include "bindings.hpp"
#include "dishmotion/core/units.hpp"
#include "dishmotion/operations/plans.hpp"
#include "dishmotion/presets.hpp"

namespace dishmotion::python {
namespace {

using namespace dishmotion::operations;

py::dict positions(const Positioner& p, const AxisPositions& q) {
  py::dict d;
  for (std::size_t i = 0; i < q.size(); ++i) d[py::str(p.axes()[i].name)] = q[i];
  return d;
}

AxisPositions positions_from(const Positioner& p, const py::dict& d) {
  AxisPositions q = p.rest_at_secondary();
  for (auto [k, v] : d) q[static_cast<std::size_t>(p.axis_index(k.cast<std::string>()))] = v.cast<double>();
  return q;
}

}  // namespace

void bind_operations(py::module_& m) {
  py::module_ o = m.def_submodule("operations", "The positioner's operations (SI units, radians).");
  py::class_<AxisMove>(o, "AxisMove")
      .def_readonly("axis", &AxisMove::axis)
      .def_readonly("start", &AxisMove::from)
      .def_readonly("target", &AxisMove::to)
      .def_readonly("duration", &AxisMove::duration)
      .def_readonly("peak_speed", &AxisMove::peak_speed)
      .def("__repr__", [](const AxisMove& a) {
        return fmt::format("AxisMove({}: {:.6g} → {:.6g} m in {:.4g} s)", a.axis, a.from, a.to, a.duration);
      });
  py::class_<Step>(o, "Step")
      .def_readonly("what", &Step::what)
      .def_readonly("why", &Step::why)
      .def_readonly("moves", &Step::moves)
      .def_readonly("start", &Step::start)
      .def_readonly("duration", &Step::duration)
      .def("__repr__", [](const Step& s) {
        return fmt::format("Step('{}' at {:.4g} s for {:.4g} s; why: {})", s.what, s.start, s.duration,
                           s.why);
      });
  py::class_<MovePlan>(o, "MovePlan")
      .def_readonly("state", &MovePlan::state)
      .def_readonly("receiver", &MovePlan::receiver)
      .def_readonly("elevation", &MovePlan::elevation)
      .def_readonly("steps", &MovePlan::steps)
      .def_readonly("total_time", &MovePlan::total_time)
      .def_readonly("start_positions", &MovePlan::from)
      .def_readonly("targets", &MovePlan::to)
      .def("__repr__", [](const MovePlan& p) {
        return fmt::format("MovePlan({} for {}: {} step(s), {:.4g} s)", p.state, p.receiver, p.steps.size(),
                           p.total_time);
      });
  py::class_<BeamSwitchPlan>(o, "BeamSwitchPlan")
      .def_readonly("receiver", &BeamSwitchPlan::receiver)
      .def_readonly("move_time", &BeamSwitchPlan::move_time)
      .def_readonly("settle_time", &BeamSwitchPlan::settle_time)
      .def_readonly(
          "converged", &BeamSwitchPlan::converged,
          "False when the forward model found no pose for the receiver's readings (nothing else set)")
      .def_readonly("cycle_time", &BeamSwitchPlan::cycle_time)
      .def_readonly("on_source_fraction", &BeamSwitchPlan::on_source_fraction)
      .def_readonly("total_time", &BeamSwitchPlan::total_time)
      .def_readonly("z_checks", &BeamSwitchPlan::z_checks)
      .def_readonly("sustainable", &BeamSwitchPlan::sustainable)
      .def_readonly("min_dwell", &BeamSwitchPlan::min_dwell)
      .def_readonly("fastest_cycle", &BeamSwitchPlan::fastest_cycle)
      .def_readonly("limiting", &BeamSwitchPlan::limiting)
      .def_readonly("plus", &BeamSwitchPlan::plus)
      .def_readonly("minus", &BeamSwitchPlan::minus)
      .def("__repr__", [](const BeamSwitchPlan& b) {
        return fmt::format(
            "BeamSwitchPlan({}: move {:.4g} s, cycle {:.4g} s, {:.1f} % on source, {})", b.receiver,
            b.move_time, b.cycle_time, 100 * b.on_source_fraction,
            b.sustainable ? std::string("sustainable") : "not sustainable (" + b.limiting + ")");
      });
  py::class_<Positioner>(o, "Positioner")
      .def_property_readonly("axis_names",
                             [](const Positioner& p) {
                               std::vector<std::string> n;
                               for (const auto& a : p.axes()) n.push_back(a.name);
                               return n;
                             })
      .def_property_readonly("subreflector", &Positioner::subreflector,
                             py::return_value_policy::reference_internal)
      .def_property_readonly("receivers", &Positioner::receivers)
      .def("rest_at_secondary", [](const Positioner& p) { return positions(p, p.rest_at_secondary()); })
      .def(
          "positions_for",
          [](const Positioner& p, const std::string& code, double el) {
            return positions(p, p.positions_for(p.receiver(code), el));
          },
          py::arg("receiver"), py::arg("el"))
      .def(
          "plan_setup",
          [](const Positioner& p, const std::string& code, double el, py::object from) {
            return plan_setup(
                p, from.is_none() ? p.rest_at_secondary() : positions_from(p, from.cast<py::dict>()), code,
                el);
          },
          py::arg("receiver"), py::arg("el"), py::arg("start") = py::none(),
          "Every axis to the receiver's position at el [rad]; `start`: axis name → position [m] (default: "
          "rest).")
      .def(
          "plan_focus_change",
          [](const Positioner& p, const std::string& to, double el, const std::string& receiver,
             py::object from) {
            if (to != "primary" && to != "secondary")
              throw InputError(fmt::format("to = '{}': primary or secondary", to));
            const Focus f = to == "primary" ? Focus::kPrimary : Focus::kSecondary;
            const AxisPositions start = from.is_none() ? default_focus_change_start(p, f, el)
                                                       : positions_from(p, from.cast<py::dict>());
            return plan_focus_change(p, start, f, el, receiver);
          },
          py::arg("to"), py::arg("el") = units::kReferenceElevation, py::arg("receiver") = "",
          py::arg("start") = py::none())
      .def(
          "plan_beam_switch",
          [](const Positioner& p, double throw_angle, double dwell, int cycles, const std::string& receiver,
             double el, const std::string& about, double ambient) {
            if (about.size() != 1) throw InputError("about: 'x' or 'y'");
            return plan_beam_switch(p, receiver, el, throw_angle, dwell, cycles, about[0], ambient);
          },
          py::arg("throw_angle"), py::arg("dwell"), py::arg("cycles") = 1, py::arg("receiver") = "KQW",
          py::arg("el") = units::kReferenceElevation, py::arg("about") = "x",
          py::arg("ambient") = units::kStandardAmbient)
      .def("__repr__", [](const Positioner& p) {
        return fmt::format("Positioner('{}', {} axes, {} receivers)", p.description().name, p.axes().size(),
                           p.receivers().size());
      });
  o.def("medicina_positioner", &presets::medicina_positioner);
}

}  // namespace dishmotion::python
