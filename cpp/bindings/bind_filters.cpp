// Bindings of the neighbour index, statistical outlier removal and the centroid correction.
// Heavy work runs without the GIL; outputs are allocated before it is released.
#include <algorithm>
#include <cstdint>
#include <memory>
#include <numeric>
#include <string>
#include <vector>

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "common.hpp"
#include "sprintblur/correction.hpp"
#include "sprintblur/neighbor_index.hpp"
#include "sprintblur/outlier_removal.hpp"
#include "sprintblur/parallel.hpp"
#include "sprintblur/pcl_reference.hpp"

namespace py = pybind11;
using namespace sprintblur;
using sprintblur::bindings::PointsArray;
using sprintblur::bindings::view_points;

namespace {

SorDefinition parse_definition(const std::string& name) {
  if (name == "pcl") return SorDefinition::Pcl;
  if (name == "open3d") return SorDefinition::Open3d;
  throw py::value_error("definition must be 'pcl' or 'open3d', got '" + name + "'");
}

// A kd-tree that owns a copy of its points, for use from Python.
class PyNeighborIndex {
 public:
  explicit PyNeighborIndex(const PointsArray& points) {
    CloudView v = view_points(points);
    data_.assign(v.data, v.data + 3 * v.size);
    py::gil_scoped_release release;
    index_ = std::make_unique<NeighborIndex>(CloudView{data_.data(), v.size});
  }
  std::size_t size() const { return index_->size(); }

  py::tuple knn(const PointsArray& queries, int k) const {
    CloudView q = view_points(queries, "queries");
    if (k < 1 || static_cast<std::size_t>(k) > size())
      throw py::value_error("k must be in [1, " + std::to_string(size()) + "], got " + std::to_string(k));
    const std::size_t kk = static_cast<std::size_t>(k);
    py::array_t<std::int64_t> idx({q.size, kk});
    py::array_t<double> dist({q.size, kk});
    std::int64_t* pi = idx.mutable_data();
    double* pd = dist.mutable_data();
    {
      py::gil_scoped_release release;
      std::vector<std::size_t> tmp(kk);
      for (std::size_t i = 0; i < q.size; ++i) {
        index_->knn(q.point(i), kk, tmp.data(), pd + i * kk);
        for (std::size_t j = 0; j < kk; ++j) {
          pi[i * kk + j] = static_cast<std::int64_t>(tmp[j]);
          pd[i * kk + j] = std::sqrt(pd[i * kk + j]);
        }
      }
    }
    return py::make_tuple(idx, dist);
  }

