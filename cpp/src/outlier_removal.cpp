#include "sprintblur/outlier_removal.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "sprintblur/limits.hpp"
#include "sprintblur/parallel.hpp"
#include "sprintblur/uniform_grid.hpp"

namespace sprintblur {

namespace {

// Mean distance from every point to its nearest neighbours; `skip_self` drops the first hit.
void mean_knn_distances(const NeighborIndex& index, std::size_t neighbours, bool skip_self,
                        std::size_t divisor, int threads, std::vector<double>& out) {
  const CloudView& cloud = index.cloud();
  out.assign(cloud.size, 0.0);
  const std::vector<std::size_t>& order = index.leaf_order();
  parallel_for(cloud.size, threads, 4096, [&](std::size_t begin, std::size_t end) {
    std::vector<std::size_t> idx(neighbours);
    std::vector<double> d2(neighbours);
    for (std::size_t pos = begin; pos < end; ++pos) {
      const std::size_t i = order[pos];
      const std::size_t found = index.knn(cloud.point(i), neighbours, idx.data(), d2.data());
      double sum = 0.0;
      for (std::size_t j = skip_self ? 1 : 0; j < found; ++j) sum += std::sqrt(d2[j]);
      out[i] = sum / static_cast<double>(divisor);
    }
  });
}

// A grid for k-nearest queries: cells holding about `per_cell` points each on average over the
// occupied cells. Starts from the bounding box's volume per point and corrects for a surface
// (occupancy ~ cell edge squared), which is what a LiDAR frame is.
UniformGrid knn_grid(CloudView cloud, double per_cell) {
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
  double edge = std::cbrt(volume / static_cast<double>(n) * per_cell);
  for (int round = 0;; ++round) {
    const double reach[3] = {edge, edge, edge};
    UniformGrid grid(cloud, reach);
    if (!grid.usable()) {
      if (round >= 8) return grid;
      edge *= 4.0;
      continue;
    }
    const double occupancy = static_cast<double>(n) / static_cast<double>(grid.cells().size());
    const double ratio = per_cell / occupancy;
    if (round >= 3 || (ratio > 0.6 && ratio < 1.6)) return grid;
    edge *= std::min(4.0, std::max(0.25, std::sqrt(ratio)));
  }
}

// The k nearest of every point from the cells around it: the candidates of the 3x3x3 cells around
// a cell gathered once for all of its points, the distances computed in one pass, the best kept
// in a sorted array. A point's result is certain when its k-th distance does not exceed its
// distance to the outside of the cells scanned; otherwise its cells are widened until it is.
// Returns false when no grid can be built (the caller uses the kd-tree).
bool grid_mean_knn_distances(CloudView cloud, std::size_t neighbours, bool skip_self, std::size_t divisor,
                             int threads, std::vector<double>& out) {
  const std::size_t n = cloud.size;
  const UniformGrid grid = knn_grid(cloud, static_cast<double>(neighbours));
  if (!grid.usable()) return false;
  out.assign(n, 0.0);
  const double* X = grid.x();
  const double* Y = grid.y();
  const double* Z = grid.z();
  const std::vector<std::uint32_t>& order = grid.order();
  const std::vector<UniformGrid::Cell>& cells = grid.cells();
  const double slack = 1e-12 * grid.extent();
  parallel_for(cells.size(), n >= 4096 ? threads : 1, 64, [&](std::size_t begin, std::size_t end) {
    std::vector<double> cx, cy, cz, d2;
    std::vector<double> best(neighbours);
    // Candidates of the (2R + 1)^3 cells around `cell`.
    auto gather = [&](const UniformGrid::Cell& cell, std::int64_t R) {
      cx.clear();
      cy.clear();
      cz.clear();
      for (std::int64_t dz = -R; dz <= R; ++dz)
        for (std::int64_t dy = -R; dy <= R; ++dy) {
          const auto r = grid.row(cell.c[0] - R, cell.c[0] + R, cell.c[1] + dy, cell.c[2] + dz);
          cx.insert(cx.end(), X + r.first, X + r.second);
          cy.insert(cy.end(), Y + r.first, Y + r.second);
          cz.insert(cz.end(), Z + r.first, Z + r.second);
        }
      d2.resize(cx.size());
    };
    // The smallest distance from q to a point outside the block of cells, less a margin for
    // rounding; inf where the block reaches past the grid on every side.
    auto clearance = [&](const UniformGrid::Cell& cell, std::int64_t R, const double* q) {
      double gap = std::numeric_limits<double>::infinity();
      for (int a = 0; a < 3; ++a) {
        const double c = grid.cell_size(a), t = q[a] - grid.origin(a);
        if (cell.c[a] - R > 0) gap = std::min(gap, t - static_cast<double>(cell.c[a] - R) * c);
        if (cell.c[a] + R < grid.dim(a) - 1) gap = std::min(gap, static_cast<double>(cell.c[a] + R + 1) * c - t);
      }
      if (std::isinf(gap)) return gap;
      return gap * (1.0 - 1e-9) - slack;
    };
    // The k smallest of d2, sorted; returns how many (fewer only when there are fewer candidates).
    auto select = [&](const double* q) {
      const double qx = q[0], qy = q[1], qz = q[2];
      const std::size_t m = cx.size();
      for (std::size_t j = 0; j < m; ++j) {
        const double dx = cx[j] - qx, dy = cy[j] - qy, dz = cz[j] - qz;
        d2[j] = dx * dx + dy * dy + dz * dz;
      }
      std::size_t count = 0;
      double worst = std::numeric_limits<double>::infinity();
      for (std::size_t j = 0; j < m; ++j) {
        const double d = d2[j];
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
    for (std::size_t c = begin; c < end; ++c) {
      const UniformGrid::Cell& cell = cells[c];
      bool widened = true;
      for (std::uint32_t p = cell.begin; p < cell.end; ++p) {
        if (widened) gather(cell, 1);
        widened = false;
        const double q[3] = {X[p], Y[p], Z[p]};
        std::size_t found = select(q);
        for (std::int64_t R = 1;; ++R) {
          const double gap = clearance(cell, R, q);
          if (std::isinf(gap) || (found == neighbours && gap > 0.0 && best[neighbours - 1] <= gap * gap)) break;
          gather(cell, R + 1);  // for this point only
          widened = true;
          found = select(q);
        }
        double sum = 0.0;
        for (std::size_t j = skip_self ? 1 : 0; j < found; ++j) sum += std::sqrt(best[j]);
        out[order[p]] = sum / static_cast<double>(divisor);
      }
    }
  });
  return true;
}

void check_sor_args(int k, double std_ratio, int threads) {
  if (!std::isfinite(std_ratio))
    throw std::invalid_argument("std_ratio must be finite, got " + std::to_string(std_ratio));
  if (k < 1) throw std::invalid_argument("k must be at least 1, got " + std::to_string(k));
  check_threads(threads);
}

void check_sor_size(std::size_t n, std::size_t kk, SorDefinition definition) {
  if (definition == SorDefinition::Pcl) {
    if (kk + 1 > n)
      throw std::invalid_argument("k = " + std::to_string(kk) + " needs at least " + std::to_string(kk + 1) +
                                  " points (k neighbours besides the point), the cloud has " + std::to_string(n));
  } else if (kk > n || n < 2) {
    throw std::invalid_argument("k = " + std::to_string(kk) + " (the point itself included) needs at least " +
                                std::to_string(std::max<std::size_t>(kk, 2)) + " points, the cloud has " +
                                std::to_string(n));
  }
}

// Threshold and mask from the mean distances.
void finish(SorResult& result, double std_ratio, SorDefinition definition) {
  const std::size_t n = result.mean_distance.size();
  const double count = static_cast<double>(n);
  result.keep.resize(n);
  if (definition == SorDefinition::Pcl) {
    double sum = 0.0, sq_sum = 0.0;
    for (double m : result.mean_distance) {
      sum += m;
      sq_sum += m * m;
    }
    const double mean = sum / count;
    const double variance = std::max(0.0, (sq_sum - sum * sum / count) / (count - 1.0));
    result.threshold = mean + std_ratio * std::sqrt(variance);
    for (std::size_t i = 0; i < n; ++i) result.keep[i] = result.mean_distance[i] <= result.threshold ? 1 : 0;
    return;
  }
  // As Open3D: points whose mean is 0 (exact duplicates, or k = 1) count in the divisor but
  // not in the sums, and are never kept.
  double sum = 0.0;
  for (double m : result.mean_distance)
    if (m > 0.0) sum += m;
  const double mean = sum / count;
  double sq_sum = 0.0;
  for (double m : result.mean_distance)
    if (m > 0.0) sq_sum += (m - mean) * (m - mean);
  result.threshold = mean + std_ratio * std::sqrt(sq_sum / (count - 1.0));
  for (std::size_t i = 0; i < n; ++i) {
    const double m = result.mean_distance[i];
    result.keep[i] = (m > 0.0 && m < result.threshold) ? 1 : 0;
  }
}

}  // namespace

SorResult statistical_outlier_removal(CloudView cloud, int k, double std_ratio, SorDefinition definition,
                                      int threads) {
  check_sor_args(k, std_ratio, threads);
  check_coordinates(cloud.data, cloud.size, "points");
  SorResult result;
  const std::size_t n = cloud.size;
  if (n == 0) return result;
  const std::size_t kk = static_cast<std::size_t>(k);
  check_sor_size(n, kk, definition);
  const bool pcl = definition == SorDefinition::Pcl;
  if (!grid_mean_knn_distances(cloud, pcl ? kk + 1 : kk, pcl, kk, threads, result.mean_distance)) {
    const NeighborIndex index(cloud);
    return statistical_outlier_removal(index, k, std_ratio, definition, threads);
  }
  finish(result, std_ratio, definition);
  return result;
}

SorResult statistical_outlier_removal(const NeighborIndex& index, int k, double std_ratio,
                                      SorDefinition definition, int threads) {
  check_sor_args(k, std_ratio, threads);
  SorResult result;
  const std::size_t n = index.size();
  if (n == 0) return result;
  const std::size_t kk = static_cast<std::size_t>(k);
  check_sor_size(n, kk, definition);
  const bool pcl = definition == SorDefinition::Pcl;
  mean_knn_distances(index, pcl ? kk + 1 : kk, pcl, kk, threads, result.mean_distance);
  finish(result, std_ratio, definition);
  return result;
}

}  // namespace sprintblur
