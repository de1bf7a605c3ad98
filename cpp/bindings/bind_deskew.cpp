// Bindings of the limbs' residual motion (deskew). Heavy work runs without the GIL.
#include <string>
#include <vector>

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include "common.hpp"
#include "sprintblur/deskew.hpp"

namespace py = pybind11;
using namespace sprintblur;
using sprintblur::bindings::int_arg;
using sprintblur::bindings::points_arg;
using sprintblur::bindings::PointsArray;
using sprintblur::bindings::real_arg;
using sprintblur::bindings::threads_arg;
using sprintblur::bindings::view_points;

namespace {

py::list residual_velocities_py(const py::object& frames_obj, const py::object& t_ref_obj,
                                const py::object& body_obj, const py::object& radius_obj,
                                const py::object& iterations_obj, const py::object& neighbours_obj,
                                const py::object& threads_obj, const py::object& times_obj,
                                const py::object& cell_obj) {
  if (!py::isinstance<py::sequence>(frames_obj) || py::isinstance<py::str>(frames_obj))
    throw py::value_error("frames must be a sequence of (N, 3) arrays, got " + bindings::short_repr(frames_obj));
  const py::sequence seq = py::reinterpret_borrow<py::sequence>(frames_obj);
  std::vector<PointsArray> frames;
  std::vector<CloudView> views;
  for (std::size_t f = 0; f < seq.size(); ++f) frames.push_back(points_arg(seq[f], "frame " + std::to_string(f)));
  for (std::size_t f = 0; f < frames.size(); ++f) views.push_back(view_points(frames[f], "frame " + std::to_string(f)));
  const std::size_t nf = frames.size();
  using Vec = py::array_t<double, py::array::c_style | py::array::forcecast>;
  Vec t_ref = Vec::ensure(t_ref_obj);
  if (!t_ref || t_ref.ndim() != 1 || static_cast<std::size_t>(t_ref.shape(0)) != nf)
    throw py::value_error("t_ref must be one time per frame (" + std::to_string(nf) + ")");
  const PointsArray body = points_arg(body_obj, "body");
  if (body.ndim() != 2 || body.shape(1) != 3 || static_cast<std::size_t>(body.shape(0)) != nf)
    throw py::value_error("body must have shape (" + std::to_string(nf) + ", 3): one position per frame");
  ResidualFlowParams params;
  params.radius = real_arg(radius_obj, "radius");
  params.iterations = static_cast<int>(int_arg(iterations_obj, "iterations", 1, 100));
  params.neighbours = static_cast<int>(int_arg(neighbours_obj, "neighbours", 1, 10));
  params.cell = real_arg(cell_obj, "cell");
  const int threads = threads_arg(threads_obj);
  validate_flow_params(params);
  using Times = py::array_t<double, py::array::c_style | py::array::forcecast>;
  std::vector<Times> times;
  std::vector<const double*> time_ptr;
  if (!times_obj.is_none()) {
    if (!py::isinstance<py::sequence>(times_obj) || py::isinstance<py::str>(times_obj))
      throw py::value_error("times must be None or a sequence of per-point time arrays");
    const py::sequence ts = py::reinterpret_borrow<py::sequence>(times_obj);
    if (ts.size() != nf) throw py::value_error("times must hold one array per frame (" + std::to_string(nf) + ")");
    for (std::size_t f = 0; f < nf; ++f) {
      Times t = Times::ensure(ts[f]);
      if (!t || t.ndim() != 1 || static_cast<std::size_t>(t.shape(0)) != views[f].size)
        throw py::value_error("times of frame " + std::to_string(f) + " must be one value per point");
      times.push_back(t);
    }
    for (auto& t : times) time_ptr.push_back(t.data());
  }
  std::vector<py::array_t<double>> outs;
  std::vector<double*> out_ptr;
  for (std::size_t f = 0; f < nf; ++f)
    outs.emplace_back(std::vector<py::ssize_t>{static_cast<py::ssize_t>(views[f].size), 3});
  for (auto& o : outs) out_ptr.push_back(o.mutable_data());
  {
    py::gil_scoped_release release;
    residual_velocities(views, t_ref.data(), body.data(), params, out_ptr, threads, time_ptr);
  }
  py::list result;
  for (auto& o : outs) result.append(o);
  return result;
}

}  // namespace

void bind_deskew(py::module_& m) {
  m.def("residual_velocities", &residual_velocities_py, py::arg("frames"), py::arg("t_ref"), py::arg("body"),
        py::arg("radius"), py::arg("iterations") = 1, py::arg("neighbours") = 1, py::arg("threads") = 0,
        py::arg("times") = py::none(), py::arg("cell") = 0.0,
        "Per-point residual velocity (m/s) of whole-body-compensated frames, from the neighbouring frames;\n"
        "times: per-point times (time-aware matching) or None; cell: 0 (a match per point) or the cell edge (m)");
}
