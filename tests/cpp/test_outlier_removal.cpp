// Statistical outlier removal, both definitions, against brute force.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <numeric>
#include <random>
#include <stdexcept>
#include <vector>

#include "clouds.hpp"
#include "kernel_sets.hpp"
#include "sprintblur/cpu_features.hpp"
#include "sprintblur/neighbor_index.hpp"
#include "sprintblur/outlier_removal.hpp"

using namespace sprintblur;
using namespace testing_clouds;
using namespace testing_kernels;

namespace {
CloudView view(const Cloud& c) { return CloudView{c.data(), c.size() / 3}; }
}  // namespace

TEST_CASE("SOR definitions against brute force", "[sor]") {
  Cloud c = with_duplicates(clusters_with_outliers(300, 14), 2);
  const std::size_t n = c.size() / 3;
  NeighborIndex index(view(c));
  const int k = 6;
  // Sorted distances from every point to all points (itself included, at 0).
  std::vector<std::vector<double>> dist(n);
  for (std::size_t i = 0; i < n; ++i) {
    for (std::size_t j = 0; j < n; ++j) {
      double s = 0;
      for (int a = 0; a < 3; ++a) s += (c[3 * j + a] - c[3 * i + a]) * (c[3 * j + a] - c[3 * i + a]);
      dist[i].push_back(std::sqrt(s));
    }
    std::sort(dist[i].begin(), dist[i].end());
  }
  SECTION("pcl: k true neighbours, <= threshold kept") {
    SorResult r = statistical_outlier_removal(index, k, 1.0, SorDefinition::Pcl);
    std::vector<double> m(n);
    for (std::size_t i = 0; i < n; ++i) {
      for (int j = 1; j <= k; ++j) m[i] += dist[i][j];
      m[i] /= k;
      CHECK(r.mean_distance[i] == Approx(m[i]).margin(1e-12));
    }
    double mean = std::accumulate(m.begin(), m.end(), 0.0) / n, var = 0;
    for (double v : m) var += (v - mean) * (v - mean);
    const double thr = mean + 1.0 * std::sqrt(var / (n - 1));
    CHECK(r.threshold == Approx(thr).epsilon(1e-10));
    for (std::size_t i = 0; i < n; ++i) CHECK(bool(r.keep[i]) == (m[i] <= thr));
  }
  SECTION("open3d: self among the k, zero means dropped, strict threshold") {
    SorResult r = statistical_outlier_removal(index, k, 1.0, SorDefinition::Open3d);
    std::vector<double> m(n);
    for (std::size_t i = 0; i < n; ++i) {
      for (int j = 0; j < k; ++j) m[i] += dist[i][j];
      m[i] /= k;
    }
    double sum = 0;
    for (double v : m) sum += v > 0 ? v : 0;
    const double mean = sum / n;
    double sq = 0;
    for (double v : m) sq += v > 0 ? (v - mean) * (v - mean) : 0;
    const double thr = mean + std::sqrt(sq / (n - 1));
    CHECK(r.threshold == Approx(thr).epsilon(1e-10));
    for (std::size_t i = 0; i < n; ++i) CHECK(bool(r.keep[i]) == (m[i] > 0 && m[i] < thr));
  }
}

TEST_CASE("SOR keeps a point exactly at the threshold and refuses a too-small cloud", "[sor]") {
  // Four points on a line, k = 1: nearest-neighbour distances 1, 1, 1, 3 (the last is far).
  Cloud c = {0, 0, 0, 1, 0, 0, 2, 0, 0, 5, 0, 0};
  NeighborIndex index(view(c));
  SorResult r = statistical_outlier_removal(index, 1, 0.0, SorDefinition::Pcl);
  // Means 1, 1, 1, 3 -> mu = 1.5; ratio 0 puts the threshold at mu: 3 > 1.5 is the only outlier.
  CHECK(r.threshold == Approx(1.5));
  CHECK(r.keep == std::vector<std::uint8_t>{1, 1, 1, 0});
  // All-equal mean distances: sigma = 0, every point sits at the threshold and is kept.
  Cloud g = grid(1, 1, 6, 1.0);
  NeighborIndex gi(view(g));
  SorResult rg = statistical_outlier_removal(gi, 1, 2.0, SorDefinition::Pcl);
  CHECK(std::all_of(rg.keep.begin(), rg.keep.end(), [](std::uint8_t v) { return v == 1; }));
  CHECK_THROWS_AS(statistical_outlier_removal(index, 4, 2.0, SorDefinition::Pcl), std::invalid_argument);
  CHECK_THROWS_AS(statistical_outlier_removal(index, 5, 2.0, SorDefinition::Open3d), std::invalid_argument);
  CHECK_THROWS_AS(statistical_outlier_removal(index, 0, 2.0, SorDefinition::Pcl), std::invalid_argument);
  CHECK_NOTHROW(statistical_outlier_removal(index, 3, 2.0, SorDefinition::Pcl));
}

