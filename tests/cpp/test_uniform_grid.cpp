// The uniform grid and what runs on it (SOR's k nearest, the correction, clustering) against the
// kd-tree paths and brute force: the same neighbour sets, bit-identical SOR, the same labels.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <vector>

#include "clouds.hpp"
#include "sprintblur/clustering.hpp"
#include "sprintblur/correction.hpp"
#include "sprintblur/neighbor_index.hpp"
#include "sprintblur/outlier_removal.hpp"
#include "sprintblur/uniform_grid.hpp"

using namespace sprintblur;
using namespace testing_clouds;

namespace {
CloudView view(const Cloud& c) { return CloudView{c.data(), c.size() / 3}; }
const double kInf = std::numeric_limits<double>::infinity();

Cloud shifted(Cloud c, double dx, double dy, double dz) {
  for (std::size_t i = 0; i < c.size(); i += 3) {
    c[i] += dx;
    c[i + 1] += dy;
    c[i + 2] += dz;
  }
  return c;
}

// A thin blurred surface, as a LiDAR frame of a runner: points on a bent sheet plus noise.
Cloud sheet(std::size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::normal_distribution<double> g(0.0, 0.01);
  Cloud c;
  for (std::size_t i = 0; i < n; ++i) {
    const double a = u(rng), b = u(rng);
    c.insert(c.end(), {20.0 + 0.4 * a + 0.1 * std::sin(6 * b) + g(rng), 0.6 * b - 0.3 + g(rng), 1.8 * a + g(rng)});
  }
  return c;
}

// Points spread over a scene far larger than the cells: the grid keeps only occupied cells.
Cloud scene(std::size_t n, unsigned seed) {
  Cloud c = clusters_with_outliers(n, seed);
  std::mt19937 rng(seed + 1);
  std::uniform_real_distribution<double> u(-300.0, 300.0);
  for (std::size_t i = 0; i < n / 10; ++i) c.insert(c.end(), {u(rng), u(rng), 0.01 * u(rng)});
  return c;
}

std::vector<Cloud> test_clouds() {
  return {gaussian(700, 1),
          clusters_with_outliers(1500, 2),
          with_duplicates(gaussian(200, 3), 3),
          grid(12, 7, 9, 0.05),
          sheet(2000, 4),
          shifted(sheet(800, 5), -9.9e6, 5e6, 1e3),
          scene(1200, 6),
          grid(1, 1, 40, 0.1),
          Cloud(3 * 30, 0.5)};
}
}  // namespace

TEST_CASE("points within the reach fall in the same or adjacent cells", "[grid]") {
  for (const Cloud& c : test_clouds()) {
    const std::size_t n = c.size() / 3;
    for (double reach : {0.05, 0.013, 0.5}) {
      const double r3[3] = {reach, reach * 0.5, reach * 2.0};
      const UniformGrid g(view(c), r3);
      REQUIRE(g.usable());
      // Each point appears once, in the cell its coordinates give.
      std::vector<int> seen(n, 0);
      std::size_t misplaced = 0;
      for (const auto& cell : g.cells())
        for (std::uint32_t p = cell.begin; p < cell.end; ++p) {
          ++seen[g.order()[p]];
          for (int a = 0; a < 3; ++a) misplaced += g.cell_of(c[3 * g.order()[p] + a], a) != cell.c[a];
        }
      CHECK(misplaced == 0);
      CHECK(std::all_of(seen.begin(), seen.end(), [](int s) { return s == 1; }));
      std::size_t apart = 0;
      for (std::size_t i = 0; i < n; i += 7)
        for (std::size_t j = 0; j < n; ++j)
          for (int a = 0; a < 3; ++a)
            if (std::fabs(c[3 * i + a] - c[3 * j + a]) <= r3[a] &&
                std::abs(g.cell_of(c[3 * i + a], a) - g.cell_of(c[3 * j + a], a)) > 1)
              ++apart;
      CHECK(apart == 0);
    }
  }
  const double tiny[3] = {1e-9, 1e-9, 1e-9};
  Cloud wide = {0, 0, 0, 1e4, 1e4, 1e4};
  CHECK_FALSE(UniformGrid(view(wide), tiny).usable());
}

