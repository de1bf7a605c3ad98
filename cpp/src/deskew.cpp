#include "sprintblur/deskew.hpp"

#include <algorithm>
#include <cmath>
#include <memory>
#include <stdexcept>
#include <string>

#include "sprintblur/limits.hpp"
#include "sprintblur/neighbor_index.hpp"
#include "sprintblur/parallel.hpp"

namespace sprintblur {

void validate_flow_params(const ResidualFlowParams& params) {
  check_radius(params.radius, "flow radius", false);
  if (!(params.radius > 0.0)) throw std::invalid_argument("flow radius must be > 0");
  if (params.iterations < 1 || params.iterations > 100)
    throw std::invalid_argument("flow iterations must be 1..100, got " + std::to_string(params.iterations));
  if (params.neighbours < 1 || params.neighbours > 10)
    throw std::invalid_argument("flow neighbours must be 1..10, got " + std::to_string(params.neighbours));
}

namespace {

// Mean of the points of `index` within r of q (sphere test after a box query); false if none.
bool ball_mean(const NeighborIndex& index, const double q[3], double r, double mean[3]) {
  const double r2 = r * r;
  double lo[3], hi[3];
  for (int a = 0; a < 3; ++a) {
    const double pad = r + 1e-12 * (std::fabs(q[a]) + r);
    lo[a] = q[a] - pad;
    hi[a] = q[a] + pad;
  }
  double s[3] = {0.0, 0.0, 0.0};
  std::size_t count = 0;
  index.for_each_in_box(lo, hi, [&](std::size_t, const double* p) {
    const double dx = p[0] - q[0], dy = p[1] - q[1], dz = p[2] - q[2];
    if (dx * dx + dy * dy + dz * dz <= r2) {
      s[0] += p[0];
      s[1] += p[1];
      s[2] += p[2];
      ++count;
    }
  });
  if (count == 0) return false;
  for (int a = 0; a < 3; ++a) mean[a] = s[a] / static_cast<double>(count);
  return true;
}

}  // namespace

void residual_velocities(const std::vector<CloudView>& frames, const double* t_ref, const double* body,
                         const ResidualFlowParams& params, const std::vector<double*>& velocity, int threads) {
  validate_flow_params(params);
  check_threads(threads);
  const std::size_t n_frames = frames.size();
  if (velocity.size() != n_frames) throw std::invalid_argument("need one velocity output per frame");
  for (std::size_t k = 0; k < n_frames; ++k) {
    check_coordinates(frames[k].data, frames[k].size, "frame " + std::to_string(k));
    if (!std::isfinite(t_ref[k])) throw std::invalid_argument("frame reference times must be finite");
    if (k > 0 && !(t_ref[k] > t_ref[k - 1]))
      throw std::invalid_argument("frame reference times must be strictly increasing");
  }
  check_coordinates(body, n_frames, "body track");

  std::vector<std::unique_ptr<NeighborIndex>> trees(n_frames);
  parallel_for(n_frames, threads, 4, [&](std::size_t begin, std::size_t end) {
    for (std::size_t k = begin; k < end; ++k) trees[k] = std::make_unique<NeighborIndex>(frames[k]);
  });

  // One work item per point of every frame, so a few large frames still spread over threads.
  std::vector<std::size_t> start(n_frames + 1, 0);
  for (std::size_t k = 0; k < n_frames; ++k) start[k + 1] = start[k] + frames[k].size;
  const double r = params.radius;
  const long nb = params.neighbours;
  parallel_for(start[n_frames], threads, 1024, [&](std::size_t begin, std::size_t end) {
    std::size_t k = static_cast<std::size_t>(std::upper_bound(start.begin(), start.end(), begin) - start.begin()) - 1;
    for (std::size_t item = begin; item < end; ++item) {
      while (item >= start[k + 1]) ++k;
      const std::size_t i = item - start[k];
      const double* q = frames[k].point(i);
      double* u = velocity[k] + 3 * i;
      double m[3];
      ball_mean(*trees[k], q, r, m);  // q itself is always inside
      double num[3] = {0.0, 0.0, 0.0};
      double den = 0.0;
      for (long o = -nb; o <= nb; ++o) {
        const long j = static_cast<long>(k) + o;
        if (o == 0 || j < 0 || j >= static_cast<long>(n_frames) || frames[j].size == 0) continue;
        // Frame j's coordinates = frame k's minus the body's motion from t_ref[j] to t_ref[k].
        double shift[3];
        for (int a = 0; a < 3; ++a) shift[a] = body[3 * k + a] - body[3 * j + a];
        double f[3] = {0.0, 0.0, 0.0};
        bool found = false;
        for (int it = 0; it < params.iterations; ++it) {
          double c[3], mj[3];
          for (int a = 0; a < 3; ++a) c[a] = q[a] + f[a] - shift[a];
          if (!ball_mean(*trees[j], c, r, mj)) break;
          found = true;
          for (int a = 0; a < 3; ++a) f[a] = mj[a] + shift[a] - m[a];
        }
        if (!found) continue;
        const double dt = t_ref[j] - t_ref[k];
        for (int a = 0; a < 3; ++a) num[a] += f[a] * dt;
        den += dt * dt;
      }
      for (int a = 0; a < 3; ++a) u[a] = den > 0.0 ? num[a] / den : 0.0;
    }
  });
}

}  // namespace sprintblur
