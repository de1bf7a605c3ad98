#include "sprintblur/deskew.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <memory>
#include <numeric>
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
  if (!(params.cell == 0.0 || (params.cell >= 1e-6 && params.cell <= 1e7)))
    throw std::invalid_argument("flow cell must be 0 (per point) or 1e-6..1e7 m, got " + std::to_string(params.cell));
}

namespace {

using CellKey = std::array<std::int64_t, 3>;

// Mean position (and, with times, mean time) of the points of `index` within r of q (sphere
// test after a box query); false if none.
bool ball_mean(const NeighborIndex& index, const double* times, const double q[3], double r, double mean[3],
               double& t_mean) {
  const double r2 = r * r;
  double lo[3], hi[3];
  for (int a = 0; a < 3; ++a) {
    const double pad = r + 1e-12 * (std::fabs(q[a]) + r);
    lo[a] = q[a] - pad;
    hi[a] = q[a] + pad;
  }
  double s[3] = {0.0, 0.0, 0.0};
  double st = 0.0;
  std::size_t count = 0;
  index.for_each_in_box(lo, hi, [&](std::size_t i, const double* p) {
    const double dx = p[0] - q[0], dy = p[1] - q[1], dz = p[2] - q[2];
    if (dx * dx + dy * dy + dz * dz <= r2) {
      s[0] += p[0];
      s[1] += p[1];
      s[2] += p[2];
      if (times) st += times[i];
      ++count;
    }
  });
  if (count == 0) return false;
  for (int a = 0; a < 3; ++a) mean[a] = s[a] / static_cast<double>(count);
  if (times) t_mean = st / static_cast<double>(count);
  return true;
}

// The cells of one frame: sorted keys, each cell's mean point and count, each point's cell.
struct Cells {
  std::vector<CellKey> key;
  std::vector<double> centre;
  std::vector<double> count;
  std::vector<std::size_t> of_point;

  long find(const CellKey& k) const {
    const auto it = std::lower_bound(key.begin(), key.end(), k);
    return (it != key.end() && *it == k) ? static_cast<long>(it - key.begin()) : -1;
  }
};

Cells make_cells(const CloudView& cloud, double cell) {
  Cells c;
  const std::size_t n = cloud.size;
  std::vector<CellKey> pk(n);
  for (std::size_t i = 0; i < n; ++i)
    for (int a = 0; a < 3; ++a) pk[i][a] = static_cast<std::int64_t>(std::floor(cloud.point(i)[a] / cell));
  std::vector<std::size_t> order(n);
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    return pk[a] != pk[b] ? pk[a] < pk[b] : a < b;
  });
  c.of_point.resize(n);
  for (std::size_t s = 0; s < n;) {
    std::size_t e = s;
    double sum[3] = {0.0, 0.0, 0.0};
    while (e < n && pk[order[e]] == pk[order[s]]) {
      const double* p = cloud.point(order[e]);
      for (int a = 0; a < 3; ++a) sum[a] += p[a];
      c.of_point[order[e]] = c.key.size();
      ++e;
    }
    const double cnt = static_cast<double>(e - s);
    c.key.push_back(pk[order[s]]);
    for (int a = 0; a < 3; ++a) c.centre.push_back(sum[a] / cnt);
    c.count.push_back(cnt);
    s = e;
  }
  return c;
}

}  // namespace

