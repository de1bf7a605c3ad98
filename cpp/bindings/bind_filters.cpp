// Bindings of the neighbour index, statistical outlier removal and the centroid correction.
// Heavy work runs without the GIL; outputs are allocated before it is released.
#include <algorithm>
#include <climits>
#include <cmath>
#include <cstdint>
#include <memory>
#include <numeric>
#include <stdexcept>
#include <string>
#include <vector>

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "common.hpp"
#include "sprintblur/frame_sequence.hpp"
#include "sprintblur/correction.hpp"
#include "sprintblur/neighbor_index.hpp"
#include "sprintblur/outlier_removal.hpp"
#ifdef SPRINTBLUR_PCL_REFERENCE
#include "sprintblur/pcl_reference.hpp"
#endif

namespace py = pybind11;
using namespace sprintblur;
using sprintblur::bindings::int_arg;
using sprintblur::bindings::points_arg;
using sprintblur::bindings::PointsArray;
using sprintblur::bindings::real_arg;
using sprintblur::bindings::threads_arg;
using sprintblur::bindings::view_points;

namespace {

SorDefinition parse_definition(const py::object& obj) {
  if (py::isinstance<py::str>(obj)) {
    const std::string name = obj.cast<std::string>();
    if (name == "pcl") return SorDefinition::Pcl;
    if (name == "open3d") return SorDefinition::Open3d;
  }
  throw py::value_error("definition must be 'pcl' or 'open3d', got " + bindings::short_repr(obj));
}

// A kd-tree that owns a copy of its points, for use from Python.
class PyNeighborIndex {
 public:
  explicit PyNeighborIndex(const py::object& points_obj) {
    const PointsArray points = points_arg(points_obj, "points");
    CloudView v = view_points(points);
    data_.assign(v.data, v.data + 3 * v.size);
    py::gil_scoped_release release;
    index_ = std::make_unique<NeighborIndex>(CloudView{data_.data(), v.size});
  }
  std::size_t size() const { return index_->size(); }

  py::tuple knn(const py::object& queries_obj, const py::object& k_obj) const {
    const PointsArray queries = points_arg(queries_obj, "queries");
    CloudView q = view_points(queries, "queries");
    if (size() == 0) throw py::value_error("the index is empty: no neighbours to find");
    const std::size_t kk = static_cast<std::size_t>(int_arg(k_obj, "k", 1, static_cast<long long>(size())));
    py::array_t<std::int64_t> idx({q.size, kk});
    py::array_t<double> dist({q.size, kk});
    std::int64_t* pi = idx.mutable_data();
    double* pd = dist.mutable_data();
    {
      py::gil_scoped_release release;
      index_->knn_rows(q, kk, pi, pd);
    }
    return py::make_tuple(idx, dist);
  }

  py::array_t<std::int64_t> radius(const py::object& query_obj, const py::object& r_obj) const {
    const PointsArray query = points_arg(query_obj, "query");
    CloudView q = view_point(query, "query");
    const double r = real_arg(r_obj, "r");
    check_radius(r, "r", true);
    std::vector<std::pair<std::size_t, double>> hits;
    {
      py::gil_scoped_release release;
      index_->radius(q.point(0), r, hits);
    }
    std::vector<std::int64_t> out;
    out.reserve(hits.size());
    for (auto& h : hits) out.push_back(static_cast<std::int64_t>(h.first));
    std::sort(out.begin(), out.end());
    return py::array_t<std::int64_t>(out.size(), out.data());
  }

  py::array_t<std::int64_t> box(const py::object& lo_obj, const py::object& hi_obj) const {
    const PointsArray lo = points_arg(lo_obj, "lo"), hi = points_arg(hi_obj, "hi");
    CloudView l = view_point(lo, "lo", true), h = view_point(hi, "hi", true);
    std::vector<std::int64_t> out;
    {
      py::gil_scoped_release release;
      index_->for_each_in_box(l.point(0), h.point(0),
                              [&](std::size_t i, const double*) { out.push_back(static_cast<std::int64_t>(i)); });
    }
    std::sort(out.begin(), out.end());
    return py::array_t<std::int64_t>(out.size(), out.data());
  }

