// The XY mount (Bock 2000): sky ↔ axes ↔ lengths over arrays, the actuator triangles, and tracking with ERFA.

#include <fmt/format.h>

#include <cmath>
#include <limits>

#include "bindings.hpp"
#include "dishmotion/config/xy_config.hpp"
#include "dishmotion/core/error.hpp"
#include "dishmotion/presets.hpp"
#include "dishmotion/sky/observer.hpp"
#include "dishmotion/sky/time.hpp"
#include "dishmotion/xy/track.hpp"
#include "dishmotion/xy/xy_mount.hpp"

namespace dishmotion::python {
namespace {

using namespace dishmotion::xy;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

py::array_t<double> like(const py::array& a) {
  return py::array_t<double>(std::vector<py::ssize_t>(a.shape(), a.shape() + a.ndim()));
}

// f applied to every element of `a` (any shape, or a scalar).
template <class F>
py::array_t<double> map_array(const Array& a, F&& f) {
  py::array_t<double> out = like(a);
  for (py::ssize_t i = 0; i < a.size(); ++i) {
    try {
      out.mutable_data()[i] = f(a.data()[i]);
    } catch (const Error& e) {
      if (a.ndim() == 0) throw;
      rethrow_for_element(static_cast<std::size_t>(i), e);
    }
  }
  return out;
}

}  // namespace

void bind_xy(py::module_& m) {
  py::class_<ActuatorTriangle>(m, "ActuatorTriangle", "One XY actuator axis: the triangle (a, b, C, m).")
      .def_property_readonly("name", &ActuatorTriangle::name)
      .def_property_readonly("angle_range", &ActuatorTriangle::angle_range, "[rad]")
      .def_property_readonly("length_range", &ActuatorTriangle::length_range, "[m]")
      .def(
          "length",
          [](const ActuatorTriangle& t, const Array& a) {
            return map_array(a, [&](double v) { return t.length(v); });
          },
          py::arg("angle"), "actuator length [m] at axis angles [rad]")
      .def(
          "angle",
          [](const ActuatorTriangle& t, const Array& x) {
            return map_array(x, [&](double v) { return t.angle(v); });
          },
          py::arg("length"), "axis angle [rad] at actuator lengths [m]")
      .def(
          "rate",
          [](const ActuatorTriangle& t, const Array& a) {
            return map_array(a, [&](double v) { return t.rate(v); });
          },
          py::arg("angle"), "dx/d(angle) [m/rad]")
      .def("__repr__", [](const ActuatorTriangle& t) {
        return fmt::format("ActuatorTriangle('{}', angles [{:.6g}, {:.6g}] rad, lengths [{:.6g}, {:.6g}] m)",
                           t.name(), t.angle_range().lower, t.angle_range().upper, t.length_range().lower,
                           t.length_range().upper);
      });

  py::class_<XyPoint>(m, "XyPoint", "Axes, lengths and partials at one direction (SI, radians).")
      .def_readonly("alpha", &XyPoint::alpha)
      .def_readonly("beta", &XyPoint::beta)
      .def_readonly("x", &XyPoint::x)
      .def_readonly("y", &XyPoint::y)
      .def_readonly("dalpha_daz", &XyPoint::dalpha_dA)
      .def_readonly("dalpha_del", &XyPoint::dalpha_dE)
      .def_readonly("dbeta_daz", &XyPoint::dbeta_dA)
      .def_readonly("dbeta_del", &XyPoint::dbeta_dE)
      .def_readonly("dx_daz", &XyPoint::dx_dA)
      .def_readonly("dx_del", &XyPoint::dx_dE)
      .def_readonly("dy_daz", &XyPoint::dy_dA)
      .def_readonly("dy_del", &XyPoint::dy_dE)
      .def_readonly("keyhole_distance", &XyPoint::keyhole_distance)
      .def("__repr__", [](const XyPoint& p) {
        return fmt::format(
            "XyPoint(alpha={:.6g}, beta={:.6g} rad; x={:.6g}, y={:.6g} m; keyhole {:.4g} rad away)", p.alpha,
            p.beta, p.x, p.y, p.keyhole_distance);
      });

  py::class_<XyMount>(m, "XyMount", "An XY mount: (az, el) → (α, β) → (x, y) and back, with the partials.")
      .def_property_readonly("name", [](const XyMount& x) { return x.description().name; })
      .def_property_readonly("x_axis", &XyMount::x_axis, py::return_value_policy::reference_internal)
      .def_property_readonly("y_axis", &XyMount::y_axis, py::return_value_policy::reference_internal)
      .def_property_readonly("x_stroke", [](const XyMount& x) { return x.description().x_stroke; })
      .def_property_readonly("y_stroke", [](const XyMount& x) { return x.description().y_stroke; })
      .def_property_readonly("elevation_limit",
                             [](const XyMount& x) { return x.description().elevation_limit; })
      .def("inverse", &XyMount::inverse, py::arg("az"), py::arg("el"),
           "One direction [rad] → XyPoint; raises SingularityError at a keyhole, LimitError beyond the "
           "triangles.")
      .def("_evaluate",
           [](const XyMount& mount, const Array& az, const Array& el) {
             require_same_shape(az, el, "az, el");
             const char* names[] = {
                 "alpha",     "beta",   "x",      "y",      "dalpha_daz", "dalpha_del",      "dbeta_daz",
                 "dbeta_del", "dx_daz", "dx_del", "dy_daz", "dy_del",     "keyhole_distance"};
             constexpr int kFields = 13;
             std::vector<py::array_t<double>> out;
             for (int k = 0; k < kFields; ++k) out.push_back(like(az));
             py::array_t<std::uint8_t> status(std::vector<py::ssize_t>(az.shape(), az.shape() + az.ndim()));
             std::vector<double*> o;
             for (auto& a : out) o.push_back(a.mutable_data());
             std::uint8_t* st = status.mutable_data();
             const double *a = az.data(), *e = el.data();
             const py::ssize_t n = az.size();
             {
               py::gil_scoped_release release;
               parallel_for(n, [&](py::ssize_t begin, py::ssize_t end) {
                 XyPoint p;
                 for (py::ssize_t i = begin; i < end; ++i) {
                   if (!std::isfinite(a[i]) || !std::isfinite(e[i]) || e[i] < 0 ||
                       e[i] > units::kPi / 2 + 1e-12)
                     throw InputError(
                         fmt::format("element {}: az = {}, el = {} rad: el must be in [0, pi/2], both finite",
                                     i, a[i], e[i]));
                   const PointStatus s = mount.evaluate(std::sin(a[i]), std::cos(a[i]), std::sin(e[i]),
                                                        std::cos(e[i]), true, p);
                   st[i] = static_cast<std::uint8_t>(s);
                   const double v[kFields] = {
                       p.alpha,    p.beta,  p.x,     p.y,     p.dalpha_dA, p.dalpha_dE,       p.dbeta_dA,
                       p.dbeta_dE, p.dx_dA, p.dx_dE, p.dy_dA, p.dy_dE,     p.keyhole_distance};
                   for (int k = 0; k < kFields; ++k)
                     o[static_cast<std::size_t>(k)][i] = s == PointStatus::kOk ? v[k] : kNaN;
                 }
               });
             }
             py::dict d;
             for (int k = 0; k < kFields; ++k) d[names[k]] = out[static_cast<std::size_t>(k)];
             d["status"] = status;
             return d;
           })
      .def("_forward",
           [](const XyMount& mount, const Array& x, const Array& y) {
             require_same_shape(x, y, "x, y");
             auto az = like(x), el = like(x);
             double *pa = az.mutable_data(), *pe = el.mutable_data();
             const double *px = x.data(), *py_ = y.data();
             const py::ssize_t n = x.size();
             {
               py::gil_scoped_release release;
               for (py::ssize_t i = 0; i < n; ++i) {
                 try {
                   const XyMount::Sky s = mount.forward(px[i], py_[i]);
                   pa[i] = s.azimuth;
                   pe[i] = s.elevation;
                 } catch (const Error& e) {
                   rethrow_for_element(static_cast<std::size_t>(i), e);
                 }
               }
             }
             return py::make_tuple(az, el);
           })
      .def("check_strokes", &XyMount::check_strokes, py::arg("x"), py::arg("y"))
      .def("__repr__", [](const XyMount& x) {
        return fmt::format("XyMount('{}', x stroke [{:.4g}, {:.4g}] m, y stroke [{:.4g}, {:.4g}] m)",
                           x.description().name, x.description().x_stroke.lower,
                           x.description().x_stroke.upper, x.description().y_stroke.lower,
                           x.description().y_stroke.upper);
      });
  m.attr("POINT_OK") = static_cast<int>(PointStatus::kOk);
  m.attr("POINT_KEYHOLE") = static_cast<int>(PointStatus::kKeyhole);
  m.attr("POINT_OUTSIDE_X") = static_cast<int>(PointStatus::kOutsideAxisX);
  m.attr("POINT_OUTSIDE_Y") = static_cast<int>(PointStatus::kOutsideAxisY);

  m.def("rpa_xy_mount", &presets::rpa_xy_mount, "The built-in RPA preset.");
  m.def(
      "load_xy_mount", [](const std::string& path) { return XyMount(config::load_xy_mount_file(path)); },
      py::arg("path"));

  py::class_<sky::Site>(m, "Site")
      .def_readonly("name", &sky::Site::name)
      .def_readonly("latitude", &sky::Site::latitude)
      .def_readonly("longitude", &sky::Site::longitude)
      .def_readonly("height", &sky::Site::height)
      .def("__repr__", [](const sky::Site& s) {
        return fmt::format("Site('{}', latitude={:.8g} rad, longitude={:.8g} rad, height={:.6g} m)", s.name,
                           s.latitude, s.longitude, s.height);
      });
  m.def("site", &presets::site, py::arg("name"), "A built-in site: 'hcro' or 'medicina'.");

  m.def(
      "track_source",
      [](const XyMount& mount, double ra, double dec, const std::string& start, double duration, double step,
         const std::string& site_name, py::object pressure, double temperature, double humidity,
         double wavelength, double dut1, double pm_ra, double pm_dec, double parallax,
         double radial_velocity) {
        const sky::Site site = presets::site(site_name);
        sky::Weather w;
        w.pressure = pressure.is_none() ? sky::standard_pressure(site.height) : pressure.cast<double>();
        w.temperature = temperature;
        w.relative_humidity = humidity;
        w.wavelength = wavelength;
        sky::Observer obs(site, w, sky::EarthOrientation{dut1, 0.0, 0.0});
        sky::Source s{ra, dec, pm_ra, pm_dec, parallax, radial_velocity};
        Track t;
        {
          py::gil_scoped_release release;
          t = track_source(mount, obs, s, sky::parse_utc(start), duration, step);
        }
        const auto n = static_cast<py::ssize_t>(t.samples.size());
        const char* names[] = {"az", "el", "alpha", "beta", "x", "y", "xdot", "ydot", "keyhole_distance"};
        std::vector<py::array_t<double>> cols;
        for (int k = 0; k < 9; ++k) cols.emplace_back(n);
        py::array_t<unsigned> flags(n);
        std::vector<std::string> utc;
        for (py::ssize_t i = 0; i < n; ++i) {
          const TrackSample& q = t.samples[static_cast<std::size_t>(i)];
          const double v[9] = {q.azimuth, q.elevation, q.alpha,           q.beta, q.x, q.y,
                               q.xdot,    q.ydot,      q.keyhole_distance};
          for (int k = 0; k < 9; ++k) cols[static_cast<std::size_t>(k)].mutable_at(i) = v[k];
          flags.mutable_at(i) = q.flags;
          utc.push_back(sky::format_utc(q.utc));
        }
        py::dict d;
        d["utc"] = utc;
        for (int k = 0; k < 9; ++k) d[names[k]] = cols[static_cast<std::size_t>(k)];
        d["flags"] = flags;
        d["dubious_year"] = t.dubious_year;
        return d;
      },
      py::arg("mount"), py::arg("ra"), py::arg("dec"), py::arg("start"), py::arg("duration"), py::arg("step"),
      py::arg("site") = "hcro", py::arg("pressure") = py::none(), py::arg("temperature") = 283.15,
      py::arg("humidity") = 0.5, py::arg("wavelength") = 0.21, py::arg("dut1") = 0.0, py::arg("pm_ra") = 0.0,
      py::arg("pm_dec") = 0.0, py::arg("parallax") = 0.0, py::arg("radial_velocity") = 0.0,
      "An ICRS source (ra, dec [rad]) tracked from `start` (ISO UTC) for `duration` [s] every `step` [s]: "
      "dict of "
      "arrays (utc, az, el, alpha, beta [rad], x, y [m], xdot, ydot [m/s], keyhole_distance [rad], flags). "
      "SI: "
      "pressure [Pa] (default: standard at the site's height), temperature [K], wavelength [m], proper "
      "motion "
      "[rad/s], parallax [rad], radial velocity [m/s].");
  m.def("track_flag_names", &flag_names, py::arg("flags"));
}

}  // namespace dishmotion::python