  py::array_t<std::int64_t> radius(const PointsArray& query, double r) const {
    CloudView q = view_point(query);
    if (std::isnan(r) || r < 0) throw py::value_error("r must be >= 0, got " + std::to_string(r));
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

  py::array_t<std::int64_t> box(const PointsArray& lo, const PointsArray& hi) const {
    CloudView l = view_point(lo), h = view_point(hi);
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
  static CloudView view_point(const PointsArray& a) {
    if (a.size() != 3) throw py::value_error("a query point must have 3 coordinates");
    return CloudView{a.data(), 1};
  }
  std::vector<double> data_;
  std::unique_ptr<NeighborIndex> index_;
};

struct SorOutput {
  py::array_t<bool> keep;
  py::array_t<double> mean_distance;
  double threshold = 0.0;
};

void run_sor(CloudView cloud, int k, double std_ratio, SorDefinition def, int threads, bool* keep,
             double* mean, double& threshold) {
  NeighborIndex index(cloud);
  SorResult r = statistical_outlier_removal(index, k, std_ratio, def, threads);
  std::copy(r.keep.begin(), r.keep.end(), keep);
  std::copy(r.mean_distance.begin(), r.mean_distance.end(), mean);
  threshold = r.threshold;
}

py::tuple sor_single(const PointsArray& points, int k, double std_ratio, const std::string& definition,
                     int threads) {
  const SorDefinition def = parse_definition(definition);
  CloudView cloud = view_points(points);
  py::array_t<bool> keep(cloud.size);
  py::array_t<double> mean(cloud.size);
  double threshold = 0.0;
  {
    py::gil_scoped_release release;
    run_sor(cloud, k, std_ratio, def, threads, keep.mutable_data(), mean.mutable_data(), threshold);
  }
  return py::make_tuple(keep, mean, threshold);
}

py::list sor_batch(const std::vector<PointsArray>& frames, int k, double std_ratio,
                   const std::string& definition, int threads) {
  const SorDefinition def = parse_definition(definition);
  std::vector<CloudView> views;
  std::vector<py::array_t<bool>> keeps;
  std::vector<py::array_t<double>> means;
  for (std::size_t f = 0; f < frames.size(); ++f) {
    views.push_back(view_points(frames[f], ("frame " + std::to_string(f)).c_str()));
    keeps.emplace_back(views.back().size);
    means.emplace_back(views.back().size);
  }
  std::vector<bool*> keep_ptr;
  std::vector<double*> mean_ptr;
  for (std::size_t f = 0; f < frames.size(); ++f) {
    keep_ptr.push_back(keeps[f].mutable_data());
    mean_ptr.push_back(means[f].mutable_data());
  }
  std::vector<double> thresholds(frames.size(), 0.0);
  {
    py::gil_scoped_release release;
    parallel_for(frames.size(), threads, 1, [&](std::size_t begin, std::size_t end) {
      for (std::size_t f = begin; f < end; ++f) {
        try {
          run_sor(views[f], k, std_ratio, def, 1, keep_ptr[f], mean_ptr[f], thresholds[f]);
        } catch (const std::invalid_argument& e) {
          throw std::invalid_argument("frame " + std::to_string(f) + ": " + e.what());
        }
      }
    });
  }
  py::list out;
  for (std::size_t f = 0; f < frames.size(); ++f) out.append(py::make_tuple(keeps[f], means[f], thresholds[f]));
  return out;
}

py::tuple correct_single(const PointsArray& points, double r_t, double y_t, double z_t, int threads) {
  CloudView cloud = view_points(points);
  const CorrectionRegion region{r_t, y_t, z_t};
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

py::list correct_batch(const std::vector<PointsArray>& frames, const std::vector<double>& r_t,
                       const std::vector<double>& y_t, const std::vector<double>& z_t, int threads) {
  const std::size_t nf = frames.size();
  if (r_t.size() != nf || y_t.size() != nf || z_t.size() != nf)
    throw py::value_error("r_t, y_t and z_t need one value per frame (" + std::to_string(nf) + ")");
  std::vector<CloudView> views;
  std::vector<CorrectionRegion> regions;
  std::vector<py::array_t<double>> outs;
  std::vector<py::array_t<std::uint32_t>> counts;
  for (std::size_t f = 0; f < nf; ++f) {
    views.push_back(view_points(frames[f], ("frame " + std::to_string(f)).c_str()));
    regions.push_back({r_t[f], y_t[f], z_t[f]});
    try {
      validate_region(regions.back());
    } catch (const std::invalid_argument& e) {
      throw py::value_error("frame " + std::to_string(f) + ": " + e.what());
    }
    outs.emplace_back(std::vector<py::ssize_t>{static_cast<py::ssize_t>(views.back().size), 3});
    counts.emplace_back(views.back().size);
  }
  std::vector<double*> out_ptr;
  std::vector<std::uint32_t*> count_ptr;
  for (std::size_t f = 0; f < nf; ++f) {
    out_ptr.push_back(outs[f].mutable_data());
    count_ptr.push_back(counts[f].mutable_data());
  }
  {
    py::gil_scoped_release release;
    parallel_for(nf, threads, 1, [&](std::size_t begin, std::size_t end) {
      for (std::size_t f = begin; f < end; ++f) {
        constrained_centroid(views[f], regions[f], out_ptr[f], count_ptr[f], 1);
      }
    });
  }
  py::list result;
  for (std::size_t f = 0; f < nf; ++f) result.append(py::make_tuple(outs[f], counts[f]));
  return result;
}

py::array_t<bool> pcl_sor(const PointsArray& points, int k, double std_ratio) {
  CloudView cloud = view_points(points);
  if (k < 1) throw py::value_error("k must be at least 1");
  std::vector<std::uint8_t> mask;
  {
    py::gil_scoped_release release;
    mask = pcl_statistical_outlier_mask(cloud, k, std_ratio);
  }
  py::array_t<bool> out(mask.size());
  std::copy(mask.begin(), mask.end(), out.mutable_data());
  return out;
}

}  // namespace

void bind_filters(py::module_& m) {
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const std::invalid_argument& e) {
      PyErr_SetString(PyExc_ValueError, e.what());
    }
  });

  py::class_<PyNeighborIndex>(m, "NeighborIndex",
                              "kd-tree (nanoflann) over a copy of an (N, 3) array")
      .def(py::init<const PointsArray&>(), py::arg("points"))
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
  m.def("statistical_outlier_removal_batch", &sor_batch, py::arg("frames"), py::arg("k"),
        py::arg("std_ratio"), py::arg("definition") = "pcl", py::arg("threads") = 0,
        "statistical_outlier_removal on many frames, in parallel over frames");
  m.def("constrained_centroid", &correct_single, py::arg("points"), py::arg("r_t"), py::arg("y_t"),
        py::arg("z_t"), py::arg("threads") = 1, "(corrected points, neighbour count per point)");
  m.def("constrained_centroid_batch", &correct_batch, py::arg("frames"), py::arg("r_t"),
        py::arg("y_t"), py::arg("z_t"), py::arg("threads") = 0,
        "constrained_centroid on many frames, in parallel over frames");
  m.def("pcl_statistical_outlier_mask", &pcl_sor, py::arg("points"), py::arg("k"),
        py::arg("std_ratio"), "keep mask of PCL's own pcl::StatisticalOutlierRemoval (float cloud)");
}