 private:
  // One point; box bounds may be infinite (an open side) but never NaN.
  static CloudView view_point(const PointsArray& a, const std::string& name, bool bound = false) {
    if (a.size() != 3) throw py::value_error(name + " must have 3 coordinates, got " + std::to_string(a.size()));
    const double* p = a.data();
    if (bound) {
      for (int i = 0; i < 3; ++i)
        if (std::isnan(p[i])) throw py::value_error(name + " contains NaN");
    } else {
      check_coordinates(p, 1, name);
    }
    return CloudView{p, 1};
  }
  std::vector<double> data_;
  std::unique_ptr<NeighborIndex> index_;
};

// SOR's k as an int; the core checks it against the cloud's size.
int sor_k(const py::object& k) { return static_cast<int>(int_arg(k, "k", 1, INT_MAX - 1)); }

py::tuple sor_single(const py::object& points_obj, const py::object& k_obj, const py::object& ratio_obj,
                     const py::object& definition, const py::object& threads_obj) {
  const SorDefinition def = parse_definition(definition);
  const PointsArray points = points_arg(points_obj, "points");
  CloudView cloud = view_points(points);
  const int k = sor_k(k_obj);
  const double std_ratio = real_arg(ratio_obj, "std_ratio");
  const int threads = threads_arg(threads_obj);
  py::array_t<bool> keep(cloud.size);
  py::array_t<double> mean(cloud.size);
  double threshold = 0.0;
  {
    py::gil_scoped_release release;
    statistical_outlier_removal_into(cloud, k, std_ratio, def,
                                     SorOutput{keep.mutable_data(), mean.mutable_data(), &threshold}, threads);
  }
  return py::make_tuple(keep, mean, threshold);
}

// Each item of a sequence of frames as a float64 array.
std::vector<PointsArray> frames_arg(const py::object& obj) {
  if (!py::isinstance<py::sequence>(obj) || py::isinstance<py::str>(obj))
    throw py::value_error("frames must be a sequence of (N, 3) arrays, got " + bindings::short_repr(obj));
  std::vector<PointsArray> out;
  const py::sequence seq = py::reinterpret_borrow<py::sequence>(obj);
  for (std::size_t f = 0; f < seq.size(); ++f) out.push_back(points_arg(seq[f], "frame " + std::to_string(f)));
  return out;
}

// One real per frame.
std::vector<double> per_frame_arg(const py::object& obj, const char* name) {
  if (!py::isinstance<py::sequence>(obj) || py::isinstance<py::str>(obj))
    throw py::value_error(std::string(name) + " must be a sequence of numbers, got " + bindings::short_repr(obj));
  std::vector<double> out;
  const py::sequence seq = py::reinterpret_borrow<py::sequence>(obj);
  for (std::size_t f = 0; f < seq.size(); ++f)
    out.push_back(real_arg(seq[f], std::string(name) + "[" + std::to_string(f) + "]"));
  return out;
}

py::list sor_frames(const py::object& frames_obj, const py::object& k_obj, const py::object& ratio_obj,
                   const py::object& definition, const py::object& threads_obj) {
  const SorDefinition def = parse_definition(definition);
  const std::vector<PointsArray> frames = frames_arg(frames_obj);
  const int k = sor_k(k_obj);
  const double std_ratio = real_arg(ratio_obj, "std_ratio");
  const int threads = threads_arg(threads_obj);
  std::vector<CloudView> views;
  std::vector<py::array_t<bool>> keeps;
  std::vector<py::array_t<double>> means;
  for (std::size_t f = 0; f < frames.size(); ++f) {
    views.push_back(view_points(frames[f], "frame " + std::to_string(f)));
    keeps.emplace_back(views.back().size);
    means.emplace_back(views.back().size);
  }
  std::vector<double> thresholds(frames.size(), 0.0);
  std::vector<SorOutput> outputs;
  for (std::size_t f = 0; f < frames.size(); ++f)
    outputs.push_back({keeps[f].mutable_data(), means[f].mutable_data(), &thresholds[f]});
  {
    py::gil_scoped_release release;
    statistical_outlier_removal_frames(views, k, std_ratio, def, outputs, threads);
  }
  py::list out;
  for (std::size_t f = 0; f < frames.size(); ++f) out.append(py::make_tuple(keeps[f], means[f], thresholds[f]));
  return out;
}

py::tuple correct_single(const py::object& points_obj, const py::object& r_t, const py::object& y_t,
                         const py::object& z_t, const py::object& threads_obj) {
  const PointsArray points = points_arg(points_obj, "points");
  CloudView cloud = view_points(points);
  const CorrectionRegion region{real_arg(r_t, "r_t"), real_arg(y_t, "y_t"), real_arg(z_t, "z_t")};
  const int threads = threads_arg(threads_obj);
  validate_region(region);
  py::array_t<double> out({cloud.size, std::size_t{3}});
  py::array_t<std::uint32_t> counts(cloud.size);
  double* po = out.mutable_data();
  std::uint32_t* pc = counts.mutable_data();
  {
    py::gil_scoped_release release;
    constrained_centroid(cloud, region, po, pc, threads);
  }
  return py::make_tuple(out, counts);
}

py::list correct_frames(const py::object& frames_obj, const py::object& r_obj, const py::object& y_obj,
                       const py::object& z_obj, const py::object& threads_obj) {
  const std::vector<PointsArray> frames = frames_arg(frames_obj);
  const std::vector<double> r_t = per_frame_arg(r_obj, "r_t"), y_t = per_frame_arg(y_obj, "y_t"),
                            z_t = per_frame_arg(z_obj, "z_t");
  const int threads = threads_arg(threads_obj);
  const std::size_t nf = frames.size();
  if (r_t.size() != nf || y_t.size() != nf || z_t.size() != nf)
    throw py::value_error("r_t, y_t and z_t need one value per frame (" + std::to_string(nf) + ")");
  std::vector<CloudView> views;
  std::vector<CorrectionRegion> regions;
  std::vector<py::array_t<double>> outs;
  std::vector<py::array_t<std::uint32_t>> counts;
  for (std::size_t f = 0; f < nf; ++f) {
    views.push_back(view_points(frames[f], "frame " + std::to_string(f)));
    regions.push_back({r_t[f], y_t[f], z_t[f]});
    outs.emplace_back(std::vector<py::ssize_t>{static_cast<py::ssize_t>(views.back().size), 3});
    counts.emplace_back(views.back().size);
  }
  validate_regions(regions);
  std::vector<CorrectionOutput> outputs;
  for (std::size_t f = 0; f < nf; ++f) outputs.push_back({outs[f].mutable_data(), counts[f].mutable_data()});
  {
    py::gil_scoped_release release;
    constrained_centroid_frames(views, regions, outputs, threads);
  }
  py::list result;
  for (std::size_t f = 0; f < nf; ++f) result.append(py::make_tuple(outs[f], counts[f]));
  return result;
}

py::tuple sor_correct_single(const py::object& points_obj, const py::object& k_obj, const py::object& ratio_obj,
                             const py::object& definition, const py::object& r_t, const py::object& y_t,
                             const py::object& z_t, const py::object& threads_obj) {
  const SorDefinition def = parse_definition(definition);
  const PointsArray points = points_arg(points_obj, "points");
  CloudView cloud = view_points(points);
  const int k = sor_k(k_obj);
  const double std_ratio = real_arg(ratio_obj, "std_ratio");
  const CorrectionRegion region{real_arg(r_t, "r_t"), real_arg(y_t, "y_t"), real_arg(z_t, "z_t")};
  const int threads = threads_arg(threads_obj);
  validate_region(region);
  SorCorrection r;
  {
    py::gil_scoped_release release;
    r = sor_then_correct(cloud, k, std_ratio, def, region, threads);
  }
  py::array_t<bool> keep(r.sor.keep.size());
  std::copy(r.sor.keep.begin(), r.sor.keep.end(), keep.mutable_data());
  py::array_t<double> out({r.counts.size(), std::size_t{3}});
  std::copy(r.corrected.begin(), r.corrected.end(), out.mutable_data());
  py::array_t<std::uint32_t> counts(r.counts.size());
  std::copy(r.counts.begin(), r.counts.end(), counts.mutable_data());
  return py::make_tuple(keep, out, counts);
}

// PCL's own filter, where the module is built with it; the arguments are checked either way, so
// a bad call gives the same ValueError with or without PCL.
py::array_t<bool> pcl_sor(const py::object& points_obj, const py::object& k_obj, const py::object& ratio_obj) {
  const PointsArray points = points_arg(points_obj, "points");
  CloudView cloud = view_points(points);
  const int k = sor_k(k_obj);
  const double std_ratio = real_arg(ratio_obj, "std_ratio");
  check_sor_arguments(cloud.size, k, std_ratio, SorDefinition::Pcl);
#ifdef SPRINTBLUR_PCL_REFERENCE
  std::vector<std::uint8_t> mask;
  {
    py::gil_scoped_release release;
    mask = pcl_statistical_outlier_mask(cloud, k, std_ratio);
  }
  py::array_t<bool> out(mask.size());
  std::copy(mask.begin(), mask.end(), out.mutable_data());
  return out;
#else
  throw std::runtime_error(
      "pcl_statistical_outlier_mask: sprintblur._core was built without PCL's reference filter "
      "(SPRINTBLUR_PCL_REFERENCE=OFF); rebuild with -DSPRINTBLUR_PCL_REFERENCE=ON to compare with PCL");
#endif
}

}  // namespace