TEST_CASE("SOR of an empty cloud is empty", "[sor]") {
  Cloud c;
  NeighborIndex index(view(c));
  CHECK(statistical_outlier_removal(index, 10, 2.0, SorDefinition::Pcl).keep.empty());
}

TEST_CASE("threaded and single-threaded SOR agree", "[parallel][sor]") {
  Cloud c = gaussian(20000, 15);
  NeighborIndex index(view(c));
  SorResult s1 = statistical_outlier_removal(index, 10, 2.0, SorDefinition::Pcl, 1);
  SorResult s4 = statistical_outlier_removal(index, 10, 2.0, SorDefinition::Pcl, 4);
  CHECK(s1.keep == s4.keep);
}

namespace {
// Sorted squared distances from point i to every other point of c (itself excluded).
std::vector<double> brute_sorted_d2(const Cloud& c, std::size_t i) {
  std::vector<double> d;
  for (std::size_t j = 0; j < c.size() / 3; ++j) {
    if (j == i) continue;
    const double dx = c[3 * j] - c[3 * i], dy = c[3 * j + 1] - c[3 * i + 1], dz = c[3 * j + 2] - c[3 * i + 2];
    d.push_back(dx * dx + dy * dy + dz * dz);
  }
  std::sort(d.begin(), d.end());
  return d;
}
}  // namespace

TEST_CASE("the cloud SOR's k nearest are brute force's, ties included, bit for bit", "[sor][grid]") {
  // Integer grids and copies tie many distances exactly; the runner-like sheet is the common case.
  const Cloud clouds[] = {grid(9, 7, 11, 0.05), with_duplicates(gaussian(300, 21), 3),
                          with_duplicates(grid(5, 5, 5, 0.1), 2), clusters_with_outliers(1500, 22)};
  for (const Cloud& c : clouds) {
    const std::size_t n = c.size() / 3;
    for (int k : {10, 15}) {
      INFO("n " << n << " k " << k);
      const SorResult r = statistical_outlier_removal(view(c), k, 2.0, SorDefinition::Pcl);
      std::size_t wrong = 0;
      for (std::size_t i = 0; i < n; ++i) {
        // The mean as the kd-tree path forms it: the square roots summed nearest first.
        const std::vector<double> d = brute_sorted_d2(c, i);
        double sum = 0.0;
        for (int j = 0; j < k; ++j) sum += std::sqrt(d[static_cast<std::size_t>(j)]);
        wrong += r.mean_distance[i] == sum / k ? 0 : 1;
      }
      CHECK(wrong == 0);
    }
  }
}

namespace {
// A wavy sheet (what a LiDAR frame is), on a 5 mm lattice: ties and duplicates everywhere.
Cloud lattice_sheet(std::size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::normal_distribution<double> g(0.0, 0.01);
  Cloud c;
  for (std::size_t i = 0; i < n; ++i) {
    const double x = 2.0 * u(rng), y = 1.5 * u(rng);
    const double z = 0.2 * std::sin(3.0 * x) * std::cos(2.0 * y) + g(rng);
    for (double v : {x, y, z}) c.push_back(std::round(v * 200.0) / 200.0);
  }
  return c;
}
}  // namespace