TEST_CASE("grid SOR equals the kd-tree SOR bit for bit", "[grid][sor]") {
  std::vector<Cloud> clouds = test_clouds();
  for (Cloud& c : clouds) {
    const NeighborIndex index(view(c));
    for (int k : {1, 3, 10, 25}) {
      for (SorDefinition def : {SorDefinition::Pcl, SorDefinition::Open3d}) {
        if (static_cast<std::size_t>(k) + 1 > c.size() / 3) continue;
        INFO("n " << c.size() / 3 << " k " << k);
        const SorResult a = statistical_outlier_removal(index, k, 2.0, def);
        const SorResult b = statistical_outlier_removal(view(c), k, 2.0, def);
        CHECK(a.mean_distance == b.mean_distance);
        CHECK(a.keep == b.keep);
        CHECK((a.threshold == b.threshold || (std::isnan(a.threshold) && std::isnan(b.threshold))));
      }
    }
  }
  // The smallest cloud PCL's definition allows, and many threads on a large one.
  Cloud small = gaussian(11, 7);
  CHECK(statistical_outlier_removal(view(small), 10, 1.0, SorDefinition::Pcl).mean_distance ==
        statistical_outlier_removal(NeighborIndex(view(small)), 10, 1.0, SorDefinition::Pcl).mean_distance);
  CHECK_THROWS_AS(statistical_outlier_removal(view(small), 11, 1.0, SorDefinition::Pcl), std::invalid_argument);
  Cloud big = sheet(30000, 8);
  const SorResult one = statistical_outlier_removal(view(big), 10, 2.0, SorDefinition::Pcl, 1);
  const SorResult four = statistical_outlier_removal(view(big), 10, 2.0, SorDefinition::Pcl, 4);
  const SorResult tree = statistical_outlier_removal(NeighborIndex(view(big)), 10, 2.0, SorDefinition::Pcl, 1);
  CHECK(one.mean_distance == four.mean_distance);
  CHECK(one.mean_distance == tree.mean_distance);
  CHECK(one.keep == tree.keep);
  // Most of a cloud on one spot (the kd-tree's case) and a whole cloud on one spot.
  Cloud piled = sheet(3000, 10);
  for (std::size_t i = 0; i < 2000; ++i) piled.insert(piled.end(), {20.1, 0.0, 0.9});
  CHECK(statistical_outlier_removal(view(piled), 10, 2.0, SorDefinition::Pcl).mean_distance ==
        statistical_outlier_removal(NeighborIndex(view(piled)), 10, 2.0, SorDefinition::Pcl).mean_distance);
  Cloud same(3 * 500, 1.5);
  CHECK(statistical_outlier_removal(view(same), 10, 2.0, SorDefinition::Open3d).keep ==
        statistical_outlier_removal(NeighborIndex(view(same)), 10, 2.0, SorDefinition::Open3d).keep);
}

