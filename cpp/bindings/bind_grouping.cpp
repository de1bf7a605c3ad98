// Bindings of the PointNet++ grouping kernels. Inputs are float32 (batch, n, 3) arrays (torch
// tensors pass through .numpy() without a copy); the kernels run without the GIL.
#include <climits>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include "common.hpp"
#include "sprintblur/grouping.hpp"
#include "sprintblur/limits.hpp"

namespace py = pybind11;

namespace {

using FloatArray = py::array_t<float, py::array::c_style | py::array::forcecast>;
using IndexArray = py::array_t<std::int64_t, py::array::c_style | py::array::forcecast>;
using sprintblur::bindings::int_arg;
using sprintblur::bindings::real_arg;
using sprintblur::bindings::short_repr;
using sprintblur::bindings::threads_arg;

// The ball query's output is allocated before the kernel runs: one far larger than any
// PointNet++ batch needs (2^28 indices, 2 GiB) is refused instead of taking the memory.
constexpr long long kMaxGroupIndices = 1LL << 28;

template <class Array>
Array array_arg(const py::object& obj, const char* name) {
  Array a = Array::ensure(obj);
  if (!a) throw py::value_error(std::string(name) + " must be a numeric array, got " + short_repr(obj));
  return a;
}

void check_cloud_batch(const FloatArray& a, const char* name) {
  if (a.ndim() != 3 || a.shape(2) != 3)
    throw py::value_error(std::string(name) + " must have shape (batch, n, 3), got ndim " +
                          std::to_string(a.ndim()) +
                          (a.ndim() >= 1 ? " with last dimension " + std::to_string(a.shape(a.ndim() - 1)) : ""));
  sprintblur::check_coordinates(a.data(), static_cast<std::size_t>(a.size()) / 3, std::string(name) + " (flat)");
}

py::array_t<std::int64_t> fps(const py::object& xyz_obj, const py::object& m_obj, py::object start,
                              const py::object& threads_obj) {
  const FloatArray xyz = array_arg<FloatArray>(xyz_obj, "xyz");
  check_cloud_batch(xyz, "xyz");
  const std::size_t b = xyz.shape(0), n = xyz.shape(1);
  const long long m = int_arg(m_obj, "m", 0, LLONG_MAX);
  const int threads = threads_arg(threads_obj);
  if (n == 0) throw py::value_error("xyz has no points");
  if (static_cast<std::size_t>(m) > n)
    throw py::value_error("m (" + std::to_string(m) + ") exceeds the number of points (" + std::to_string(n) + ")");
  IndexArray st;
  const std::int64_t* sp = nullptr;
  if (!start.is_none()) {
    st = IndexArray::ensure(start);
    if (!st || st.ndim() != 1 || static_cast<std::size_t>(st.shape(0)) != b)
      throw py::value_error("start must be a 1-D integer array of length batch (" + std::to_string(b) + ")");
    sp = st.data();
    for (std::size_t i = 0; i < b; ++i)
      if (sp[i] < 0 || static_cast<std::size_t>(sp[i]) >= n)
        throw py::value_error("start[" + std::to_string(i) + "] = " + std::to_string(sp[i]) +
                              " is out of range [0, " + std::to_string(n) + ")");
  }
  py::array_t<std::int64_t> out({b, static_cast<std::size_t>(m)});
  std::int64_t* po = out.mutable_data();
  const float* px = xyz.data();
  {
    py::gil_scoped_release release;
    sprintblur::farthest_point_sample(px, b, n, static_cast<std::size_t>(m), sp, po, threads);
  }
  return out;
}

py::array_t<std::int64_t> ballq(const py::object& xyz_obj, const py::object& centers_obj,
                                const py::object& radius_obj, const py::object& k_obj,
                                const py::object& threads_obj) {
  const FloatArray xyz = array_arg<FloatArray>(xyz_obj, "xyz");
  const FloatArray centers = array_arg<FloatArray>(centers_obj, "centers");
  const double radius = real_arg(radius_obj, "radius");
  const long long k = int_arg(k_obj, "k", 1, kMaxGroupIndices);
  const int threads = threads_arg(threads_obj);
  check_cloud_batch(xyz, "xyz");
  check_cloud_batch(centers, "centers");
  const std::size_t b = xyz.shape(0), n = xyz.shape(1), m = centers.shape(1);
  if (static_cast<std::size_t>(centers.shape(0)) != b)
    throw py::value_error("centers has batch " + std::to_string(centers.shape(0)) + " but xyz has " +
                          std::to_string(b));
  if (n == 0) throw py::value_error("xyz has no points");
  sprintblur::check_radius(radius, "radius", false);
  if (m * b != 0 && static_cast<std::size_t>(k) > static_cast<std::size_t>(kMaxGroupIndices) / (m * b))
    throw py::value_error("k = " + std::to_string(k) + " for " + std::to_string(b) + " x " + std::to_string(m) +
                          " centres needs more than 2^28 output indices");
  py::array_t<std::int64_t> out({b, m, static_cast<std::size_t>(k)});
  std::int64_t* po = out.mutable_data();
  const float* px = xyz.data();
  const float* pc = centers.data();
  {
    py::gil_scoped_release release;
    sprintblur::ball_query(px, b, n, pc, m, static_cast<float>(radius), static_cast<std::size_t>(k), po, threads);
  }
  return out;
}

py::array_t<float> gather(const py::object& src_obj, const py::object& idx_obj, const py::object& threads_obj) {
  const FloatArray src = array_arg<FloatArray>(src_obj, "src");
  const IndexArray idx = array_arg<IndexArray>(idx_obj, "idx");
  const int threads = threads_arg(threads_obj);
  if (src.ndim() != 3) throw py::value_error("src must have shape (batch, n, c), got ndim " + std::to_string(src.ndim()));
  if (idx.ndim() < 2 || idx.shape(0) != src.shape(0))
    throw py::value_error("idx must have shape (batch, ...) with the batch of src");
  const std::size_t b = src.shape(0), n = src.shape(1), c = src.shape(2);
  std::size_t count = 1;
  for (py::ssize_t d = 1; d < idx.ndim(); ++d) count *= static_cast<std::size_t>(idx.shape(d));
  const std::int64_t* pi = idx.data();
  for (std::size_t t = 0; t < b * count; ++t)
    if (pi[t] < 0 || static_cast<std::size_t>(pi[t]) >= n)
      throw py::value_error("idx contains " + std::to_string(pi[t]) + ", outside [0, " + std::to_string(n) + ")");
  std::vector<py::ssize_t> shape(idx.shape(), idx.shape() + idx.ndim());
  shape.push_back(static_cast<py::ssize_t>(c));
  py::array_t<float> out(shape);
  float* po = out.mutable_data();
  const float* ps = src.data();
  {
    py::gil_scoped_release release;
    sprintblur::gather_rows(ps, b, n, c, pi, count, po, threads);
  }
  return out;
}

}  // namespace

void bind_grouping(py::module_& m) {
  m.def("farthest_point_sample", &fps, py::arg("xyz"), py::arg("m"), py::arg("start") = py::none(),
        py::arg("threads") = 0,
        "Farthest-point sampling of m indices per cloud of a float32 (batch, n, 3) array; the first "
        "pick is start[b] (default 0), ties go to the lowest index. Returns int64 (batch, m). "
        "threads = 0 uses every core.");
  m.def("ball_query", &ballq, py::arg("xyz"), py::arg("centers"), py::arg("radius"), py::arg("k"),
        py::arg("threads") = 0,
        "For each centre (batch, m, 3), the first k indices in index order of the points of xyz "
        "(batch, n, 3) with squared distance <= radius^2; short groups repeat their first index, an "
        "empty ball takes the nearest point. Returns int64 (batch, m, k).");
  m.def("gather_rows", &gather, py::arg("src"), py::arg("idx"), py::arg("threads") = 0,
        "out[b, ..., :] = src[b, idx[b, ...], :] for float32 src (batch, n, c) and int64 idx (batch, ...).");
}
