// Bindings of the PointNet++ grouping kernels.
#include <pybind11/pybind11.h>

#include "sprintblur/grouping.hpp"

namespace py = pybind11;

void bind_grouping(py::module_& m) { (void)m; }
