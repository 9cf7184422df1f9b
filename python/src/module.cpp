// The dishmotion Python module: pybind11 bindings of the C++ library. See python/dishmotion/__init__.py.

#include <fmt/format.h>

#include "bindings.hpp"
#include "dishmotion/core/error.hpp"
#include "dishmotion/version.hpp"

namespace dishmotion::python {

void require_last_dimension(const py::array& a, py::ssize_t n, const char* what) {
  if (a.ndim() < 1 || a.shape(a.ndim() - 1) != n)
    throw InputError(fmt::format("{}: the last dimension must be {} (got an array of {} dimension(s){})",
                                 what, n, a.ndim(),
                                 a.ndim() ? fmt::format(", last {}", a.shape(a.ndim() - 1)) : ""));
}

void require_same_shape(const py::array& a, const py::array& b, const char* what) {
  bool same = a.ndim() == b.ndim();
  for (py::ssize_t i = 0; same && i < a.ndim(); ++i) same = a.shape(i) == b.shape(i);
  if (!same) throw InputError(fmt::format("{}: the arrays must have the same shape", what));
}

}  // namespace dishmotion::python

namespace {

PyObject* g_error = nullptr;
PyObject* g_input = nullptr;
PyObject* g_limit = nullptr;
PyObject* g_config = nullptr;
PyObject* g_singular = nullptr;

PyObject* new_exception(pybind11::module_& m, const char* name, PyObject* bases, const char* doc) {
  const std::string full = std::string("dishmotion.") + name;
  PyObject* e = PyErr_NewExceptionWithDoc(full.c_str(), doc, bases, nullptr);
  m.add_object(name, pybind11::handle(e));
  return e;
}

}  // namespace

PYBIND11_MODULE(_dishmotion, m) {
  namespace py = pybind11;
  using namespace dishmotion;
  m.doc() =
      "dishmotion: positioning of the actuator-driven mechanisms of radio telescopes (SI units, radians)";
  m.attr("__version__") = std::string(kVersion);

  g_error = new_exception(m, "Error", PyExc_RuntimeError, "Base of every error dishmotion raises.");
  py::tuple input_bases = py::make_tuple(py::handle(g_error), py::handle(PyExc_ValueError));
  g_input =
      new_exception(m, "InputError", input_bases.ptr(), "A value that is not finite or not admissible.");
  py::tuple limit_bases = py::make_tuple(py::handle(g_error), py::handle(PyExc_ValueError));
  g_limit = new_exception(m, "LimitError", limit_bases.ptr(),
                          "A value outside its limit: attributes quantity, value, lower, upper (SI).");
  g_config = new_exception(m, "ConfigError", g_error, "A malformed configuration: attributes source, line.");
  g_singular =
      new_exception(m, "SingularityError", g_error, "A configuration at which the quantity does not exist.");
  py::register_exception_translator([](std::exception_ptr p) {
    auto raise = [](PyObject* type, const char* what, auto&& set_attributes) {
      py::object exc = py::reinterpret_borrow<py::object>(type)(what);
      set_attributes(exc);
      PyErr_SetObject(type, exc.ptr());
    };
    try {
      if (p) std::rethrow_exception(p);
    } catch (const LimitError& e) {
      raise(g_limit, e.what(), [&](py::object& x) {
        x.attr("quantity") = e.quantity();
        x.attr("value") = e.value();
        x.attr("lower") = e.lower();
        x.attr("upper") = e.upper();
      });
    } catch (const ConfigError& e) {
      raise(g_config, e.what(), [&](py::object& x) {
        x.attr("source") = e.source();
        x.attr("line") = e.line();
      });
    } catch (const InputError& e) {
      raise(g_input, e.what(), [](py::object&) {});
    } catch (const Error& e) {
      PyObject* type = e.kind() == ErrorKind::kSingularity ? g_singular
                       : e.kind() == ErrorKind::kLimit     ? g_limit
                       : e.kind() == ErrorKind::kConfig    ? g_config
                       : e.kind() == ErrorKind::kInput     ? g_input
                                                           : g_error;
      raise(type, e.what(), [type](py::object& x) {
        if (type ==
            g_limit)  // a limit error without the value (an unreachable target): the fields exist, empty
          for (const char* f : {"quantity", "value", "lower", "upper"}) x.attr(f) = py::none();
      });
    }
  });

  python::bind_core(m);
  python::bind_subreflector(m);
  python::bind_xy(m);
  python::bind_drives(m);
  python::bind_motion(m);
  python::bind_operations(m);
}
