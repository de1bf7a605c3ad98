// Bindings of Euclidean clustering.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include "common.hpp"
#include "sprintblur/clustering.hpp"

namespace py = pybind11;
using sprintblur::bindings::PointsArray;
using sprintblur::bindings::view_points;

void bind_clustering(py::module_& m) {
  m.def(
      "euclidean_clusters",
      [](const PointsArray& points, double tolerance, std::size_t min_size) {
        sprintblur::CloudView cloud = view_points(points);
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