void bind_filters(py::module_& m) {
  py::class_<PyNeighborIndex>(m, "NeighborIndex",
                              "kd-tree (nanoflann) over a copy of an (N, 3) array")
      .def(py::init<const py::object&>(), py::arg("points"))
      .def("__len__", &PyNeighborIndex::size)
      .def("knn", &PyNeighborIndex::knn, py::arg("queries"), py::arg("k"),
           "k nearest points of each query: (indices (M, k), distances (M, k)), nearest first")
      .def("radius", &PyNeighborIndex::radius, py::arg("query"), py::arg("r"),
           "sorted indices of the points within distance r of query")
      .def("box", &PyNeighborIndex::box, py::arg("lo"), py::arg("hi"),
           "sorted indices of the points with lo <= p <= hi on every axis");

  m.def("statistical_outlier_removal", &sor_single, py::arg("points"), py::arg("k"),
        py::arg("std_ratio"), py::arg("definition") = "pcl", py::arg("threads") = 1,
        "(keep mask, mean neighbour distance per point, threshold)");
  m.def("statistical_outlier_removal_frames", &sor_frames, py::arg("frames"), py::arg("k"),
        py::arg("std_ratio"), py::arg("definition") = "pcl", py::arg("threads") = 0,
        "statistical_outlier_removal on many frames, in parallel over frames");
  m.def("constrained_centroid", &correct_single, py::arg("points"), py::arg("r_t"), py::arg("y_t"),
        py::arg("z_t"), py::arg("threads") = 1, "(corrected points, neighbour count per point)");
  m.def("constrained_centroid_frames", &correct_frames, py::arg("frames"), py::arg("r_t"),
        py::arg("y_t"), py::arg("z_t"), py::arg("threads") = 0,
        "constrained_centroid on many frames, in parallel over frames");
  m.def("sor_then_correct", &sor_correct_single, py::arg("points"), py::arg("k"), py::arg("std_ratio"),
        py::arg("definition"), py::arg("r_t"), py::arg("y_t"), py::arg("z_t"), py::arg("threads") = 1,
        "SOR, then constrained_centroid on the inliers with a known region: (keep mask, corrected "
        "inliers, neighbour count per inlier)");
  m.def("pcl_statistical_outlier_mask", &pcl_sor, py::arg("points"), py::arg("k"),
        py::arg("std_ratio"),
        "keep mask of PCL's own pcl::StatisticalOutlierRemoval (float cloud); RuntimeError where the module "
        "was built without PCL (see HAS_PCL_REFERENCE)");
#ifdef SPRINTBLUR_PCL_REFERENCE
  m.attr("HAS_PCL_REFERENCE") = true;
#else
  m.attr("HAS_PCL_REFERENCE") = false;
#endif
}
