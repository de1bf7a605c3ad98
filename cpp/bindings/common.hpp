#pragma once
// Shared helpers of the bindings: turning NumPy arrays into validated CloudViews.
#include <cmath>
#include <string>

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include "sprintblur/cloud.hpp"

namespace sprintblur::bindings {

namespace py = pybind11;

// Any float dtype and any strides are accepted; forcecast makes a C-contiguous float64 copy
// only when the input is not one already.
using PointsArray = py::array_t<double, py::array::c_style | py::array::forcecast>;

inline CloudView view_points(const PointsArray& a, const char* name = "points") {
  if (a.ndim() != 2 || a.shape(1) != 3)
    throw py::value_error(std::string(name) + " must have shape (N, 3), got ndim " +
                          std::to_string(a.ndim()) +
                          (a.ndim() >= 2 ? " with " + std::to_string(a.shape(1)) + " columns" : ""));
  CloudView view{a.data(), static_cast<std::size_t>(a.shape(0))};
  for (std::size_t i = 0; i < 3 * view.size; ++i)
    if (!std::isfinite(view.data[i]))
      throw py::value_error(std::string(name) + " contains NaN or inf (row " + std::to_string(i / 3) + ")");
  return view;
}

}  // namespace sprintblur::bindings
