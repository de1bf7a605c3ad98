#pragma once
// Shared helpers of the bindings: Python arguments turned into checked C++ values. Arguments
// are taken as Python objects and converted here, so that a wrong type or an out-of-range
// value gives a ValueError naming the argument rather than pybind11's signature dump.
#include <climits>
#include <cmath>
#include <string>

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include "sprintblur/cloud.hpp"
#include "sprintblur/limits.hpp"

namespace sprintblur::bindings {

namespace py = pybind11;

// Any float dtype and any strides are accepted; forcecast makes a C-contiguous float64 copy
// only when the input is not one already.
using PointsArray = py::array_t<double, py::array::c_style | py::array::forcecast>;

// A short repr for messages (arrays and long strings are cut).
inline std::string short_repr(py::handle obj) {
  std::string s = py::repr(obj).cast<std::string>();
  return s.size() > 60 ? s.substr(0, 57) + "..." : s;
}

// An integer argument (Python int or NumPy integer; bool and float refused) in [lo, hi].
inline long long int_arg(py::handle obj, const std::string& name, long long lo, long long hi,
                         const std::string& note = "") {
  const std::string range = name + " must be " + std::to_string(lo) + ".." + std::to_string(hi) + note;
  if (PyBool_Check(obj.ptr())) throw py::value_error(range + ", got " + short_repr(obj));
  PyObject* index = PyNumber_Index(obj.ptr());
  if (index == nullptr) {
    PyErr_Clear();
    throw py::value_error(name + " must be an integer, got " + short_repr(obj));
  }
  int overflow = 0;
  const long long v = PyLong_AsLongLongAndOverflow(index, &overflow);
  const bool failed = v == -1 && PyErr_Occurred();
  if (failed) PyErr_Clear();
  const std::string shown = short_repr(index);
  Py_DECREF(index);
  if (failed || overflow != 0 || v < lo || v > hi) throw py::value_error(range + ", got " + shown);
  return v;
}

inline int threads_arg(py::handle obj) {
  return static_cast<int>(int_arg(obj, "threads", 0, kThreadLimit, " (0 = every core)"));
}

// A real argument: a Python or NumPy number (strings refused); range checks are the caller's.
inline double real_arg(py::handle obj, const std::string& name) {
  if (PyBool_Check(obj.ptr()) || PyUnicode_Check(obj.ptr()) || PyBytes_Check(obj.ptr()))
    throw py::value_error(name + " must be a number, got " + short_repr(obj));
  const double v = PyFloat_AsDouble(obj.ptr());
  if (v == -1.0 && PyErr_Occurred()) {
    PyErr_Clear();
    throw py::value_error(name + " must be a number representable as a double, got " + short_repr(obj));
  }
  return v;
}

// Any array-like of real numbers as a C-contiguous float64 array (no copy when it is one).
inline PointsArray points_arg(py::handle obj, const std::string& name) {
  PointsArray a = PointsArray::ensure(obj);
  if (!a) throw py::value_error(name + " must be an array of real numbers, got " + short_repr(obj));
  return a;
}

// An (N, 3) array as a CloudView; coordinates checked against sprintblur/limits.hpp.
inline CloudView view_points(const PointsArray& a, const std::string& name = "points") {
  if (a.ndim() != 2 || a.shape(1) != 3)
    throw py::value_error(name + " must have shape (N, 3), got ndim " + std::to_string(a.ndim()) +
                          (a.ndim() >= 2 ? " with " + std::to_string(a.shape(1)) + " columns" : ""));
  CloudView view{a.data(), static_cast<std::size_t>(a.shape(0))};
  check_coordinates(view.data, view.size, name);
  return view;
}

}  // namespace sprintblur::bindings