TEST_CASE("grid correction equals brute force and the kd-tree path", "[grid][correction]") {
  const double regions[][3] = {{0.4, 0.05, 0.05}, {0.05, 0.01, 0.01}, {0.2, 0.05, 0.03}, {0.5, kInf, kInf},
                               {0.1, 0.05, 0.05}, {0.05, 0.05, 0.05}, {3.0, 1.0, 1.0}, {1e-4, 1e-4, 1e-4},
                               {0.1, 1e-9, 0.2}};
  for (const Cloud& c : test_clouds()) {
    if (c.size() / 3 > 1500) continue;  // brute force is quadratic
    for (const auto& reg : regions) {
      INFO("n " << c.size() / 3 << " region " << reg[0] << " " << reg[1] << " " << reg[2]);
      const CorrectionRegion region{reg[0], reg[1], reg[2]};
      std::vector<double> out(c.size()), tree(c.size());
      std::vector<std::uint32_t> counts(c.size() / 3), tree_counts(c.size() / 3);
      constrained_centroid(view(c), region, out.data(), counts.data());
      constrained_centroid_kdtree(view(c), region, tree.data(), tree_counts.data());
      std::vector<std::uint32_t> want_counts;
      const std::vector<double> want = brute_correction(c, reg[0], reg[1], reg[2], &want_counts);
      CHECK(counts == want_counts);
      CHECK(tree_counts == want_counts);
      double worst = 0;
      for (std::size_t i = 0; i < out.size(); ++i)
        worst = std::max(worst, std::fabs(out[i] - want[i]) / std::max(1.0, std::fabs(want[i])));
      CHECK(worst < 1e-12);
    }
  }
}

TEST_CASE("grid correction does not depend on the number of threads", "[grid][correction][parallel]") {
  Cloud c = sheet(40000, 9);
  std::vector<double> a(c.size()), b(c.size()), t(c.size());
  std::vector<std::uint32_t> ca(c.size() / 3), cb(c.size() / 3), ct(c.size() / 3);
  constrained_centroid(view(c), {0.3, 0.03, 0.03}, a.data(), ca.data(), 1);
  constrained_centroid(view(c), {0.3, 0.03, 0.03}, b.data(), cb.data(), 3);
  constrained_centroid_kdtree(view(c), {0.3, 0.03, 0.03}, t.data(), ct.data(), 1);
  CHECK(a == b);
  CHECK(ca == cb);
  CHECK(ca == ct);
  double worst = 0;
  for (std::size_t i = 0; i < a.size(); ++i) worst = std::max(worst, std::fabs(a[i] - t[i]));
  CHECK(worst < 1e-12);
}

TEST_CASE("grid clustering gives the kd-tree's labels", "[grid][clustering]") {
  for (const Cloud& c : test_clouds()) {
    for (double tol : {0.02, 0.05, 0.08, 0.25, 1.0, 1e-10}) {
      INFO("n " << c.size() / 3 << " tolerance " << tol);
      for (std::size_t min_size : {1, 3}) {
        CHECK(euclidean_clusters(view(c), tol, min_size) == euclidean_clusters_kdtree(view(c), tol, min_size));
      }
    }
  }
}

TEST_CASE("sor_then_correct equals SOR and then the correction of the inliers", "[grid][sor][correction]") {
  for (const Cloud& c : {sheet(2500, 11), clusters_with_outliers(1200, 12)}) {
    const SorCorrection both = sor_then_correct(view(c), 10, 2.0, SorDefinition::Pcl, {0.4, 0.05, 0.05});
    const SorResult sor = statistical_outlier_removal(view(c), 10, 2.0, SorDefinition::Pcl);
    CHECK(both.sor.keep == sor.keep);
    Cloud kept;
    for (std::size_t i = 0; i < sor.keep.size(); ++i)
      if (sor.keep[i]) kept.insert(kept.end(), c.begin() + 3 * i, c.begin() + 3 * i + 3);
    std::vector<double> out(kept.size());
    std::vector<std::uint32_t> counts(kept.size() / 3);
    constrained_centroid(view(kept), {0.4, 0.05, 0.05}, out.data(), counts.data());
    CHECK(both.corrected == out);
    CHECK(both.counts == counts);
  }
  Cloud c = gaussian(30, 13);
  CHECK_THROWS_AS(sor_then_correct(view(c), 10, 2.0, SorDefinition::Pcl, {-1.0, 0.05, 0.05}), std::invalid_argument);
  CHECK_THROWS_AS(sor_then_correct(view(c), 40, 2.0, SorDefinition::Pcl, {0.4, 0.05, 0.05}), std::invalid_argument);
}
