// Euclidean clustering against brute-force connected components.
#include <catch2/catch.hpp>

#include <cmath>
#include <map>
#include <random>
#include <stdexcept>
#include <vector>

#include "clouds.hpp"
#include "sprintblur/clustering.hpp"

using namespace sprintblur;
using namespace testing_clouds;

TEST_CASE("clusters are the connected components of the tolerance graph", "[clustering]") {
  Cloud c = clusters_with_outliers(900, 21);
  const std::size_t n = c.size() / 3;
  const double tol = 0.08;
  // Brute force: flood fill over all pairs.
  std::vector<int> comp(n, -1);
  int next = 0;
  for (std::size_t s = 0; s < n; ++s) {
    if (comp[s] >= 0) continue;
    std::vector<std::size_t> stack = {s};
    comp[s] = next;
    while (!stack.empty()) {
      std::size_t i = stack.back();
      stack.pop_back();
      for (std::size_t j = 0; j < n; ++j) {
        double d2 = 0;
        for (int a = 0; a < 3; ++a) d2 += (c[3 * i + a] - c[3 * j + a]) * (c[3 * i + a] - c[3 * j + a]);
        if (comp[j] < 0 && d2 <= tol * tol) {
          comp[j] = next;
          stack.push_back(j);
        }
      }
    }
    ++next;
  }
  std::vector<std::int32_t> labels = euclidean_clusters(CloudView{c.data(), n}, tol, 1);
  // Same partition: a one-to-one map between component ids and labels.
  std::map<int, std::int32_t> forward;
  std::map<std::int32_t, int> backward;
  for (std::size_t i = 0; i < n; ++i) {
    REQUIRE(labels[i] >= 0);
    auto f = forward.emplace(comp[i], labels[i]).first;
    auto b = backward.emplace(labels[i], comp[i]).first;
    CHECK(f->second == labels[i]);
    CHECK(b->second == comp[i]);
  }
  // Label 0 is the largest cluster.
  std::map<std::int32_t, int> sizes;
  for (auto l : labels) sizes[l]++;
  for (auto& [l, s] : sizes) CHECK(s <= sizes[0]);
}

TEST_CASE("small clusters are dropped and bad tolerances refused", "[clustering]") {
  Cloud c = {0, 0, 0, 0.05, 0, 0, 0.1, 0, 0, 5, 5, 5};
  auto labels = euclidean_clusters(CloudView{c.data(), 4}, 0.06, 2);
  CHECK(labels == std::vector<std::int32_t>{0, 0, 0, -1});
  CHECK_THROWS_AS(euclidean_clusters(CloudView{c.data(), 4}, 0.0, 1), std::invalid_argument);
  CHECK_THROWS_AS(euclidean_clusters(CloudView{c.data(), 4}, std::nan(""), 1), std::invalid_argument);
  CHECK(euclidean_clusters(CloudView{nullptr, 0}, 0.1, 1).empty());
}

TEST_CASE("the grid's labels are the kd-tree's, pairs at the tolerance and duplicates included", "[clustering]") {
  std::vector<std::pair<Cloud, double>> cases;
  cases.emplace_back(clusters_with_outliers(900, 22), 0.08);
  cases.emplace_back(gaussian(3000, 23), 0.05);
  cases.emplace_back(gaussian(3000, 24), 0.25);  // dense: most cells within the tolerance
  // A lattice at exactly the tolerance (0.25 is exact in binary): every joint is a tie.
  Cloud lattice;
  for (int i = 0; i < 12; ++i)
    for (int j = 0; j < 5; ++j)
      for (int k = 0; k < 5; ++k)
        if ((i * 7 + j * 3 + k) % 5 != 0) lattice.insert(lattice.end(), {0.25 * i, 0.25 * j, 0.25 * k});
  cases.emplace_back(lattice, 0.25);
  // Chains along the diagonal just inside and just outside the tolerance, and duplicates.
  Cloud chains;
  const double step = 0.1 / std::sqrt(3.0);
  for (int i = 0; i < 40; ++i) {
    const double s = i * step * (i % 9 == 4 ? 1.0000001 : 0.9999999);
    chains.insert(chains.end(), {s, s, s});
    chains.insert(chains.end(), {s + 3.0, 0.0, 0.0});
    chains.insert(chains.end(), {s + 3.0, 0.0, 0.0});
  }
  cases.emplace_back(chains, 0.1);
  // Small groups far apart: more rows than a row table is kept for (rows found by search).
  Cloud spread;
  std::mt19937 rng(25);
  std::uniform_real_distribution<double> far(-500.0, 500.0), near(-0.3, 0.3);
  for (int g = 0; g < 60; ++g) {
    const double cx = far(rng), cy = far(rng), cz = 0.01 * far(rng);
    for (int i = 0; i < 8; ++i) spread.insert(spread.end(), {cx + near(rng), cy + near(rng), cz + near(rng)});
  }
  cases.emplace_back(spread, 0.25);
  for (std::size_t c = 0; c < cases.size(); ++c) {
    const Cloud& cloud = cases[c].first;
    const CloudView view{cloud.data(), cloud.size() / 3};
    for (std::size_t min_size : {std::size_t{1}, std::size_t{3}}) {
      INFO("case " << c << ", min_size " << min_size);
      CHECK(euclidean_clusters(view, cases[c].second, min_size) ==
            euclidean_clusters_kdtree(view, cases[c].second, min_size));
    }
  }
}
