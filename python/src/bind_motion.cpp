// Motion: rest-to-rest profiles, synchronised moves sampled over arrays of times, following a program track.

#include <fmt/format.h>

#include <limits>

#include "bindings.hpp"
#include "dishmotion/core/error.hpp"
#include "dishmotion/motion/profile.hpp"
#include "dishmotion/motion/track_follower.hpp"

namespace dishmotion::python {
namespace {

using namespace dishmotion::motion;

}  // namespace

void bind_motion(py::module_& m) {
  py::module_ mo = m.def_submodule("motion", "Motion profiles (SI: m, m/s, m/s², m/s³, s).");
  py::class_<Limits>(mo, "Limits")
      .def(py::init([](double v, double a, double j) {
             return Limits{v, a, j};
           }),
           py::arg("velocity"), py::arg("acceleration"),
           py::arg("jerk") = std::numeric_limits<double>::infinity())
      .def_readwrite("velocity", &Limits::velocity)
      .def_readwrite("acceleration", &Limits::acceleration)
      .def_readwrite("jerk", &Limits::jerk)
      .def("__repr__", [](const Limits& l) {
        return fmt::format("Limits(velocity={:.6g}, acceleration={:.6g}, jerk={:.6g})", l.velocity,
                           l.acceleration, l.jerk);
      });
  py::class_<ScalarProfile>(mo, "ScalarProfile", "Time-optimal rest-to-rest move from 0 to `distance`.")
      .def(py::init<double, const Limits&>(), py::arg("distance"), py::arg("limits"))
      .def_property_readonly("duration", &ScalarProfile::duration)
      .def_property_readonly("distance", &ScalarProfile::distance)
      .def_property_readonly("peak_velocity", &ScalarProfile::peak_velocity)
      .def_property_readonly("peak_acceleration", &ScalarProfile::peak_acceleration)
      .def(
          "at",
          [](const ScalarProfile& p, const Array& t) {
            const std::vector<py::ssize_t> shape(t.shape(), t.shape() + t.ndim());
            py::array_t<double> pos(shape), vel(shape), acc(shape);
            for (py::ssize_t i = 0; i < t.size(); ++i) {
              const State s = p.at(t.data()[i]);
              pos.mutable_data()[i] = s.position;
              vel.mutable_data()[i] = s.velocity;
              acc.mutable_data()[i] = s.acceleration;
            }
            return py::make_tuple(pos, vel, acc);
          },
          py::arg("t"), "(position, velocity, acceleration) at times t (array or scalar)")
      .def("__repr__", [](const ScalarProfile& p) {
        return fmt::format("ScalarProfile(distance={:.6g} m, duration={:.6g} s, peak velocity {:.6g} m/s)",
                           p.distance(), p.duration(), p.peak_velocity());
      });
  py::class_<SynchronizedMove>(mo, "SynchronizedMove", "Several axes that start and arrive together.")
      .def(py::init([](const Array& start, const Array& target, const std::vector<Limits>& limits) {
             if (start.ndim() != 1 || target.ndim() != 1 || start.size() != target.size() ||
                 static_cast<std::size_t>(start.size()) != limits.size())
               throw InputError("SynchronizedMove: start, target and limits need one entry per axis");
             return SynchronizedMove(static_cast<int>(start.size()), start.data(), target.data(),
                                     limits.data());
           }),
           py::arg("start"), py::arg("target"), py::arg("limits"))
      .def_property_readonly("duration", &SynchronizedMove::duration)
      .def_property_readonly("axes", &SynchronizedMove::axes)
      .def(
          "sample",
          [](const SynchronizedMove& mv, const Array& t) {
            std::vector<py::ssize_t> shape(t.shape(), t.shape() + t.ndim());
            shape.push_back(mv.axes());
            py::array_t<double> pos(shape), vel(shape), acc(shape);
            const py::ssize_t n = mv.axes();
            {
              py::gil_scoped_release release;
              for (py::ssize_t i = 0; i < t.size(); ++i)
                mv.sample(t.data()[i], pos.mutable_data() + i * n, vel.mutable_data() + i * n,
                          acc.mutable_data() + i * n);
            }
            return py::make_tuple(pos, vel, acc);
          },
          py::arg("t"), "(position, velocity, acceleration), each (..., axes), at times t")
      .def("__repr__", [](const SynchronizedMove& mv) {
        return fmt::format("SynchronizedMove({} axes, duration={:.6g} s)", mv.axes(), mv.duration());
      });
  py::class_<AxisLag>(mo, "AxisLag")
      .def_readonly("max_lag", &AxisLag::max_lag)
      .def_readonly("time_of_max_lag", &AxisLag::time_of_max_lag)
      .def_readonly("time_beyond_tolerance", &AxisLag::time_beyond_tolerance)
      .def_readonly("first_beyond_tolerance", &AxisLag::first_beyond_tolerance)
      .def_readonly("final_lag", &AxisLag::final_lag)
      .def_readonly("velocity_limited_time", &AxisLag::velocity_limited_time)
      .def("__repr__", [](const AxisLag& l) {
        return fmt::format("AxisLag(max_lag={:.4g} m at {:.4g} s, {:.4g} s beyond tolerance)", l.max_lag,
                           l.time_of_max_lag, l.time_beyond_tolerance);
      });
  mo.def(
      "follow",
      [](const Array& times, const Array& targets, const std::vector<Limits>& limits,
         const std::vector<Range>& strokes, double period, double tolerance, double settle) {
        if (times.ndim() != 1 || targets.ndim() != 2 || targets.shape(0) != times.shape(0) ||
            static_cast<std::size_t>(targets.shape(1)) != limits.size() || limits.size() != strokes.size())
          throw InputError("follow: times (N,), targets (N, axes), and one limit and stroke per axis");
        const int axes = static_cast<int>(targets.shape(1));
        const std::vector<double> t(times.data(), times.data() + times.size()),
            q(targets.data(), targets.data() + targets.size());
        const FollowResult r = follow(axes, t, q, limits.data(), strokes.data(), period, tolerance, settle);
        const auto n = static_cast<py::ssize_t>(r.samples.size());
        py::array_t<double> time(n), ref({n, static_cast<py::ssize_t>(axes)}),
            pos({n, static_cast<py::ssize_t>(axes)}), vel({n, static_cast<py::ssize_t>(axes)}),
            lag({n, static_cast<py::ssize_t>(axes)});
        for (py::ssize_t i = 0; i < n; ++i) {
          const FollowSample& s = r.samples[static_cast<std::size_t>(i)];
          time.mutable_at(i) = s.time;
          for (int k = 0; k < axes; ++k) {
            const auto K = static_cast<std::size_t>(k);
            ref.mutable_at(i, k) = s.reference[K];
            pos.mutable_at(i, k) = s.position[K];
            vel.mutable_at(i, k) = s.velocity[K];
            lag.mutable_at(i, k) = s.lag[K];
          }
        }
        py::dict d;
        d["time"] = time;
        d["reference"] = ref;
        d["position"] = pos;
        d["velocity"] = vel;
        d["lag"] = lag;
        d["axis_lag"] = r.lag;
        d["within_tolerance"] = r.within_tolerance;
        return d;
      },
      py::arg("times"), py::arg("targets"), py::arg("limits"), py::arg("strokes"), py::arg("period") = 0.01,
      py::arg("tolerance") = 5e-5, py::arg("settle") = 0.0, "Follow a program track (track_follower.hpp).");
}

}  // namespace dishmotion::python
