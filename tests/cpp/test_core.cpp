// Core properties of the neighbour index, the correction and SOR, against brute force and PCL.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>

#include "clouds.hpp"
#include "sprintblur/correction.hpp"
#include "sprintblur/neighbor_index.hpp"
#include "sprintblur/outlier_removal.hpp"
#include "sprintblur/pcl_reference.hpp"

using namespace sprintblur;
using namespace testing_clouds;

namespace {
CloudView view(const Cloud& c) { return CloudView{c.data(), c.size() / 3}; }
const double kInf = std::numeric_limits<double>::infinity();
}  // namespace

TEST_CASE("knn returns the true nearest distances, self first", "[index]") {
  Cloud c = gaussian(500, 1);
  NeighborIndex index(view(c));
  std::vector<std::size_t> idx(8);
  std::vector<double> d2(8);
  for (std::size_t i = 0; i < 500; i += 37) {
    REQUIRE(index.knn(c.data() + 3 * i, 8, idx.data(), d2.data()) == 8);
    std::vector<double> all;
    for (std::size_t j = 0; j < 500; ++j) {
      double s = 0;
      for (int a = 0; a < 3; ++a) s += (c[3 * j + a] - c[3 * i + a]) * (c[3 * j + a] - c[3 * i + a]);
      all.push_back(s);
    }
    std::sort(all.begin(), all.end());
    CHECK(d2[0] == 0.0);
    for (int k = 0; k < 8; ++k) CHECK(d2[k] == Approx(all[k]).margin(1e-15));
  }
}

TEST_CASE("box query finds exactly the points inside the box", "[index]") {
  Cloud c = clusters_with_outliers(3000, 2);
  const double stretch[3] = {0.5, 20.0, 3.0};
  NeighborIndex plain(view(c)), scaled(view(c), stretch);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.5);
  for (int trial = 0; trial < 50; ++trial) {
    double lo[3], hi[3];
    for (int a = 0; a < 3; ++a) {
      double p = u(rng), q = u(rng);
      lo[a] = std::min(p, q);
      hi[a] = std::max(p, q) + (a == 2 ? 1.0 : 0.0);
    }
    std::vector<std::size_t> got, got_scaled;
    plain.for_each_in_box(lo, hi, [&](std::size_t i, const double*) { got.push_back(i); });
    scaled.for_each_in_box(lo, hi, [&](std::size_t i, const double*) { got_scaled.push_back(i); });
    std::sort(got.begin(), got.end());
    std::sort(got_scaled.begin(), got_scaled.end());
    std::vector<std::size_t> want;
    for (std::size_t i = 0; i < c.size() / 3; ++i) {
      bool in = true;
      for (int a = 0; a < 3; ++a) in = in && c[3 * i + a] >= lo[a] && c[3 * i + a] <= hi[a];
      if (in) want.push_back(i);
    }
    CHECK(got == want);
    CHECK(got_scaled == want);
  }
  std::vector<std::size_t> idx(3);
  std::vector<double> d(3);
  CHECK_THROWS_AS(scaled.knn(c.data(), 3, idx.data(), d.data()), std::logic_error);
}

TEST_CASE("correction equals the brute-force centroid for many regions", "[correction]") {
  const Cloud clouds[] = {gaussian(700, 4), clusters_with_outliers(600, 5), with_duplicates(gaussian(150, 6), 3),
                          grid(8, 6, 10, 0.05)};
  const double regions[][3] = {{0.0, 0.0, 0.0},   {0.05, 0.01, 0.01}, {0.2, 0.05, 0.03}, {0.5, kInf, kInf},
                               {0.3, 0.0, kInf},  {kInf, 0.1, 0.1},   {kInf, kInf, kInf}, {0.1, 0.05, 0.05}};
  for (const Cloud& c : clouds) {
    for (const auto& reg : regions) {
      CorrectionRegion region{reg[0], reg[1], reg[2]};
      std::vector<double> out(c.size());
      std::vector<std::uint32_t> counts(c.size() / 3);
      constrained_centroid(view(c), region, out.data(), counts.data());
      std::vector<std::uint32_t> want_counts;
      std::vector<double> want = brute_correction(c, reg[0], reg[1], reg[2], &want_counts);
      CHECK(counts == want_counts);
      double worst = 0;
      for (std::size_t i = 0; i < out.size(); ++i) worst = std::max(worst, std::fabs(out[i] - want[i]));
      CHECK(worst < 1e-12);
    }
  }
}

