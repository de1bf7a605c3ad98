// Bindings of the background model (voxel occupancy over time windows).
#include <string>

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include "common.hpp"
#include "sprintblur/background.hpp"

namespace py = pybind11;
using namespace sprintblur::bindings;

namespace {

PointsArray times_arg(const py::object& obj, std::size_t n) {
  PointsArray t = points_arg(obj, "times");
  if (t.ndim() != 1 || static_cast<std::size_t>(t.shape(0)) != n)
    throw py::value_error("times must have shape (" + std::to_string(n) + ",), one a point");
  return t;
}

}  // namespace

void bind_background(py::module_& m) {
  using sprintblur::VoxelOccupancy;
  py::class_<VoxelOccupancy>(m, "VoxelOccupancy",
                             "windows in which each voxel is occupied; points added in stream order, in pieces")
      .def(py::init([](const py::object& voxel_size, const py::object& window, const py::object& t0) {
             return new VoxelOccupancy(real_arg(voxel_size, "voxel_size"), real_arg(window, "window"),
                                       real_arg(t0, "t0"));
           }),
           py::arg("voxel_size"), py::arg("window"), py::arg("t0"))
      .def(
          "add",
          [](VoxelOccupancy& self, const py::object& points_obj, const py::object& times_obj,
             bool return_ids) -> py::object {
            const PointsArray points = points_arg(points_obj, "points");
            const sprintblur::CloudView cloud = view_points(points);
            const PointsArray times = times_arg(times_obj, cloud.size);
            py::array_t<std::uint32_t> ids(static_cast<py::ssize_t>(return_ids ? cloud.size : 0));
            std::uint32_t* out = return_ids ? ids.mutable_data() : nullptr;
            {
              py::gil_scoped_release release;
              self.add(cloud, times.data(), out);
            }
            if (!return_ids) return py::none();
            return std::move(ids);
          },
          py::arg("points"), py::arg("times"), py::arg("return_ids") = false,
          "count the points in; with return_ids, each point's voxel id (for static_of_ids)")
      .def(
          "static_of_ids",
          [](const VoxelOccupancy& self, const py::object& ids_obj, const py::object& fraction) {
            using IdArray = py::array_t<std::uint32_t, py::array::c_style>;
            if (!py::isinstance<IdArray>(ids_obj))
              throw py::value_error("ids must be a uint32 array from add(..., return_ids=True)");
            const IdArray ids = ids_obj.cast<IdArray>();
            if (ids.ndim() != 1) throw py::value_error("ids must be one-dimensional");
            const double f = real_arg(fraction, "static_fraction");
            const std::size_t n = static_cast<std::size_t>(ids.shape(0));
            py::array_t<bool> out(static_cast<py::ssize_t>(n));
            auto* o = reinterpret_cast<std::uint8_t*>(out.mutable_data());
            {
              py::gil_scoped_release release;
              self.static_of_ids(ids.data(), n, f, o);
            }
            return out;
          },
          py::arg("ids"), py::arg("static_fraction"))
      .def_property_readonly("windows", &VoxelOccupancy::windows)
      .def_property_readonly("voxels", &VoxelOccupancy::voxels)
      .def(
          "static_mask",
          [](const VoxelOccupancy& self, const py::object& points_obj, const py::object& fraction,
             int neighbour_axis) {
            const PointsArray points = points_arg(points_obj, "points");
            const sprintblur::CloudView cloud = view_points(points);
            const double f = real_arg(fraction, "static_fraction");
            py::array_t<bool> out(static_cast<py::ssize_t>(cloud.size));
            auto* o = reinterpret_cast<std::uint8_t*>(out.mutable_data());
            {
              py::gil_scoped_release release;
              self.static_mask(cloud, f, o, neighbour_axis);
            }
            return out;
          },
          py::arg("points"), py::arg("static_fraction"), py::arg("neighbour_axis") = -1,
          "True where the point's voxel is static; neighbour_axis 0-2: or a voxel next to it along that axis")
      .def(
          "window_counts",
          [](const VoxelOccupancy& self, const py::object& points_obj) {
            const PointsArray points = points_arg(points_obj, "points");
            const sprintblur::CloudView cloud = view_points(points);
            py::array_t<std::uint32_t> out(static_cast<py::ssize_t>(cloud.size));
            std::uint32_t* o = out.mutable_data();
            {
              py::gil_scoped_release release;
              self.window_counts(cloud, o);
            }
            return out;
          },
          py::arg("points"));
}
