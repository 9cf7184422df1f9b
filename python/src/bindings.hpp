#pragma once
// The Python module's parts, one per concept (bind_*.cpp), and what they share: array helpers. The module is
// a thin front: SI units and radians as in the C++ library, loops over arrays in C++ with the GIL released,
// errors as the library's exceptions (dishmotion.InputError, LimitError, ConfigError, SingularityError).

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <exception>
#include <string>
#include <thread>
#include <vector>

namespace dishmotion::python {

namespace py = pybind11;
using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;

void bind_core(py::module_& m);
void bind_subreflector(py::module_& m);
void bind_xy(py::module_& m);
void bind_drives(py::module_& m);
void bind_motion(py::module_& m);
void bind_operations(py::module_& m);

/// The shape of `a` with its last dimension replaced by `last` (or dropped when last < 0).
inline std::vector<py::ssize_t> shape_with_last(const py::array& a, py::ssize_t last) {
  std::vector<py::ssize_t> s(a.shape(), a.shape() + a.ndim());
  if (!s.empty()) s.pop_back();
  if (last >= 0) s.push_back(last);
  return s;
}

/// Throws InputError unless the last dimension of `a` is `n` (and a has at least one dimension).
void require_last_dimension(const py::array& a, py::ssize_t n, const char* what);

/// Same shape for two arrays (after broadcasting is not supported: they must match), else InputError.
void require_same_shape(const py::array& a, const py::array& b, const char* what);

/// Runs body(begin, end) over [0, count) on the machine's cores (one chunk per core, none below `grain`
/// elements per chunk). Call it with the GIL released. A chunk stops at its first exception; the exception of
/// the lowest-indexed failing chunk is rethrown, so the error names the same element as a serial loop would.
template <class F>
void parallel_for(py::ssize_t count, F&& body, py::ssize_t grain = 16384) {
  const auto cores = static_cast<py::ssize_t>(std::max(1u, std::thread::hardware_concurrency()));
  const py::ssize_t chunks = std::max<py::ssize_t>(1, std::min(cores, count / grain));
  if (chunks == 1) {
    body(py::ssize_t{0}, count);
    return;
  }
  std::vector<std::exception_ptr> errors(static_cast<std::size_t>(chunks));
  std::vector<std::thread> threads;
  for (py::ssize_t c = 0; c < chunks; ++c)
    threads.emplace_back([&, c] {
      try {
        body(count * c / chunks, count * (c + 1) / chunks);
      } catch (...) {
        errors[static_cast<std::size_t>(c)] = std::current_exception();
      }
    });
  for (auto& t : threads) t.join();
  for (const auto& e : errors)
    if (e) std::rethrow_exception(e);
}

}  // namespace dishmotion::python