TEST_CASE("a point without neighbours keeps its place", "[correction]") {
  Cloud c = {0, 0, 0, 1, 0, 0, 0, 5, 0};
  std::vector<double> out(9);
  constrained_centroid(view(c), {0.5, kInf, kInf}, out.data());
  CHECK(out == c);
  constrained_centroid(view(c), {1.0, kInf, kInf}, out.data());
  CHECK(out[0] == 0.5);
  CHECK(out[3] == 0.5);
  CHECK(out[7] == 5.0);
}

TEST_CASE("correction does not depend on point order", "[correction]") {
  Cloud c = clusters_with_outliers(800, 7);
  const std::size_t n = c.size() / 3;
  std::vector<std::size_t> perm(n);
  std::iota(perm.begin(), perm.end(), 0);
  std::shuffle(perm.begin(), perm.end(), std::mt19937(8));
  Cloud shuffled(c.size());
  for (std::size_t i = 0; i < n; ++i)
    for (int a = 0; a < 3; ++a) shuffled[3 * i + a] = c[3 * perm[i] + a];
  std::vector<double> oa(c.size()), ob(c.size());
  constrained_centroid(view(c), {0.15, 0.04, 0.04}, oa.data(), nullptr, 2);
  constrained_centroid(view(shuffled), {0.15, 0.04, 0.04}, ob.data(), nullptr, 1);
  for (std::size_t i = 0; i < n; ++i)
    for (int a = 0; a < 3; ++a) CHECK(ob[3 * i + a] == Approx(oa[3 * perm[i] + a]).margin(1e-12));
}

TEST_CASE("bad regions are refused", "[correction]") {
  Cloud c = gaussian(20, 9);
  std::vector<double> out(c.size());
  CHECK_THROWS_AS(constrained_centroid(view(c), {-0.1, 1, 1}, out.data()), std::invalid_argument);
  CHECK_THROWS_AS(constrained_centroid(view(c), {0.1, std::nan(""), 1}, out.data()), std::invalid_argument);
  CHECK_THROWS_AS(constrained_centroid(view(c), {0.1, 1, -1e-9}, out.data()), std::invalid_argument);
}

TEST_CASE("PCL-definition SOR mask equals pcl::StatisticalOutlierRemoval", "[sor][pcl]") {
  // PCL computes in float: give both the same float-representable coordinates.
  auto to_float = [](Cloud c) {
    for (double& v : c) v = static_cast<double>(static_cast<float>(v));
    return c;
  };
  const Cloud clouds[] = {to_float(gaussian(2000, 10)), to_float(clusters_with_outliers(3000, 11)),
                          to_float(with_duplicates(clusters_with_outliers(400, 12), 2)),
                          to_float(gaussian(50, 13, 1.0, 1.0, 1.0))};
  const std::pair<int, double> params[] = {{10, 2.0}, {5, 1.0}, {20, 0.5}, {1, 3.0}};
  for (const Cloud& c : clouds) {
    NeighborIndex index(view(c));
    for (auto [k, ratio] : params) {
      SorResult ours = statistical_outlier_removal(index, k, ratio, SorDefinition::Pcl);
      std::vector<std::uint8_t> pcl = pcl_statistical_outlier_mask(view(c), k, ratio);
      CHECK(ours.keep == pcl);
    }
  }
}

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

TEST_CASE("empty clouds give empty results", "[sor][correction]") {
  Cloud c;
  NeighborIndex index(view(c));
  CHECK(statistical_outlier_removal(index, 10, 2.0, SorDefinition::Pcl).keep.empty());
  constrained_centroid(view(c), {0.5, 0.1, 0.1}, nullptr);
  std::vector<std::size_t> idx(3);
  std::vector<double> d(3);
  CHECK(index.knn(nullptr, 3, idx.data(), d.data()) == 0);
}

TEST_CASE("threaded and single-threaded results agree", "[parallel]") {
  Cloud c = gaussian(20000, 15);
  NeighborIndex index(view(c));
  std::vector<double> a(c.size()), b(c.size());
  constrained_centroid(view(c), {0.1, 0.03, 0.03}, a.data(), nullptr, 1);
  constrained_centroid(view(c), {0.1, 0.03, 0.03}, b.data(), nullptr, 4);
  CHECK(a == b);
  SorResult s1 = statistical_outlier_removal(index, 10, 2.0, SorDefinition::Pcl, 1);
  SorResult s4 = statistical_outlier_removal(index, 10, 2.0, SorDefinition::Pcl, 4);
  CHECK(s1.keep == s4.keep);
}
