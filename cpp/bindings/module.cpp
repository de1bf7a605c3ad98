// The compiled core of sprintblur. Each bind_* file registers one concept.
#include <exception>
#include <stdexcept>

#include <pybind11/pybind11.h>

namespace py = pybind11;

void bind_filters(py::module_& m);
void bind_grouping(py::module_& m);
void bind_clustering(py::module_& m);
void bind_deskew(py::module_& m);
void bind_background(py::module_& m);
void bind_mounting(py::module_& m);

PYBIND11_MODULE(_core, m) {
  m.doc() = "sprintblur C++ core: neighbour index, outlier removal, motion-blur correction";
  // The core reports bad input as std::invalid_argument: a ValueError in Python. Other standard
  // exceptions keep pybind11's own translation (std::runtime_error: RuntimeError, ...).
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const std::invalid_argument& e) {
      PyErr_SetString(PyExc_ValueError, e.what());
    }
  });
  bind_filters(m);
  bind_grouping(m);
  bind_clustering(m);
  bind_deskew(m);
  bind_background(m);
  bind_mounting(m);
}
