#include "sprintblur/sor_grid_knn.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <mutex>
#include <stdexcept>
#include <string>

#include "sprintblur/limits.hpp"
#include "sprintblur/parallel.hpp"
#include "sprintblur/uniform_grid.hpp"

#include "sprintblur/cpu_features.hpp"
#include "sprintblur/neighbor_index.hpp"
#include "sor_knn_kernels.hpp"

namespace sprintblur {

namespace {

// The runs of positions of the 3x3x3 cells around every cell (by dz, then dy; empty ones left
// out): cell c's are runs[first[c], first[c + 1]). The cells come in key order, so each of the
// nine rows around a row of cells is walked along once, cell by cell, rather than searched for
// every cell. For a dense grid (a table of rows).
struct CellRuns {
  std::vector<std::pair<std::uint32_t, std::uint32_t>> runs;
  std::vector<std::uint32_t> first;
  // Per run, the faces of the cell that its row lies beyond: 1 below in y, 2 above in y, 4 below
  // in z, 8 above in z.
  std::vector<std::uint8_t> beyond;
  double mean_candidates = 0.0;  // the mean number of points in the 3x3x3 cells around a point
  std::size_t max_candidates = 0;
};

CellRuns cell_runs(const UniformGrid& grid) {
  CellRuns out;
  const std::vector<UniformGrid::Cell>& cells = grid.cells();
  const std::size_t n = grid.size();
  // The first cell of every row (y, z), key y + dim_y z: row_cell[key] .. row_cell[key + 1].
  const std::size_t dim_y = static_cast<std::size_t>(grid.dim(1)), rows = dim_y * static_cast<std::size_t>(grid.dim(2));
  std::vector<std::uint32_t> row_cell(rows + 1, static_cast<std::uint32_t>(cells.size()));
  for (std::size_t c = cells.size(); c-- > 0;)
    row_cell[static_cast<std::size_t>(cells[c].c[1]) + dim_y * static_cast<std::size_t>(cells[c].c[2])] =
        static_cast<std::uint32_t>(c);
  for (std::size_t r = rows; r-- > 0;) row_cell[r] = std::min(row_cell[r], row_cell[r + 1]);
  out.first.reserve(cells.size() + 1);
  out.runs.reserve(9 * cells.size());
  out.beyond.reserve(9 * cells.size());
  double total = 0.0;
  std::uint32_t lo[9], hi[9], row_end[9];  // cells
  for (std::size_t c = 0; c < cells.size(); ++c) {
    const UniformGrid::Cell& cell = cells[c];
    if (c == 0 || cell.c[1] != cells[c - 1].c[1] || cell.c[2] != cells[c - 1].c[2]) {
      int r = 0;
      for (std::int64_t dz = -1; dz <= 1; ++dz)
        for (std::int64_t dy = -1; dy <= 1; ++dy, ++r) {
          const std::int64_t y = cell.c[1] + dy, z = cell.c[2] + dz;
          if (y < 0 || y >= grid.dim(1) || z < 0 || z >= grid.dim(2)) {
            lo[r] = hi[r] = row_end[r] = 0;
            continue;
          }
          const std::size_t key = static_cast<std::size_t>(y) + dim_y * static_cast<std::size_t>(z);
          lo[r] = hi[r] = row_cell[key];
          row_end[r] = row_cell[key + 1];
        }
    }
    out.first.push_back(static_cast<std::uint32_t>(out.runs.size()));
    std::size_t m = 0;
    for (int r = 0; r < 9; ++r) {
      while (lo[r] < row_end[r] && cells[lo[r]].c[0] < cell.c[0] - 1) ++lo[r];
      if (hi[r] < lo[r]) hi[r] = lo[r];
      while (hi[r] < row_end[r] && cells[hi[r]].c[0] <= cell.c[0] + 1) ++hi[r];
      if (lo[r] < hi[r]) {
        const std::uint32_t b = cells[lo[r]].begin, e = cells[hi[r] - 1].end;
        out.runs.emplace_back(b, e);
        const int dy = r % 3 - 1, dz = r / 3 - 1;
        out.beyond.push_back(static_cast<std::uint8_t>((dy < 0 ? 1 : 0) | (dy > 0 ? 2 : 0) | (dz < 0 ? 4 : 0) |
                                                       (dz > 0 ? 8 : 0)));
        m += e - b;
      }
    }
    out.max_candidates = std::max(out.max_candidates, m);
    total += static_cast<double>(m) * static_cast<double>(cell.end - cell.begin);
  }
  out.first.push_back(static_cast<std::uint32_t>(out.runs.size()));
  out.mean_candidates = n > 0 ? total / static_cast<double>(n) : 0.0;
  return out;
}

// A grid for k-nearest queries: cubic cells sized so that the 3x3x3 cells around a point hold
// about `target` points. Starts from the bounding box's volume per point and corrects for a
// surface (the count grows as the edge squared), which is what a LiDAR frame is. The sizing
// rounds of a larger cloud run on every s-th point (the count around a point shrinks by s), so
// the grid of the whole cloud is built once; the grid only sets the speed, never a result.
UniformGrid knn_grid(CloudView cloud, double target) {
  const std::size_t n = cloud.size;
  double lo[3], hi[3];
  for (int a = 0; a < 3; ++a) lo[a] = hi[a] = cloud.coord(0, a);
  for (std::size_t i = 1; i < n; ++i)
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], cloud.coord(i, a));
      hi[a] = std::max(hi[a], cloud.coord(i, a));
    }
  double extent = 0.0;
  for (int a = 0; a < 3; ++a) extent = std::max(extent, hi[a] - lo[a]);
  if (!(extent > 0.0)) {
    const double one[3] = {1.0, 1.0, 1.0};
    return UniformGrid(cloud, one);
  }
  double volume = 1.0;
  for (int a = 0; a < 3; ++a) volume *= std::max(hi[a] - lo[a], 1e-3 * extent);
  double edge = std::cbrt(volume / static_cast<double>(n) * target / 27.0);
  const std::size_t stride = std::max<std::size_t>(1, n / 256);
  std::vector<double> sample;
  CloudView trial = cloud;
  if (stride > 1) {
    sample.reserve(3 * (n / stride + 1));
    for (std::size_t i = 0; i < n; i += stride) sample.insert(sample.end(), cloud.point(i), cloud.point(i) + 3);
    trial = CloudView{sample.data(), sample.size() / 3};
  }
  const double share = static_cast<double>(n) / static_cast<double>(trial.size);
  for (int round = 0;; ++round) {
    const double reach[3] = {edge, edge, edge};
    UniformGrid grid(trial, reach);
    bool done = false;
    if (!grid.usable()) {
      done = round >= 8;
      if (!done) edge *= 4.0;
    } else if (!grid.dense()) {
      done = true;  // refused by the caller: no use refining it
    } else {
      const double ratio = target / (share * cell_runs(grid).mean_candidates);
      done = round >= 3 || (ratio > 0.7 && ratio < 1.4);
      if (!done) edge *= std::min(4.0, std::max(0.25, std::sqrt(ratio)));
    }
    if (done && stride == 1) return grid;
    if (done) break;
  }
  // The whole cloud's extent may need coarser cells. A large cloud's sample (one point in
  // hundreds) can be far off, so there the estimate is checked on the whole cloud (at 100k points
  // it made the cells several times too small); a small one's check would cost more than it saves.
  for (int round = 0, checks = n >= 32768 ? 0 : 2;; ++round) {
    const double reach[3] = {edge, edge, edge};
    UniformGrid grid(cloud, reach);
    if (!grid.usable()) {
      if (round >= 8) return grid;
      edge *= 4.0;
      continue;
    }
    if (!grid.dense() || checks >= 2) return grid;
    const double ratio = target / cell_runs(grid).mean_candidates;
    if (ratio > 0.7 && ratio < 1.4) return grid;
    edge *= std::min(4.0, std::max(0.25, std::sqrt(ratio)));
    ++checks;
  }
}

}  // namespace

