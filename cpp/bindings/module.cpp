// The compiled core of sprintblur. Each bind_* file registers one concept.
#include <pybind11/pybind11.h>

namespace py = pybind11;

void bind_filters(py::module_& m);
void bind_grouping(py::module_& m);
void bind_clustering(py::module_& m);
void bind_deskew(py::module_& m);

PYBIND11_MODULE(_core, m) {
  m.doc() = "sprintblur C++ core: neighbour index, outlier removal, motion-blur correction";
  bind_filters(m);
  bind_grouping(m);
  bind_clustering(m);
  bind_deskew(m);
}
