// Bindings of the mounting transform.
#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include "common.hpp"
#include "sprintblur/mounting.hpp"

namespace py = pybind11;
using namespace sprintblur::bindings;

void bind_mounting(py::module_& m) {
  m.def(
      "track_returns",
      [](const py::object& points_obj, const py::object& rotation_obj, const py::object& shift_obj) {
        const PointsArray points = points_arg(points_obj, "points");
        if (points.ndim() != 2 || points.shape(1) != 3)
          throw py::value_error("points must have shape (N, 3), got ndim " + std::to_string(points.ndim()));
        PointsArray rotation, shift;
        const bool turn = !rotation_obj.is_none();
        if (turn) {
          rotation = points_arg(rotation_obj, "rotation");
          shift = points_arg(shift_obj, "shift");
          if (rotation.ndim() != 2 || rotation.shape(0) != 3 || rotation.shape(1) != 3)
            throw py::value_error("rotation must have shape (3, 3)");
          if (shift.ndim() != 1 || shift.shape(0) != 3) throw py::value_error("shift must have shape (3,)");
          for (int i = 0; i < 9; ++i)
            if (!std::isfinite(rotation.data()[i])) throw py::value_error("rotation must be finite");
          for (int i = 0; i < 3; ++i)
            if (!std::isfinite(shift.data()[i])) throw py::value_error("shift must be finite");
        }
        const std::size_t n = static_cast<std::size_t>(points.shape(0));
        std::vector<std::int64_t> rows;
        {
          py::gil_scoped_release release;
          rows = sprintblur::return_rows(points.data(), n);
        }
        py::array_t<double> out({static_cast<py::ssize_t>(rows.size()), py::ssize_t{3}});
        py::array_t<std::int64_t> index(static_cast<py::ssize_t>(rows.size()));
        double* o = out.mutable_data();
        std::int64_t* ix = index.mutable_data();
        {
          py::gil_scoped_release release;
          std::copy(rows.begin(), rows.end(), ix);
          sprintblur::transform_rows(points.data(), rows.data(), rows.size(), turn ? rotation.data() : nullptr,
                                     turn ? shift.data() : nullptr, o);
        }
        return py::make_tuple(out, index);
      },
      py::arg("points"), py::arg("rotation") = py::none(), py::arg("shift") = py::none(),
      "(rotation @ p + shift for the real returns, their rows): rows finite and not (0, 0, 0)");
}