// The k nearest of every point from the cells around it, batched by cell: the runs of positions
// of the 3x3x3 cells around each cell are found once for all of its points. For a point, every
// distance to those candidates is computed in one pass; the candidates closer than the point's
// clearance (its distance to the outside of the 3x3x3 cells, a hair on the safe side of every
// rounding) are kept without a branch, first only those within a guess from the previous point
// (cheaper to pick from) if k of them are; when at least k are kept, the k nearest of the whole
// cloud are among them and are picked by insertion into a sorted array. Otherwise (a sparse
// neighbourhood) the point's cells are widened once to 5x5x5, and a point whose k-th distance is
// still beyond their clearance is looked up in a kd-tree, built only when there is one.
// The k smallest distances are then the kd-tree's, bit for bit.
// With AVX2 or AVX-512F, the distances and the first filter run four or eight at a time, the kept
// values are cut down to a tighter bound while k of them lie within it, and up to 16 of them are
// sorted by rank without a branch; the values and their order are the scalar path's.
// Returns false when no grid can be built (the caller uses the kd-tree).
bool grid_mean_knn_distances(CloudView cloud, std::size_t neighbours, bool skip_self, std::size_t divisor,
                             int threads, std::vector<double>& out) {
  const std::size_t n = cloud.size;
  // Cells with about 16 k points in the 3x3x3 around each point: large enough that almost every
  // point's k nearest lie within its clearance (measured on runner frames: 12-16 k is fastest).
  const double target = 16.0 * static_cast<double>(neighbours);
  const UniformGrid grid = knn_grid(cloud, target);
  // A scene far larger than its cells (rows found by binary search) is the kd-tree's case.
  if (!grid.usable() || !grid.dense()) return false;
  const CellRuns around = cell_runs(grid);
  // Points piled up far beyond the rest (many duplicates, say) would make the cells around them
  // hold most of the cloud: the kd-tree stays O(n log n) there.
  if (around.mean_candidates > 4.0 * target) return false;
  out.assign(n, 0.0);
  const double* X = grid.x();
  const double* Y = grid.y();
  const double* Z = grid.z();
  const std::vector<std::uint32_t>& order = grid.order();
  const std::vector<UniformGrid::Cell>& cells = grid.cells();
  const double inf = std::numeric_limits<double>::infinity();
  // A guess for the next point's squared k-th distance: 1.5 times the last one.
  const double guess_factor = 1.5;
  double margin[3];
  for (int a = 0; a < 3; ++a) margin[a] = 1e-9 * grid.cell_size(a) + 1e-12 * grid.extent();
  const double margin_max = std::max(margin[0], std::max(margin[1], margin[2]));
  const Kernels kernels = active_kernels();
  const bool wide_simd = kernels == Kernels::Avx512, avx2 = kernels == Kernels::Avx2;
  const bool vector = wide_simd || avx2;
  std::vector<std::size_t> far_points;
  std::mutex far_mutex;
  parallel_for(cells.size(), n >= 4096 ? threads : 1, 64, [&](std::size_t begin, std::size_t end) {
    std::vector<std::size_t> far;
    // (4 entries of slack for the AVX2 stores)
    std::vector<double> best(neighbours), d2(around.max_candidates + 4), near(around.max_candidates + 4),
        tighter(around.max_candidates + 4);
    double sorted16[16];
    std::vector<std::pair<std::uint32_t, std::uint32_t>> wide;
    auto gather_wide = [&](const UniformGrid::Cell& cell) {
      wide.clear();
      std::size_t m = 0;
      for (std::int64_t dz = -2; dz <= 2; ++dz)
        for (std::int64_t dy = -2; dy <= 2; ++dy) {
          const auto r = grid.row(cell.c[0] - 2, cell.c[0] + 2, cell.c[1] + dy, cell.c[2] + dz);
          if (r.first < r.second) {
            wide.push_back(r);
            m += r.second - r.first;
          }
        }
      if (d2.size() < m) d2.resize(m);
      return m;
    };
    // The distance from q to the outside of the (2R + 1)^3 cells around its own, less a margin
    // for rounding; inf where those cells reach past the grid on every side.
    auto clearance = [&](const UniformGrid::Cell& cell, std::int64_t R, const double* q) {
      double gap = inf;
      for (int a = 0; a < 3; ++a) {
        const double c = grid.cell_size(a), t = q[a] - grid.origin(a);
        if (cell.c[a] - R > 0) gap = std::min(gap, t - static_cast<double>(cell.c[a] - R) * c);
        if (cell.c[a] + R < grid.dim(a) - 1) gap = std::min(gap, static_cast<double>(cell.c[a] + R + 1) * c - t);
      }
      if (gap == inf) return gap;
      return std::max(0.0, gap * (1.0 - 1e-9) - margin_max);
    };
    // The distances from q to the candidates, into d2; the count of them.
    auto distances = [&](const double* q, const std::pair<std::uint32_t, std::uint32_t>* from, std::size_t count) {
      const double qx = q[0], qy = q[1], qz = q[2];
      std::size_t m = 0;
      for (std::size_t r = 0; r < count; ++r) {
        const auto& run = from[r];
        const double* xs = X + run.first;
        const double* ys = Y + run.first;
        const double* zs = Z + run.first;
        double* o = d2.data() + m;
        const std::uint32_t len = run.second - run.first;
        for (std::uint32_t j = 0; j < len; ++j) {
          const double dx = xs[j] - qx, dy = ys[j] - qy, dz = zs[j] - qz;
          o[j] = dx * dx + dy * dy + dz * dz;
        }
        m += len;
      }
      return m;
    };
    // The k smallest of v[0, m), sorted, into best; returns how many.
    auto select = [&](const double* v, std::size_t m) {
      std::size_t count = 0;
      double worst = inf;
      for (std::size_t j = 0; j < m; ++j) {
        const double d = v[j];
        if (!(d < worst)) continue;
        std::size_t pos = count < neighbours ? count++ : neighbours - 1;
        while (pos > 0 && best[pos - 1] > d) {
          best[pos] = best[pos - 1];
          --pos;
        }
        best[pos] = d;
        if (count == neighbours) worst = best[neighbours - 1];
      }
      return count;
    };
    // The values of v[0, m) that are <= limit, in order, into out; returns how many.
    auto compress = [&](const double* v, std::size_t m, double limit, double* o) {
      if (wide_simd) return compress_avx512(v, m, limit, o);
      if (avx2) return compress_avx2(v, m, limit, o);
      std::size_t kept = 0;
      for (std::size_t j = 0; j < m; ++j) {
        o[kept] = v[j];
        kept += v[j] <= limit ? 1 : 0;
      }
      return kept;
    };
    // The distances from q to the candidates of the runs whose rows can hold a point within
    // `bound`, into d2 (m of them; all of them only where `all` asks), and those <= bound into
    // near; returns how many those are. A
    // row past a face of the point's own cell is left out where the gap to that face (on the safe
    // side of every rounding, as the clearance) squared is beyond the bound: none of its points
    // could pass.
    std::pair<std::uint32_t, std::uint32_t> use[9];
    auto within = [&](const std::pair<std::uint32_t, std::uint32_t>* runs, const std::uint8_t* beyond,
                      std::size_t run_count, const double* q, const double* face2, double bound, bool all,
                      std::size_t& m) {
      const unsigned out = (face2[0] > bound ? 1u : 0u) | (face2[1] > bound ? 2u : 0u) |
                           (face2[2] > bound ? 4u : 0u) | (face2[3] > bound ? 8u : 0u);
      std::size_t u = 0;
      for (std::size_t r = 0; r < run_count; ++r) {
        use[u] = runs[r];
        u += (beyond[r] & out) == 0 ? 1 : 0;
      }
      if (wide_simd) return distances_within_avx512(X, Y, Z, use, u, q, bound, d2.data(), near.data(), m);
      if (avx2) return distances_within_avx2(X, Y, Z, n, use, u, q, bound, all, d2.data(), near.data(), m);
      m = distances(q, use, u);
      return compress(d2.data(), m, bound, near.data());
    };
    double guess = inf;  // carried along: consecutive cells are neighbours along x
    for (std::size_t c = begin; c < end; ++c) {
      const UniformGrid::Cell& cell = cells[c];
      const std::pair<std::uint32_t, std::uint32_t>* runs = around.runs.data() + around.first[c];
      const std::uint8_t* beyond = around.beyond.data() + around.first[c];
      const std::size_t run_count = around.first[c + 1] - around.first[c];
      for (std::uint32_t p = cell.begin; p < cell.end; ++p) {
        const double q[3] = {X[p], Y[p], Z[p]};
        const double clear = clearance(cell, 1, q);
        // The squared gaps to the faces of the own cell across y and z (as the clearance's).
        double face2[4];
        for (int a = 1; a <= 2; ++a) {
          const double c = grid.cell_size(a), t = q[a] - grid.origin(a);
          const double below = std::max(0.0, (t - static_cast<double>(cell.c[a]) * c) * (1.0 - 1e-9) - margin_max);
          const double above =
              std::max(0.0, (static_cast<double>(cell.c[a] + 1) * c - t) * (1.0 - 1e-9) - margin_max);
          face2[2 * a - 2] = below * below;
          face2[2 * a - 1] = above * above;
        }
        std::size_t found = 0;
        // First within a guess from the last point of the cell (nearby, so a similar k-th
        // distance), then within the clearance itself.
        const double certain = clear * clear;
        const double first = std::min(certain, guess);
        std::size_t m = 0;
        // (Where the cells around reach past the grid on every side, every point of them is a
        // candidate: all distances kept, no row left out.)
        const bool everything = clear == inf;
        std::size_t kept = within(runs, beyond, run_count, q, face2, everything ? inf : first, everything, m);
        const double* sorted = best.data();
        if (clear == inf) {
          found = select(d2.data(), m);
        } else {
          double bound = first;
          // Below `low` lie fewer than k of them (low_count).
          double low = 0.0;
          std::size_t low_count = 0;
          if (kept < neighbours && first != certain) {
            low = first;
            low_count = kept;
            kept = within(runs, beyond, run_count, q, face2, certain, false, m);
            bound = certain;
          }
          if (kept >= neighbours) {
            double* pick = near.data();
            double* spare = tighter.data();
            // Fewer values to pick from where k of them lie within a tighter bound: on a surface
            // the count within a bound grows about as the bound (a squared distance), so the
            // cut is interpolated between the counts known, aiming at the middle of k..16.
            if (vector && neighbours <= 16) {
              const double aim = 0.5 * static_cast<double>(neighbours + 16);
              for (int tries = 0; tries < 4 && kept > 16; ++tries) {
                const double share = (aim - static_cast<double>(low_count)) / static_cast<double>(kept - low_count);
                const double cut = low + (bound - low) * share;
                const std::size_t c2 = compress(pick, kept, cut, spare);
                if (c2 >= neighbours) {
                  std::swap(pick, spare);
                  kept = c2;
                  bound = cut;
                } else {
                  low = cut;
                  low_count = c2;
                }
              }
            }
            if (vector && kept <= 16) {
              if (wide_simd) sort16_avx512(pick, kept, sorted16);
              else sort16_avx2(pick, kept, sorted16);
              sorted = sorted16;
              found = neighbours;
            } else {
              found = select(pick, kept);
            }
          } else {
            // Once the 5x5x5 cells; a point still further from its k-th neighbour (an outlier,
            // far from the rest) is left to the kd-tree, which does not grow with the distance.
            const std::size_t mw = gather_wide(cell);
            distances(q, wide.data(), wide.size());
            found = select(d2.data(), mw);
            const double gap = clearance(cell, 2, q);
            if (!(gap == inf || (found == neighbours && best[neighbours - 1] <= gap * gap))) {
              far.push_back(order[p]);
              continue;
            }
          }
        }
        if (found == neighbours) guess = guess_factor * sorted[neighbours - 1];
        const std::size_t from = skip_self ? 1 : 0;
        double sum = 0.0;
        if (avx2 && found > from) {
          sum = sum_sqrt_avx2(sorted, from, found);
        } else {
          for (std::size_t j = from; j < found; ++j) sum += std::sqrt(sorted[j]);
        }
        out[order[p]] = sum / static_cast<double>(divisor);
      }
    }
    std::lock_guard<std::mutex> lock(far_mutex);
    far_points.insert(far_points.end(), far.begin(), far.end());
  });
  if (!far_points.empty()) {
    const NeighborIndex index(cloud);
    std::sort(far_points.begin(), far_points.end());  // (the order does not change any result)
    parallel_for(far_points.size(), far_points.size() >= 256 ? threads : 1, 128,
                 [&](std::size_t begin, std::size_t end) {
                   std::vector<std::size_t> idx(neighbours);
                   std::vector<double> dist(neighbours);
                   for (std::size_t f = begin; f < end; ++f) {
                     const std::size_t i = far_points[f];
                     const std::size_t found = index.knn(cloud.point(i), neighbours, idx.data(), dist.data());
                     double sum = 0.0;
                     for (std::size_t j = skip_self ? 1 : 0; j < found; ++j) sum += std::sqrt(dist[j]);
                     out[i] = sum / static_cast<double>(divisor);
                   }
                 });
  }
  return true;
}

}  // namespace sprintblur
