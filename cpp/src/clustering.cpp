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

// Points closer than `tolerance` joined on a uniform grid of cells of half the tolerance, cell
// by cell rather than pair by pair: a cell whose points' bounding box is within the tolerance is
// one component at once, and two such cells are joined by their first pair within the tolerance,
// or without a test where their joint box is within it, or skipped where the boxes are further
// apart or the cells already joined. The bounds are computed with the pair test's own operations
// in its order, and rounding is monotonic, so each decision is the one the pair tests would make.
// Two points within the tolerance lie at most two cells apart on every axis: a cell meets the
// rest of its own row's next two cells and the 5x5 rows after its own in key order.
bool grid_unions(CloudView cloud, double tolerance, DisjointSets& sets) {
  const double reach[3] = {0.5 * tolerance, 0.5 * tolerance, 0.5 * tolerance};
  const UniformGrid grid(cloud, reach);
  if (!grid.usable()) return false;
  const double t2 = tolerance * tolerance;
  const double* X = grid.x();
  const double* Y = grid.y();
  const double* Z = grid.z();
  const std::vector<std::uint32_t>& order = grid.order();
  const std::vector<UniformGrid::Cell>& cells = grid.cells();
  const std::size_t n_cells = cells.size();
  struct Box {
    double lo[3], hi[3];
  };
  std::vector<Box> box(n_cells);
  std::vector<std::uint32_t> cell_at(grid.size());
  std::vector<char> whole(n_cells, 0);
  auto sq = [](double a, double b, double c) { return a * a + b * b + c * c; };
  for (std::size_t k = 0; k < n_cells; ++k) {
    const UniformGrid::Cell& cell = cells[k];
    Box& b = box[k];
    b.lo[0] = b.hi[0] = X[cell.begin];
    b.lo[1] = b.hi[1] = Y[cell.begin];
    b.lo[2] = b.hi[2] = Z[cell.begin];
    for (std::uint32_t i = cell.begin; i < cell.end; ++i) {
      cell_at[i] = static_cast<std::uint32_t>(k);
      b.lo[0] = std::min(b.lo[0], X[i]);
      b.hi[0] = std::max(b.hi[0], X[i]);
      b.lo[1] = std::min(b.lo[1], Y[i]);
      b.hi[1] = std::max(b.hi[1], Y[i]);
      b.lo[2] = std::min(b.lo[2], Z[i]);
      b.hi[2] = std::max(b.hi[2], Z[i]);
    }
    if (sq(b.hi[0] - b.lo[0], b.hi[1] - b.lo[1], b.hi[2] - b.lo[2]) <= t2) {
      whole[k] = 1;
      for (std::uint32_t i = cell.begin + 1; i < cell.end; ++i) sets.unite(order[cell.begin], order[i]);
    } else {
      for (std::uint32_t i = cell.begin; i < cell.end; ++i)
        for (std::uint32_t j = i + 1; j < cell.end; ++j)
          if (sq(X[j] - X[i], Y[j] - Y[i], Z[j] - Z[i]) <= t2) sets.unite(order[i], order[j]);
    }
  }
  auto join_cells = [&](std::size_t a, std::size_t b) {
    const Box &A = box[a], &B = box[b];
    double gap[3], far[3];
    for (int ax = 0; ax < 3; ++ax) {
      gap[ax] = std::max(0.0, std::max(B.lo[ax] - A.hi[ax], A.lo[ax] - B.hi[ax]));
      far[ax] = std::max(B.hi[ax] - A.lo[ax], A.hi[ax] - B.lo[ax]);
    }
    if (sq(gap[0], gap[1], gap[2]) > t2) return;
    const UniformGrid::Cell &ca = cells[a], &cb = cells[b];
    const bool both_whole = whole[a] && whole[b];
    if (both_whole && sets.find(order[ca.begin]) == sets.find(order[cb.begin])) return;
    if (sq(far[0], far[1], far[2]) <= t2) {
      // Every pair is within: one component, whatever was known of each cell.
      for (std::uint32_t i = ca.begin; i < ca.end; ++i) sets.unite(order[cb.begin], order[i]);
      for (std::uint32_t j = cb.begin + 1; j < cb.end; ++j) sets.unite(order[cb.begin], order[j]);
      return;
    }
    for (std::uint32_t i = ca.begin; i < ca.end; ++i) {
      const double px = X[i], py = Y[i], pz = Z[i];
      for (std::uint32_t j = cb.begin; j < cb.end; ++j) {
        if (sq(X[j] - px, Y[j] - py, Z[j] - pz) <= t2) {
          sets.unite(order[i], order[j]);
          if (both_whole) return;  // one pair joins the two components
        }
      }
    }
  };
  auto join_row = [&](std::size_t a, std::pair<std::uint32_t, std::uint32_t> r) {
    if (r.first >= r.second) return;
    for (std::uint32_t b = cell_at[r.first]; b <= cell_at[r.second - 1]; ++b) join_cells(a, b);
  };
  for (std::size_t k = 0; k < n_cells; ++k) {
    const std::int64_t cx = cells[k].c[0], cy = cells[k].c[1], cz = cells[k].c[2];
    join_row(k, grid.row(cx + 1, cx + 2, cy, cz));
    for (std::int64_t dy = 1; dy <= 2; ++dy) join_row(k, grid.row(cx - 2, cx + 2, cy + dy, cz));
    for (std::int64_t dz = 1; dz <= 2; ++dz)
      for (std::int64_t dy = -2; dy <= 2; ++dy) join_row(k, grid.row(cx - 2, cx + 2, cy + dy, cz + dz));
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
