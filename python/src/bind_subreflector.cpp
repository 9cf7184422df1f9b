// The subreflector: poses, the checked models, vectorised inverse and forward, pivots, the report's tables
// and figures, and elevation tracking.

#include <fmt/format.h>

#include "bindings.hpp"
#include "dishmotion/config/receivers_config.hpp"
#include "dishmotion/config/subreflector_config.hpp"
#include "dishmotion/core/error.hpp"
#include "dishmotion/presets.hpp"
#include "dishmotion/subreflector/elevation_tracking.hpp"
#include "dishmotion/subreflector/feed_table.hpp"
#include "dishmotion/subreflector/figures.hpp"
#include "dishmotion/subreflector/pivot.hpp"
#include "dishmotion/subreflector/subreflector.hpp"

namespace dishmotion::python {
namespace {

using namespace dishmotion::subreflector;

Model model_of(const std::string& s) {
  if (s == "exact") return Model::kExact;
  if (s == "linear") return Model::kLinear;
  throw InputError(fmt::format("model '{}': must be 'exact' or 'linear'", s));
}

PivotChoice pivot_of(const std::string& s) {
  if (s == "origin") return PivotChoice::kOrigin;
  if (s == "focus") return PivotChoice::kFocus;
  throw InputError(fmt::format("pivot '{}': must be 'origin' or 'focus'", s));
}

py::array_t<double> to_array(const ActuatorVector& a) {
  py::array_t<double> out(a.size());
  for (int i = 0; i < a.size(); ++i) out.mutable_at(i) = a[i];
  return out;
}

ActuatorVector from_array(const Subreflector& s, const Array& a) {
  if (a.ndim() != 1 || a.shape(0) != s.axis_count())
    throw InputError(fmt::format("readings: need {} values (one per actuator: {})", s.axis_count(),
                                 fmt::join(s.actuator_names(), ", ")));
  ActuatorVector v(s.axis_count());
  for (int i = 0; i < v.size(); ++i) v[i] = a.at(i);
  return v;
}

std::string pose_repr(const Pose& p) {
  return fmt::format(
      "Pose(x={:.6g}, y={:.6g}, z={:.6g}, theta_x={:.6g}, theta_y={:.6g}, theta_z={:.6g})  # m, rad", p.x,
      p.y, p.z, p.theta_x, p.theta_y, p.theta_z);
}

// One scalar of every feed-table row, as an array.
py::array_t<double> column(const FeedTable& t, double FeedRow::*field) {
  py::array_t<double> a(static_cast<py::ssize_t>(t.rows.size()));
  for (std::size_t i = 0; i < t.rows.size(); ++i)
    a.mutable_at(static_cast<py::ssize_t>(i)) = t.rows[i].*field;
  return a;
}

}  // namespace

void bind_subreflector(py::module_& m) {
  py::class_<Pose>(m, "Pose", "Pose of the mirror: position of O [m] and rotations R = Rx·Ry·Rz [rad].")
      .def(py::init([](double x, double y, double z, double tx, double ty, double tz) {
             return Pose{x, y, z, tx, ty, tz};
           }),
           py::arg("x") = 0.0, py::arg("y") = 0.0, py::arg("z") = 0.0, py::arg("theta_x") = 0.0,
           py::arg("theta_y") = 0.0, py::arg("theta_z") = 0.0)
      .def_readwrite("x", &Pose::x)
      .def_readwrite("y", &Pose::y)
      .def_readwrite("z", &Pose::z)
      .def_readwrite("theta_x", &Pose::theta_x)
      .def_readwrite("theta_y", &Pose::theta_y)
      .def_readwrite("theta_z", &Pose::theta_z)
      .def(
          "to_array",
          [](const Pose& p) {
            py::array_t<double> a(6);
            for (int k = 0; k < 6; ++k) a.mutable_at(k) = p[static_cast<Dof>(k)];
            return a;
          },
          "[x, y, z, theta_x, theta_y, theta_z]")
      .def("__repr__", &pose_repr)
      .def("__eq__", [](const Pose& a, const Pose& b) {
        for (int k = 0; k < 6; ++k)
          if (a[static_cast<Dof>(k)] != b[static_cast<Dof>(k)]) return false;
        return true;
      });

  py::class_<ForwardSolution>(m, "ForwardSolution", "Outcome of the forward model: look at `converged`.")
      .def_readonly("pose", &ForwardSolution::pose)
      .def_readonly("iterations", &ForwardSolution::iterations)
      .def_readonly("residual", &ForwardSolution::residual, "max stroke residual [m]")
      .def_readonly("converged", &ForwardSolution::converged)
      .def("__repr__", [](const ForwardSolution& f) {
        return fmt::format("ForwardSolution(converged={}, iterations={}, residual={:.3g} m, pose={})",
                           f.converged ? "True" : "False", f.iterations, f.residual, pose_repr(f.pose));
      });

  py::class_<Subreflector>(m, "Subreflector",
                           "A positioner: the linear and exact models with their limits (SI units, radians).")
      .def_property_readonly("name", &Subreflector::name)
      .def_property_readonly("actuator_names", &Subreflector::actuator_names)
      .def_property_readonly("dof_names",
                             [](const Subreflector& s) {
                               std::vector<std::string> out;
                               for (Dof d : s.dofs()) out.emplace_back(dof_name(d));
                               return out;
                             })
      .def_property_readonly("axis_count", &Subreflector::axis_count)
      .def_property_readonly("has_linear", &Subreflector::has_linear)
      .def_property_readonly("focus_distance",
                             [](const Subreflector& s) { return s.description().focus_distance; })
      .def_property_readonly(
          "strokes",
          [](const Subreflector& s) {
            py::dict d;
            for (const auto& a : s.description().actuators) d[py::str(a.name)] = a.stroke;
            return d;
          },
          "actuator name → admissible readings [m]")
      .def_property_readonly(
          "pose_limits",
          [](const Subreflector& s) {
            py::dict d;
            for (Dof k : s.dofs())
              d[py::str(std::string(dof_name(k)))] = s.description().pose_limits[static_cast<std::size_t>(k)];
            return d;
          },
          "virtual-axis limits [m, rad]")
      .def(
          "inverse",
          [](const Subreflector& s, const Pose& p, const std::string& model) {
            return to_array(s.inverse(p, model_of(model)));
          },
          py::arg("pose"), py::arg("model") = "exact",
          "Pose → readings [m]; raises LimitError outside the limits.")
      .def(
          "forward",
          [](const Subreflector& s, const Array& a, const std::string& model, const Pose& initial) {
            return s.forward(from_array(s, a), model_of(model), initial);
          },
          py::arg("readings"), py::arg("model") = "exact", py::arg("initial") = Pose{},
          "Readings [m] → ForwardSolution.")
      .def(
          "resolve",
          [](const Subreflector& s, const Pose& p, const std::string& pivot, const std::string& model) {
            return s.resolve(p, pivot_of(pivot), model_of(model));
          },
          py::arg("pose"), py::arg("pivot") = "focus", py::arg("model") = "exact",
          "The pose that points the mirror by `pose`'s angles about the pivot ('origin' or 'focus').")
      .def(
          "inverse_many",
          [](const Subreflector& s, const Array& poses, const std::string& model) {
            const auto k = static_cast<py::ssize_t>(s.dofs().size());
            require_last_dimension(poses, k, "poses");
            const Model mo = model_of(model);
            const py::ssize_t count = poses.size() / k, n = s.axis_count();
            py::array_t<double> out(shape_with_last(poses, n));
            const double* in = poses.data();
            double* o = out.mutable_data();
            {
              py::gil_scoped_release release;
              parallel_for(count, [&](py::ssize_t begin, py::ssize_t end) {
                s.inverse_many(in + begin * k, static_cast<std::size_t>(end - begin), o + begin * n, mo,
                               static_cast<std::size_t>(begin));
              });
            }
            return out;
          },
          py::arg("poses"), py::arg("model") = "exact",
          "Poses (..., dofs) in dof_names order [m, rad] → readings (..., actuators) [m]; the loop runs in "
          "C++, on "
          "every core for large arrays. An element outside the limits raises, naming the element.")
      .def(
          "forward_many",
          [](const Subreflector& s, const Array& readings, const std::string& model) {
            const py::ssize_t n = s.axis_count();
            require_last_dimension(readings, n, "readings");
            const Model mo = model_of(model);
            const auto k = static_cast<py::ssize_t>(s.dofs().size());
            const py::ssize_t count = readings.size() / n;
            py::array_t<double> pose(shape_with_last(readings, k)), residual(shape_with_last(readings, -1));
            py::array_t<int> iterations(shape_with_last(readings, -1));
            py::array_t<bool> converged(shape_with_last(readings, -1));
            const double* in = readings.data();
            double* po = pose.mutable_data();
            double* re = residual.mutable_data();
            int* it = iterations.mutable_data();
            bool* co = converged.mutable_data();
            {
              py::gil_scoped_release release;
              parallel_for(
                  count,
                  [&](py::ssize_t begin, py::ssize_t end) {
                    ActuatorVector a(n);
                    for (py::ssize_t i = begin; i < end; ++i) {
                      for (py::ssize_t j = 0; j < n; ++j) a[j] = in[i * n + j];
                      try {
                        const ForwardSolution f = s.forward(a, mo);
                        for (py::ssize_t q = 0; q < k; ++q)
                          po[i * k + q] = f.pose[s.dofs()[static_cast<std::size_t>(q)]];
                        re[i] = f.residual;
                        it[i] = f.iterations;
                        co[i] = f.converged;
                      } catch (const Error& e) {
                        rethrow_for_element(static_cast<std::size_t>(i), e);
                      }
                    }
                  },
                  4096);
            }
            py::dict d;
            d["pose"] = pose;
            d["iterations"] = iterations;
            d["residual"] = residual;
            d["converged"] = converged;
            return d;
          },
          py::arg("readings"), py::arg("model") = "exact",
          "Readings (..., actuators) [m] → dict of pose (..., dofs), iterations, residual, converged.")
      .def("__repr__", [](const Subreflector& s) {
        return fmt::format("Subreflector('{}', actuators=[{}], focus_distance={:.6g} m)", s.name(),
                           fmt::join(s.actuator_names(), ", "), s.description().focus_distance);
      });

  m.def("medicina_subreflector", &presets::medicina_subreflector, "The built-in Medicina preset.");
  m.def("hexapod_example", &presets::hexapod_example, "The built-in six-legged example.");
  m.def(
      "load_subreflector",
      [](const std::string& path) { return Subreflector(config::load_subreflector_file(path)); },
      py::arg("path"), "A subreflector configuration file (TOML).");
  m.def(
      "parse_subreflector",
      [](const std::string& text, const std::string& source) {
        return Subreflector(config::parse_subreflector(text, source));
      },
      py::arg("text"), py::arg("source") = "<string>");

  m.def(
      "rotate_about",
      [](const Pose& offset, const Array& pivot) {
        if (pivot.size() != 3) throw InputError("pivot: three coordinates [m]");
        return rotate_about(offset, Eigen::Vector3d(pivot.at(0), pivot.at(1), pivot.at(2)));
      },
      py::arg("offset"), py::arg("pivot"), "Exact rigid rotation about a pivot (pivot.hpp).");
  m.def("report_rotate_about_focus", &report_rotate_about_focus, py::arg("offset"), py::arg("focus_distance"),
        "The report's §3.5 formula.");

  // Feed tables: rows as arrays.
  py::class_<FeedTable>(m, "FeedTable", "Report tables 1 and 2 and the exact method (feed_table.hpp).")
      .def_property_readonly(
          "phi", [](const FeedTable& t) { return column(t, &FeedRow::phi); },
          "polar angle of each feed [rad]")
      .def_property_readonly(
          "theta_x", [](const FeedTable& t) { return column(t, &FeedRow::theta_x); }, "[rad]")
      .def_property_readonly(
          "theta_y", [](const FeedTable& t) { return column(t, &FeedRow::theta_y); }, "[rad]")
      .def(
          "readings",
          [](const FeedTable& t, const std::string& which) {
            const ActuatorVector FeedRow::*field = which == "combined"   ? &FeedRow::combined
                                                   : which == "simple_x" ? &FeedRow::simple_x
                                                   : which == "simple_y" ? &FeedRow::simple_y
                                                   : which == "exact"    ? &FeedRow::exact
                                                                         : nullptr;
            if (!field) throw InputError(fmt::format("'{}': combined, simple_x, simple_y or exact", which));
            const auto n = t.rows.empty() ? 0 : static_cast<py::ssize_t>((t.rows[0].*field).size());
            py::array_t<double> a({static_cast<py::ssize_t>(t.rows.size()), n});
            for (std::size_t i = 0; i < t.rows.size(); ++i)
              for (py::ssize_t j = 0; j < n; ++j)
                a.mutable_at(static_cast<py::ssize_t>(i), j) = (t.rows[i].*field)[j];
            return a;
          },
          py::arg("which") = "combined",
          "Readings (rows, actuators) [m]: combined (table 2), simple_x, simple_y, exact.")
      .def_readonly("position_disagreement", &FeedTable::position_disagreement)
      .def_readonly("angle_disagreement", &FeedTable::angle_disagreement)
      .def_readonly("max_exact_difference", &FeedTable::max_exact_difference)
      .def("__len__", [](const FeedTable& t) { return t.rows.size(); })
      .def("__repr__", [](const FeedTable& t) {
        return fmt::format("FeedTable({} rows, theta={:.6g} rad, max |exact - report| = {:.4g} m)",
                           t.rows.size(), t.options.theta, t.max_exact_difference);
      });
  m.def(
      "feed_table",
      [](const Subreflector& s, double theta, double step) {
        FeedTableOptions o;
        o.theta = theta;
        o.step = step;
        return feed_table(s, o);
      },
      py::arg("subreflector"), py::arg("theta") = FeedTableOptions{}.theta,
      py::arg("step") = FeedTableOptions{}.step,
      "Tables 1 and 2 of the report for feeds on the circle of angular radius theta [rad], every step "
      "[rad].");

  py::class_<Figure>(m, "Figure", "One of the report's error figures.")
      .def_readonly("name", &Figure::name)
      .def_readonly("value", &Figure::value)
      .def_readonly("report", &Figure::report)
      .def_readonly("description", &Figure::description)
      .def("__repr__", [](const Figure& f) {
        return fmt::format("Figure({}={:.6g}, report {}: {})", f.name, f.value,
                           f.report ? fmt::format("{:.6g}", *f.report) : std::string("none"), f.description);
      });
  m.def("section5_figures", &section5_figures, py::arg("subreflector"));

  // Elevation tracking.
  py::class_<ReceiverTrack>(m, "ReceiverTrack", "A receiver's axis positions as polynomials of elevation.")
      .def_readonly("code", &ReceiverTrack::code)
      .def_readonly("feed_position", &ReceiverTrack::feed_position)
      .def_readonly("focus", &ReceiverTrack::focus)
      .def_readonly("description", &ReceiverTrack::description)
      .def_readonly("actuators", &ReceiverTrack::actuators)
      .def(
          "coefficients_mm_per_deg",
          [](const ReceiverTrack& t) {
            py::dict d;
            for (std::size_t i = 0; i < t.actuators.size(); ++i) {
              const auto c = polynomial_to_mm_per_deg(t.polynomials[i]);
              d[py::str(t.actuators[i])] = std::vector<double>(c.begin(), c.end());
            }
            return d;
          },
          "per axis, c0..c4 of El in degrees, in mm (ascending)")
      .def(
          "position",
          [](const ReceiverTrack& t, const std::string& axis, const Array& el) {
            const auto it = std::find(t.actuators.begin(), t.actuators.end(), axis);
            if (it == t.actuators.end())
              throw InputError(fmt::format("receiver {} has no axis {}", t.code, axis));
            const Polynomial& p = t.polynomials[static_cast<std::size_t>(it - t.actuators.begin())];
            py::array_t<double> out(std::vector<py::ssize_t>(el.shape(), el.shape() + el.ndim()));
            for (py::ssize_t i = 0; i < el.size(); ++i) out.mutable_data()[i] = p(el.data()[i]);
            return out;
          },
          py::arg("axis"), py::arg("el"),
          "The raw polynomial of one axis at elevations [rad] → [m] (unchecked).")
      .def("__repr__", [](const ReceiverTrack& t) {
        return fmt::format("ReceiverTrack('{}', feed_position='{}', focus='{}', axes=[{}])", t.code,
                           t.feed_position, t.focus, fmt::join(t.actuators, ", "));
      });
  m.def("medicina_receivers", &presets::medicina_receivers,
        "The built-in Medicina receivers (measured polynomials).");
  m.def("parse_laser_tracker", &parse_laser_tracker, py::arg("text"), py::arg("source") = "<string>",
        "Laser-tracker polynomial files (decimal commas, El°^n).");
  m.def("format_laser_tracker", &format_laser_tracker, py::arg("tracks"));
  m.def("load_laser_tracker", &load_laser_tracker_file, py::arg("path"),
        "Reads a laser-tracker file (ConfigError with the file and line for anything it cannot read).");
  m.def(
      "readings_at",
      [](const Subreflector& s, const ReceiverTrack& t, const Array& el) {
        const py::ssize_t n = s.axis_count();
        std::vector<py::ssize_t> shape(el.shape(), el.shape() + el.ndim());
        shape.push_back(n);
        py::array_t<double> out(shape);
        for (py::ssize_t i = 0; i < el.size(); ++i) {
          try {
            const ActuatorVector a = readings_at(s, t, el.data()[i]);
            for (py::ssize_t j = 0; j < n; ++j) out.mutable_data()[i * n + j] = a[j];
          } catch (const Error& e) {
            rethrow_for_element(static_cast<std::size_t>(i), e);
          }
        }
        return out;
      },
      py::arg("subreflector"), py::arg("track"), py::arg("el"),
      "Readings (..., actuators) [m] at elevations [rad], checked against the limits.");
  py::class_<PosePolynomials>(m, "PosePolynomials")
      .def_readonly("position_fit_error", &PosePolynomials::position_fit_error)
      .def_readonly("angle_fit_error", &PosePolynomials::angle_fit_error)
      .def(
          "coefficients",
          [](const PosePolynomials& p) {
            std::vector<std::vector<double>> out;
            for (const auto& q : p.pose) out.emplace_back(q.c.begin(), q.c.end());
            return out;
          },
          "x, y, z [m] and theta_x, theta_y [rad] as c0..c4 of the elevation in radians")
      .def_readonly("converged", &PosePolynomials::converged,
                    "False when the forward model failed at failed_elevation (the polynomials are unset)")
      .def_readonly("failed_elevation", &PosePolynomials::failed_elevation)
      .def("__repr__", [](const PosePolynomials& p) {
        if (!p.converged)
          return fmt::format("PosePolynomials(converged=False, failed_elevation={:.6g} rad)",
                             p.failed_elevation);
        return fmt::format("PosePolynomials(position_fit_error={:.3g} m, angle_fit_error={:.3g} rad)",
                           p.position_fit_error, p.angle_fit_error);
      });
  py::class_<PivotAxisFit>(m, "PivotAxisFit")
      .def_readonly("distance", &PivotAxisFit::distance, "[m]")
      .def_readonly("residual", &PivotAxisFit::residual, "rms misfit [m]")
      .def("__repr__", [](const PivotAxisFit& f) {
        return fmt::format("PivotAxisFit(distance={:.6g} m, residual={:.3g} m)", f.distance, f.residual);
      });
  py::class_<PivotFit>(m, "PivotFit")
      .def_readonly("joint", &PivotFit::joint, "both tilts together")
      .def_readonly("theta_x", &PivotFit::theta_x,
                    "from dy = D*dtheta_x alone; None without a spread in theta_x")
      .def_readonly("theta_y", &PivotFit::theta_y,
                    "from dx = -D*dtheta_y alone; None without a spread in theta_y")
      .def_readonly("receivers", &PivotFit::receivers)
      .def_readonly("converged", &PivotFit::converged)
      .def_readonly("failed_receiver", &PivotFit::failed_receiver)
      .def("__repr__", [](const PivotFit& f) {
        return fmt::format("PivotFit(joint={:.6g} m, receivers={}, converged={})", f.joint.distance,
                           f.receivers, f.converged ? "True" : "False");
      });
  m.def(
      "to_pose_polynomials",
      [](const Subreflector& s, const ReceiverTrack& t, const std::string& model, double lo, double hi) {
        return to_pose_polynomials(s, model_of(model), t, lo, hi);
      },
      py::arg("subreflector"), py::arg("track"), py::arg("model") = "exact", py::arg("el_min") = 0.0,
      py::arg("el_max") = units::kPi / 2);
  m.def(
      "fit_pivot_distance",
      [](const Subreflector& s, const std::vector<ReceiverTrack>& t, double el, const std::string& model) {
        return fit_pivot_distance(s, model_of(model), t, el);
      },
      py::arg("subreflector"), py::arg("tracks"), py::arg("el"), py::arg("model") = "exact",
      "The pivot distance implied by the receivers' differences at elevation el [rad]: jointly and per "
      "rotation axis (PivotFit; look at converged).");
}

}  // namespace dishmotion::python
