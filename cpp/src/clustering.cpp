#include "sprintblur/clustering.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <stdexcept>
#include <string>

#include "sprintblur/limits.hpp"
#include "sprintblur/neighbor_index.hpp"
#include "sprintblur/uniform_grid.hpp"

namespace sprintblur {

namespace {

// Union-find with path halving and union by size.
struct DisjointSets {
  std::vector<std::size_t> parent, size;
  explicit DisjointSets(std::size_t n) : parent(n), size(n, 1) { std::iota(parent.begin(), parent.end(), 0); }
  std::size_t find(std::size_t x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  }
  void unite(std::size_t a, std::size_t b) {
    a = find(a);
    b = find(b);
    if (a == b) return;
    if (size[a] < size[b]) std::swap(a, b);
    parent[b] = a;
    size[a] += size[b];
  }
};

// Points closer than `tolerance` joined on a uniform grid of cells of the tolerance: a point's
// neighbours lie in its 3x3x3 cells, and every pair is tested once (a cell with itself and the 13
// cells after it in key order: the rest of its own row and four rows of three cells).
bool grid_unions(CloudView cloud, double tolerance, DisjointSets& sets) {
  const double reach[3] = {tolerance, tolerance, tolerance};
  const UniformGrid grid(cloud, reach);
  if (!grid.usable()) return false;
  const double t2 = tolerance * tolerance;
  const double* X = grid.x();
  const double* Y = grid.y();
  const double* Z = grid.z();
  const std::vector<std::uint32_t>& order = grid.order();
  for (const UniformGrid::Cell& cell : grid.cells()) {
    const std::int64_t cx = cell.c[0], cy = cell.c[1], cz = cell.c[2];
    const std::pair<std::uint32_t, std::uint32_t> rows[4] = {
        grid.row(cx - 1, cx + 1, cy + 1, cz), grid.row(cx - 1, cx + 1, cy - 1, cz + 1),
        grid.row(cx - 1, cx + 1, cy, cz + 1), grid.row(cx - 1, cx + 1, cy + 1, cz + 1)};
    const std::uint32_t own_end = grid.row(cx, cx + 1, cy, cz).second;
    for (std::uint32_t i = cell.begin; i < cell.end; ++i) {
      const double px = X[i], py = Y[i], pz = Z[i];
      auto visit = [&](std::uint32_t b, std::uint32_t e) {
        for (std::uint32_t j = b; j < e; ++j) {
          const double dx = X[j] - px, dy = Y[j] - py, dz = Z[j] - pz;
          if (dx * dx + dy * dy + dz * dz <= t2) sets.unite(order[i], order[j]);
        }
      };
      visit(i + 1, own_end);
      for (const auto& r : rows) visit(r.first, r.second);
    }
  }
  return true;
}

// The same unions from box queries in a kd-tree.
void kdtree_unions(CloudView cloud, double tolerance, DisjointSets& sets) {
  const NeighborIndex index(cloud);
  const double t2 = tolerance * tolerance;
  for (std::size_t i : index.leaf_order()) {
    const double* p = cloud.point(i);
    const double lo[3] = {p[0] - tolerance, p[1] - tolerance, p[2] - tolerance};
    const double hi[3] = {p[0] + tolerance, p[1] + tolerance, p[2] + tolerance};
    index.for_each_in_box(lo, hi, [&](std::size_t j, const double* q) {
      if (j <= i) return;  // each pair once
      const double dx = q[0] - p[0], dy = q[1] - p[1], dz = q[2] - p[2];
      if (dx * dx + dy * dy + dz * dz <= t2) sets.unite(i, j);
    });
  }
}

std::vector<std::int32_t> clusters(CloudView cloud, double tolerance, std::size_t min_size, bool use_grid) {
  check_radius(tolerance, "cluster tolerance", false);
  if (tolerance == 0.0) throw std::invalid_argument("cluster tolerance must be > 0, got 0");
  check_coordinates(cloud.data, cloud.size, "points");
  const std::size_t n = cloud.size;
  std::vector<std::int32_t> labels(n, -1);
  if (n == 0) return labels;
  DisjointSets sets(n);
  if (!use_grid || !grid_unions(cloud, tolerance, sets)) kdtree_unions(cloud, tolerance, sets);
  // Order the clusters by size, then by their first point, so labels do not depend on the tree.
  std::vector<std::size_t> root(n), first(n, n), count(n, 0);
  for (std::size_t i = 0; i < n; ++i) {
    root[i] = sets.find(i);
    count[root[i]]++;
    first[root[i]] = std::min(first[root[i]], i);
  }
  std::vector<std::size_t> roots;
  for (std::size_t i = 0; i < n; ++i)
    if (root[i] == i && count[i] >= std::max<std::size_t>(min_size, 1)) roots.push_back(i);
  std::sort(roots.begin(), roots.end(), [&](std::size_t a, std::size_t b) {
    return count[a] != count[b] ? count[a] > count[b] : first[a] < first[b];
  });
  std::vector<std::int32_t> label_of(n, -1);
  for (std::size_t k = 0; k < roots.size(); ++k) label_of[roots[k]] = static_cast<std::int32_t>(k);
  for (std::size_t i = 0; i < n; ++i) labels[i] = label_of[root[i]];
  return labels;
}

}  // namespace

std::vector<std::int32_t> euclidean_clusters(CloudView cloud, double tolerance, std::size_t min_size) {
  return clusters(cloud, tolerance, min_size, true);
}

std::vector<std::int32_t> euclidean_clusters_kdtree(CloudView cloud, double tolerance, std::size_t min_size) {
  return clusters(cloud, tolerance, min_size, false);
}

}  // namespace sprintblur
