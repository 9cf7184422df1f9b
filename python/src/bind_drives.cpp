// Drives: the drivetrain as configured, the ten checks, selection, cycle profiles, the time-domain simulation
// and the pre-limit stop.

#include <fmt/format.h>

#include "bindings.hpp"
#include "dishmotion/config/drives_config.hpp"
#include "dishmotion/core/units.hpp"
#include "dishmotion/drives/checks.hpp"
#include "dishmotion/drives/profile.hpp"
#include "dishmotion/drives/selection.hpp"
#include "dishmotion/drives/simulation.hpp"
#include "dishmotion/presets.hpp"

namespace dishmotion::python {
namespace {

using namespace dishmotion::drives;

DutyType duty_of(const std::string& s) {
  if (s == "S1") return DutyType::kS1;
  if (s == "S2") return DutyType::kS2;
  if (s == "S5") return DutyType::kS5;
  throw InputError(fmt::format("duty '{}': S1, S2 or S5", s));
}

py::dict samples_dict(const std::vector<SimulationSample>& s) {
  const auto n = static_cast<py::ssize_t>(s.size());
  const char* names[] = {"time",        "position", "velocity", "acceleration",
                         "motor_speed", "torque",   "current",  "temperature"};
  double SimulationSample::*fields[] = {&SimulationSample::time,        &SimulationSample::position,
                                        &SimulationSample::velocity,    &SimulationSample::acceleration,
                                        &SimulationSample::motor_speed, &SimulationSample::torque,
                                        &SimulationSample::current,     &SimulationSample::temperature};
  py::dict d;
  for (int k = 0; k < 8; ++k) {
    py::array_t<double> a(n);
    double* o = a.mutable_data();
    for (py::ssize_t i = 0; i < n; ++i) o[i] = s[static_cast<std::size_t>(i)].*fields[k];
    d[names[k]] = a;
  }
  return d;
}

}  // namespace

void bind_drives(py::module_& m) {
  py::module_ d = m.def_submodule("drives", "Drive sizing and verification (report ch. 2); SI units.");
  py::class_<Motor>(d, "Motor")
      .def_readonly("name", &Motor::name)
      .def_readonly("torque_constant", &Motor::torque_constant, "[N·m/A]")
      .def_readonly("continuous_torque", &Motor::continuous_torque, "[N·m]")
      .def_readonly("peak_torque", &Motor::peak_torque, "[N·m]")
      .def_readonly("rotor_inertia", &Motor::rotor_inertia, "[kg·m²]")
      .def_readonly("max_speed", &Motor::max_speed, "[rad/s]")
      .def_readonly("thermal_time_constant", &Motor::thermal_time_constant, "[s]")
      .def("__repr__", [](const Motor& x) {
        return fmt::format("Motor('{}', Kt={:.4g} N·m/A, continuous {:.4g} N·m, peak {:.4g} N·m)", x.name,
                           x.torque_constant, x.continuous_torque, x.peak_torque);
      });
  py::class_<Actuator>(d, "Actuator", "One actuator's drivetrain (drivetrain.hpp).")
      .def_readonly("name", &Actuator::name)
      .def_readonly("motor", &Actuator::motor)
      .def_property_readonly(
          "gap", [](const Actuator& a) { return a.limits.gap; }, "pre-limit to final limit [m]")
      .def_property_readonly(
          "reaction_time", [](const Actuator& a) { return a.limits.reaction_time; }, "[s]")
      .def_property_readonly("transmission", &transmission, "stroke per motor radian [m/rad]")
      .def("__repr__", [](const Actuator& a) {
        return fmt::format("Actuator('{}', motor '{}', {:.4g} µm per motor radian)", a.name, a.motor.name,
                           transmission(a) * 1e6);
      });
  py::class_<MotionCycle>(d, "MotionCycle",
                          "A rest-to-rest move of `stroke` and a dwell, as duty S1, S2 or S5.")
      .def(py::init(
               [](const std::string& duty, double stroke, double speed, double acceleration, double dwell) {
                 return MotionCycle{duty_of(duty), stroke, speed, acceleration, dwell};
               }),
           py::arg("duty"), py::arg("stroke"), py::arg("speed"), py::arg("acceleration"), py::arg("dwell"))
      .def_property_readonly("duty", [](const MotionCycle& c) { return std::string(duty_name(c.duty)); })
      .def_readwrite("stroke", &MotionCycle::stroke)
      .def_readwrite("speed", &MotionCycle::speed)
      .def_readwrite("acceleration", &MotionCycle::acceleration)
      .def_readwrite("dwell", &MotionCycle::dwell)
      .def("__repr__", [](const MotionCycle& c) {
        return fmt::format(
            "MotionCycle('{}', stroke={:.6g} m, speed={:.6g} m/s, acceleration={:.6g} m/s², dwell={:.6g} s)",
            duty_name(c.duty), c.stroke, c.speed, c.acceleration, c.dwell);
      });
  py::class_<Check>(d, "Check", "One of the ten checks: value, limit (SI, in `unit`), margin, pass.")
      .def_property_readonly("name", [](const Check& c) { return std::string(c.name); })
      .def_readonly("value", &Check::value)
      .def_readonly("limit", &Check::limit)
      .def_property_readonly("unit", [](const Check& c) { return std::string(c.unit); })
      .def_readonly("margin", &Check::margin)
      .def_readonly("passed", &Check::pass)
      .def_property_readonly("compares", [](const Check& c) { return std::string(c.compares); })
      .def("__repr__", [](const Check& c) {
        return fmt::format("Check({}: {:.6g} vs {:.6g} {}, margin {:+.1f} %, {})", c.name, c.value, c.limit,
                           c.unit, 100 * c.margin, c.pass ? "pass" : "FAIL");
      });
  py::class_<ActuatorReport>(d, "ActuatorReport", "The ten checks of one actuator for one cycle and ambient.")
      .def_readonly("actuator", &ActuatorReport::actuator)
      .def_readonly("motor", &ActuatorReport::motor)
      .def_property_readonly("duty", [](const ActuatorReport& r) { return std::string(duty_name(r.duty)); })
      .def_readonly("ambient", &ActuatorReport::ambient, "[K]")
      .def_property_readonly(
          "checks",
          [](const ActuatorReport& r) { return std::vector<Check>(r.checks.begin(), r.checks.end()); })
      .def_readonly("rms_torque", &ActuatorReport::rms_torque)
      .def_readonly("max_temperature", &ActuatorReport::max_temperature)
      .def_readonly("overload_time", &ActuatorReport::overload_time)
      .def_readonly("braking_distance", &ActuatorReport::braking_distance)
      .def_readonly("move_time", &ActuatorReport::move_time)
      .def_readonly("cycle_time", &ActuatorReport::cycle_time)
      .def_readonly("passed", &ActuatorReport::pass)
      .def_property_readonly("first_failure",
                             [](const ActuatorReport& r) { return std::string(r.first_failure); })
      .def("__repr__", [](const ActuatorReport& r) {
        std::string s =
            fmt::format("ActuatorReport({} with {}, {}, {:.2f} °C ambient: {}", r.actuator, r.motor,
                        duty_name(r.duty), units::kelvin_to_celsius(r.ambient),
                        r.pass ? std::string("all ten pass") : "fails " + std::string(r.first_failure));
        for (const Check& c : r.checks)
          s += fmt::format("\n  {:<26} {:>12.6g} {:>12.6g} {:<6} {:+7.1f} % {}", c.name, c.value, c.limit,
                           c.unit, 100 * c.margin, c.pass ? "pass" : "FAIL");
        return s + ")";
      });
  py::class_<drives::DriveActuator>(d, "DriveActuator", "A configured actuator with its motion cycle.")
      .def_readonly("actuator", &drives::DriveActuator::actuator)
      .def_readonly("cycle", &drives::DriveActuator::cycle)
      .def_readonly("description", &drives::DriveActuator::description)
      .def("__repr__", [](const drives::DriveActuator& a) {
        return fmt::format("DriveActuator('{}': {}, {})", a.actuator.name, a.description,
                           duty_name(a.cycle.duty));
      });
  py::class_<drives::DriveSet>(d, "DriveSet")
      .def_readonly("name", &drives::DriveSet::name)
      .def_readonly("source", &drives::DriveSet::source)
      .def_readonly("actuators", &drives::DriveSet::actuators)
      .def("__getitem__", [](const drives::DriveSet& s, const std::string& name) { return s.find(name); })
      .def("__repr__", [](const drives::DriveSet& s) {
        std::vector<std::string> names;
        for (const auto& a : s.actuators) names.push_back(a.actuator.name);
        return fmt::format("DriveSet('{}', actuators=[{}])", s.name, fmt::join(names, ", "));
      });

  d.def("medicina_drives", &presets::medicina_drives, "The built-in (illustrative) Medicina drives.");
  d.def("load_drives", &config::load_drives_file, py::arg("path"));
  d.def("motor_catalog", &presets::motor_catalog, "The built-in (illustrative) motor catalogue.");
  d.def("verify", &verify, py::arg("actuator"), py::arg("cycle"),
        py::arg("ambient") = units::kStandardAmbient, "The ten checks at ambient [K].");
  d.def("verify_with_motor", &verify_with_motor, py::arg("actuator"), py::arg("motor"), py::arg("cycle"),
        py::arg("ambient") = units::kStandardAmbient);
  d.def(
      "select_motors",
      [](const Actuator& a, const MotionCycle& c, double ambient, const std::vector<Motor>& cat) {
        const Selection s = select_motors(a, c, ambient, cat);
        std::vector<std::string> passing;
        for (const auto& p : s.passing) passing.push_back(cat[static_cast<std::size_t>(p.index)].name);
        py::dict failing;
        for (const auto& f : s.failing)
          failing[py::str(cat[static_cast<std::size_t>(f.index)].name)] = std::string(f.failed_check);
        py::dict out;
        out["passing"] = passing;
        out["failing"] = failing;
        return out;
      },
      py::arg("actuator"), py::arg("cycle"), py::arg("ambient"), py::arg("catalog"),
      "{'passing': names smallest first, 'failing': name → the check that failed}");
  d.def(
      "cycle_profile",
      [](const Actuator& a, const MotionCycle& c, double ambient, double step, double duration) {
        const CycleProfile p = cycle_profile(a, c, ambient, step, duration);
        std::vector<SimulationSample> s;
        for (const auto& q : p.cycle)
          s.push_back({q.time, q.position, 0.0, 0.0, q.motor_speed, q.torque, q.current, ambient});
        py::dict out = samples_dict(s);
        std::vector<double> tt, tk;
        for (const auto& q : p.thermal) tt.push_back(q.time), tk.push_back(q.temperature);
        out["thermal_time"] = py::array_t<double>(static_cast<py::ssize_t>(tt.size()), tt.data());
        out["thermal_temperature"] = py::array_t<double>(static_cast<py::ssize_t>(tk.size()), tk.data());
        return out;
      },
      py::arg("actuator"), py::arg("cycle"), py::arg("ambient") = units::kStandardAmbient,
      py::arg("step") = 0.005, py::arg("thermal_duration") = 7200.0,
      "One cycle's motor speed, torque and current; the winding from cold.");
  d.def(
      "simulate",
      [](const Actuator& a, double distance, double velocity, double acceleration, double jerk, double start,
         int direction, double elevation, double ambient, double step, double hold) {
        const motion::ScalarProfile prof(distance, motion::Limits{velocity, acceleration, jerk});
        const Simulation s = simulate(a, prof, start, direction, elevation, ambient, step, hold);
        py::dict out = samples_dict(s.samples);
        out["peak_torque"] = s.peak_torque;
        out["rms_torque"] = s.rms_torque;
        out["peak_current"] = s.peak_current;
        out["current_limit"] = s.current_limit;
        out["max_temperature"] = s.max_temperature;
        out["within_limits"] = s.within_limits;
        return out;
      },
      py::arg("actuator"), py::arg("distance"), py::arg("velocity"), py::arg("acceleration"),
      py::arg("jerk") = std::numeric_limits<double>::infinity(), py::arg("start") = 0.0,
      py::arg("direction") = 1, py::arg("elevation") = units::kReferenceElevation,
      py::arg("ambient") = units::kStandardAmbient, py::arg("step") = 0.005, py::arg("hold") = 0.0,
      "One axis through a rest-to-rest move with its drive (simulation.hpp).");
  d.def(
      "prelimit_stop",
      [](const Actuator& a, double speed, double ambient) {
        const PreLimitStop s = prelimit_stop(a, speed, ambient);
        py::dict out = samples_dict(s.samples);
        out["reaction_distance"] = s.reaction_distance;
        out["braking_distance"] = s.braking_distance;
        out["distance"] = s.distance;
        out["stop_time"] = s.time;
        out["gap"] = s.gap;
        out["stops_before_final_limit"] = s.stops_before_final_limit;
        return out;
      },
      py::arg("actuator"), py::arg("speed"), py::arg("ambient") = units::kStandardAmbient);
}

}  // namespace dishmotion::python
