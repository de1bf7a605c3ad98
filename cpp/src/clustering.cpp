#include "sprintblur/clustering.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <stdexcept>
#include <string>

#include "sprintblur/limits.hpp"
#include "sprintblur/neighbor_index.hpp"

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

}  // namespace

std::vector<std::int32_t> euclidean_clusters(CloudView cloud, double tolerance, std::size_t min_size) {
  check_radius(tolerance, "cluster tolerance", false);
  if (tolerance == 0.0) throw std::invalid_argument("cluster tolerance must be > 0, got 0");
  const std::size_t n = cloud.size;
  std::vector<std::int32_t> labels(n, -1);
  if (n == 0) return labels;
  // A box query of half-width `tolerance`, then the sphere test: the box prunes the tree.
  const NeighborIndex index(cloud);
  DisjointSets sets(n);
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

}  // namespace sprintblur
