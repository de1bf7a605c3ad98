// Euclidean clustering against brute-force connected components.
#include <catch2/catch.hpp>

#include <cmath>
#include <map>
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