TEST_CASE("SOR gives the scalar kernels' results bit for bit with every kernel set", "[sor][grid][simd]") {
  // The grid path with k + 1 neighbours from 8 to 20 (the small sort up to 16), both definitions,
  // on clouds with tied and duplicated distances; 6,000 points run on several threads.
  const Cloud clouds[] = {grid(9, 7, 11, 0.05), with_duplicates(gaussian(400, 31), 3),
                          with_duplicates(grid(6, 6, 6, 0.1), 2), clusters_with_outliers(3000, 32),
                          lattice_sheet(2000, 33), lattice_sheet(6000, 34)};
  const std::vector<Kernels> sets = kernel_sets();
  INFO("kernel sets on this CPU: " << sets.size());
  for (const Cloud& c : clouds) {
    for (int k : {7, 10, 15, 19}) {
      for (SorDefinition def : {SorDefinition::Pcl, SorDefinition::Open3d}) {
        SorResult want;
        {
          KernelCap cap(Kernels::Scalar);
          want = statistical_outlier_removal(view(c), k, 2.0, def, 1);
        }
        for (Kernels set : sets) {
          for (int threads : {1, 3}) {
            INFO("n " << c.size() / 3 << " k " << k << " open3d " << (def == SorDefinition::Open3d) << " set "
                      << static_cast<int>(set) << " threads " << threads);
            KernelCap cap(set);
            const SorResult got = statistical_outlier_removal(view(c), k, 2.0, def, threads);
            CHECK(same_bits(got.mean_distance, want.mean_distance));
            CHECK(got.keep == want.keep);
            CHECK(std::memcmp(&got.threshold, &want.threshold, sizeof(double)) == 0);
          }
        }
      }
    }
  }
}

TEST_CASE("SOR's k nearest are brute force's with every kernel set", "[sor][grid][simd]") {
  // The small clouds lie in 3x3x3 cells or little more: every point's candidates are the cloud.
  const Cloud clouds[] = {lattice_sheet(1500, 35), with_duplicates(lattice_sheet(400, 36), 2),
                          clusters_with_outliers(1200, 37), gaussian(60, 38), lattice_sheet(150, 39),
                          clusters_with_outliers(250, 40)};
  for (const Cloud& c : clouds) {
    const std::size_t n = c.size() / 3;
    std::vector<std::vector<double>> sorted(n);
    for (std::size_t i = 0; i < n; ++i) sorted[i] = brute_sorted_d2(c, i);
    for (Kernels set : kernel_sets()) {
      KernelCap cap(set);
      for (int k : {10, 15}) {
        INFO("n " << n << " k " << k << " set " << static_cast<int>(set));
        const SorResult r = statistical_outlier_removal(view(c), k, 2.0, SorDefinition::Pcl);
        std::size_t wrong = 0;
        for (std::size_t i = 0; i < n; ++i) {
          double sum = 0.0;
          for (int j = 0; j < k; ++j) sum += std::sqrt(sorted[i][static_cast<std::size_t>(j)]);
          wrong += r.mean_distance[i] == sum / k ? 0 : 1;
        }
        CHECK(wrong == 0);
      }
    }
  }
}

TEST_CASE("SOR of small clouds (the cells around a point hold all of it) equals the kd-tree's", "[sor][grid][simd]") {
  // Clouds of a few cells a side, where a point's candidates are the whole cloud and no row of
  // cells may be left out; sheets, blobs and two clumps.
  for (Kernels set : kernel_sets()) {
    KernelCap cap(set);
    std::size_t wrong = 0;
    for (unsigned seed = 0; seed < 300; ++seed) {
      std::mt19937 rng(seed);
      std::normal_distribution<double> g(0.0, 1.0);
      const std::size_t n = 12 + seed % 290;
      Cloud c(3 * n);
      for (std::size_t i = 0; i < n; ++i) {
        c[3 * i] = g(rng);
        c[3 * i + 1] = seed % 3 == 0 ? 0.3 * g(rng) : g(rng);
        c[3 * i + 2] = seed % 3 == 1 ? 0.01 * g(rng) : seed % 3 == 2 ? (i % 2 ? 2.0 : 0.0) + 0.2 * g(rng) : g(rng);
      }
      const NeighborIndex index(view(c));
      for (int k : {7, 10, 15}) {
        if (static_cast<std::size_t>(k) + 1 > n) continue;
        const SorResult got = statistical_outlier_removal(view(c), k, 2.0, SorDefinition::Pcl);
        const SorResult want = statistical_outlier_removal(index, k, 2.0, SorDefinition::Pcl);
        wrong += same_bits(got.mean_distance, want.mean_distance) ? 0 : 1;
      }
    }
    INFO("set " << static_cast<int>(set));
    CHECK(wrong == 0);
  }
}
