// Bindings of Euclidean clustering.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include "common.hpp"
#include "sprintblur/clustering.hpp"

namespace py = pybind11;
using namespace sprintblur::bindings;

void bind_clustering(py::module_& m) {
  m.def(
      "euclidean_clusters",
      [](const py::object& points_obj, const py::object& tolerance_obj, const py::object& min_size_obj) {
        const PointsArray points = points_arg(points_obj, "points");
        sprintblur::CloudView cloud = view_points(points);
        const double tolerance = real_arg(tolerance_obj, "tolerance");
        const auto min_size = static_cast<std::size_t>(int_arg(min_size_obj, "min_size", 0, LLONG_MAX));
        std::vector<std::int32_t> labels;
        {
          py::gil_scoped_release release;
          labels = sprintblur::euclidean_clusters(cloud, tolerance, min_size);
        }
        return py::array_t<std::int32_t>(labels.size(), labels.data());
      },
      py::arg("points"), py::arg("tolerance"), py::arg("min_size") = 1,
      "cluster label per point (0 = largest cluster), -1 for clusters below min_size");
}