void residual_velocities(const std::vector<CloudView>& frames, const double* t_ref, const double* body,
                         const ResidualFlowParams& params, const std::vector<double*>& velocity, int threads,
                         const std::vector<const double*>& times) {
  validate_flow_params(params);
  check_threads(threads);
  const std::size_t n_frames = frames.size();
  if (velocity.size() != n_frames) throw std::invalid_argument("need one velocity output per frame");
  if (!times.empty() && times.size() != n_frames) throw std::invalid_argument("need per-point times for every frame");
  for (std::size_t k = 0; k < n_frames; ++k) {
    check_coordinates(frames[k].data, frames[k].size, "frame " + std::to_string(k));
    if (!std::isfinite(t_ref[k])) throw std::invalid_argument("frame reference times must be finite");
    if (k > 0 && !(t_ref[k] > t_ref[k - 1]))
      throw std::invalid_argument("frame reference times must be strictly increasing");
    if (!times.empty())
      for (std::size_t i = 0; i < frames[k].size; ++i)
        if (!std::isfinite(times[k][i])) throw std::invalid_argument("point times must be finite");
  }
  check_coordinates(body, n_frames, "body track");
  const bool timed = !times.empty();
  const bool per_cell = params.cell > 0.0;

  // One tree per frame, shared by its own matches and by its neighbours'.
  std::vector<std::unique_ptr<NeighborIndex>> trees(n_frames);
  std::vector<Cells> cells(per_cell ? n_frames : 0);
  parallel_for(n_frames, threads, 1, [&](std::size_t begin, std::size_t end) {
    for (std::size_t k = begin; k < end; ++k) {
      trees[k] = std::make_unique<NeighborIndex>(frames[k]);
      if (per_cell) cells[k] = make_cells(frames[k], params.cell);
    }
  });

  // The match points: every point, or every cell's mean point.
  std::vector<std::size_t> start(n_frames + 1, 0);
  for (std::size_t k = 0; k < n_frames; ++k)
    start[k + 1] = start[k] + (per_cell ? cells[k].key.size() : frames[k].size);
  auto query = [&](std::size_t k, std::size_t i) -> const double* {
    return per_cell ? &cells[k].centre[3 * i] : frames[k].point(i);
  };
  std::vector<double> cell_u(per_cell ? 3 * start[n_frames] : 0);
  const double r = params.radius;
  const long nb = params.neighbours;
  // One work item per match point of every frame, so a few large frames still spread over threads.
  parallel_for(start[n_frames], threads, 256, [&](std::size_t begin, std::size_t end) {
    std::size_t k = static_cast<std::size_t>(std::upper_bound(start.begin(), start.end(), begin) - start.begin()) - 1;
    for (std::size_t item = begin; item < end; ++item) {
      while (item >= start[k + 1]) ++k;
      const std::size_t i = item - start[k];
      const double* q = query(k, i);
      double* u = per_cell ? &cell_u[3 * item] : velocity[k] + 3 * i;
      double m[3] = {q[0], q[1], q[2]};
      double tk = t_ref[k];
      // Never empty for a point (it finds itself); a cell's mean point keeps m = q, tk = t_ref[k] if so.
      ball_mean(*trees[k], timed ? times[k] : nullptr, q, r, m, tk);
      double num[3] = {0.0, 0.0, 0.0};
      double den = 0.0;
      for (long o = -nb; o <= nb; ++o) {
        const long j = static_cast<long>(k) + o;
        if (o == 0 || j < 0 || j >= static_cast<long>(n_frames) || frames[j].size == 0) continue;
        // Frame j's coordinates = frame k's minus the body's motion from t_ref[j] to t_ref[k].
        double shift[3];
        for (int a = 0; a < 3; ++a) shift[a] = body[3 * k + a] - body[3 * j + a];
        double f[3] = {0.0, 0.0, 0.0};
        double tj = t_ref[j];
        bool found = false;
        for (int it = 0; it < params.iterations; ++it) {
          double c[3], mj[3];
          for (int a = 0; a < 3; ++a) c[a] = q[a] + f[a] - shift[a];
          if (!ball_mean(*trees[j], timed ? times[j] : nullptr, c, r, mj, tj)) break;
          found = true;
          for (int a = 0; a < 3; ++a) f[a] = mj[a] + shift[a] - m[a];
        }
        if (!found) continue;
        const double dt = timed ? tj - tk : t_ref[j] - t_ref[k];
        for (int a = 0; a < 3; ++a) num[a] += f[a] * dt;
        den += dt * dt;
      }
      for (int a = 0; a < 3; ++a) u[a] = den > 0.0 ? num[a] / den : 0.0;
    }
  });
  if (!per_cell) return;

  // Each point: the count-weighted mean over the occupied cells around its own.
  std::vector<std::size_t> pstart(n_frames + 1, 0);
  for (std::size_t k = 0; k < n_frames; ++k) pstart[k + 1] = pstart[k] + frames[k].size;
  parallel_for(pstart[n_frames], threads, 1024, [&](std::size_t begin, std::size_t end) {
    std::size_t k = static_cast<std::size_t>(std::upper_bound(pstart.begin(), pstart.end(), begin) - pstart.begin()) - 1;
    for (std::size_t item = begin; item < end; ++item) {
      while (item >= pstart[k + 1]) ++k;
      const std::size_t i = item - pstart[k];
      const Cells& ck = cells[k];
      const CellKey own = ck.key[ck.of_point[i]];
      double s[3] = {0.0, 0.0, 0.0};
      double w = 0.0;
      for (int dx = -1; dx <= 1; ++dx)
        for (int dy = -1; dy <= 1; ++dy)
          for (int dz = -1; dz <= 1; ++dz) {
            const long c = ck.find({own[0] + dx, own[1] + dy, own[2] + dz});
            if (c < 0) continue;
            const double* uc = &cell_u[3 * (start[k] + static_cast<std::size_t>(c))];
            for (int a = 0; a < 3; ++a) s[a] += ck.count[c] * uc[a];
            w += ck.count[c];
          }
      double* u = velocity[k] + 3 * i;
      for (int a = 0; a < 3; ++a) u[a] = s[a] / w;  // w >= 1: the point's own cell
    }
  });
}

}  // namespace sprintblur
