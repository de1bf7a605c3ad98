// The accepted numeric range (sprintblur/limits.hpp): refusals beyond it, exact answers at its
// edge, and results that scale exactly with the cloud inside it.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "clouds.hpp"
#include "sprintblur/clustering.hpp"
#include "sprintblur/correction.hpp"
#include "sprintblur/grouping.hpp"
#include "sprintblur/limits.hpp"
#include "sprintblur/neighbor_index.hpp"
#include "sprintblur/outlier_removal.hpp"

using namespace sprintblur;
using namespace testing_clouds;
using Catch::Matchers::Contains;

namespace {
CloudView view(const Cloud& c) { return CloudView{c.data(), c.size() / 3}; }
const double kInf = std::numeric_limits<double>::infinity();

// A small cloud with one coordinate replaced.
Cloud with_value(double v, int row = 3, int axis = 1) {
  Cloud c = gaussian(12, 31);
  c[3 * row + axis] = v;
  return c;
}
}  // namespace

TEST_CASE("coordinates beyond 1e7 m are refused by every entry point, naming the value", "[limits]") {
  for (double v : {1e8, -1e8, 1e155, 1e308, -1e308, 1e7 * (1 + 1e-15)}) {
    INFO("value " << v);
    Cloud c = with_value(v);
    std::vector<double> out(c.size());
    CHECK_THROWS_AS(NeighborIndex(view(c)), std::invalid_argument);
    CHECK_THROWS_WITH(NeighborIndex(view(c)), Contains("row 3") && Contains("1e7"));
    CHECK_THROWS_AS(constrained_centroid(view(c), {0.1, 0.05, 0.05}, out.data()), std::invalid_argument);
    CHECK_THROWS_AS(constrained_centroid(view(c), {kInf, kInf, kInf}, out.data()), std::invalid_argument);
    CHECK_THROWS_AS(euclidean_clusters(view(c), 0.1, 1), std::invalid_argument);
    std::vector<float> f(c.begin(), c.end());  // 1e155 and 1e308 become inf in float: refused too
    if (std::fabs(f[3 * 3 + 1]) > kCoordinateLimit) {  // (1e7 (1 + 1e-15) rounds to 1e7 in float)
      std::vector<std::int64_t> idx(12 * 4);
      CHECK_THROWS_AS(farthest_point_sample(f.data(), 1, 12, 4, nullptr, idx.data()), std::invalid_argument);
      CHECK_THROWS_AS(ball_query(f.data(), 1, 12, f.data(), 12, 0.1f, 4, idx.data()), std::invalid_argument);
    }
  }
  CHECK_THROWS_WITH(NeighborIndex(view(with_value(1e8))), Contains("100000000"));
  CHECK_THROWS_WITH(NeighborIndex(view(with_value(std::nan("")))), Contains("NaN"));
  CHECK_THROWS_AS(NeighborIndex(view(with_value(kInf))), std::invalid_argument);
  // Queries too: a far query would square to inf and find nothing.
  Cloud c = gaussian(50, 32);
  NeighborIndex index(view(c));
  const double far[3] = {0.0, 1e155, 0.0};
  std::vector<std::size_t> ids(3);
  std::vector<double> d2(3);
  std::vector<std::pair<std::size_t, double>> hits;
  CHECK_THROWS_AS(index.knn(far, 3, ids.data(), d2.data()), std::invalid_argument);
  CHECK_THROWS_AS(index.radius(far, 1.0, hits), std::invalid_argument);
}

TEST_CASE("finite radii and limits beyond 1e7 m are refused, inf where allowed is kept", "[limits]") {
  Cloud c = gaussian(40, 33);
  std::vector<double> out(c.size());
  for (double v : {1e154, 1.3e154, 1e8, 1e308, 1e7 * (1 + 1e-15)}) {
    INFO("value " << v);
    CHECK_THROWS_WITH(constrained_centroid(view(c), {v, kInf, kInf}, out.data()), Contains("r_t"));
    CHECK_THROWS_WITH(constrained_centroid(view(c), {0.1, v, kInf}, out.data()), Contains("y_t"));
    CHECK_THROWS_WITH(constrained_centroid(view(c), {0.1, 0.1, v}, out.data()), Contains("z_t"));
    CHECK_THROWS_WITH(euclidean_clusters(view(c), v, 1), Contains("tolerance"));
    NeighborIndex index(view(c));
    std::vector<std::pair<std::size_t, double>> hits;
    CHECK_THROWS_AS(index.radius(c.data(), v, hits), std::invalid_argument);
    std::vector<float> f(c.begin(), c.end());
    std::vector<std::int64_t> idx(40 * 2);
    if (static_cast<float>(v) > kRadiusLimit)
      CHECK_THROWS_AS(ball_query(f.data(), 1, 40, f.data(), 40, static_cast<float>(v), 2, idx.data()),
                      std::invalid_argument);
  }
  CHECK_THROWS_WITH(constrained_centroid(view(c), {1e154, kInf, kInf}, out.data()), Contains("1e+154"));
  CHECK_THROWS_AS(euclidean_clusters(view(c), kInf, 1), std::invalid_argument);
  CHECK_NOTHROW(constrained_centroid(view(c), {kInf, kInf, kInf}, out.data()));
  CHECK_NOTHROW(constrained_centroid(view(c), {kRadiusLimit, kRadiusLimit, kRadiusLimit}, out.data()));
  NeighborIndex index(view(c));
  std::vector<std::pair<std::size_t, double>> hits;
  index.radius(c.data(), kInf, hits);
  CHECK(hits.size() == 40);
}

TEST_CASE("thread counts outside 0..kThreadLimit are refused", "[limits]") {
  Cloud c = gaussian(40, 34);
  std::vector<double> out(c.size());
  NeighborIndex index(view(c));
  std::vector<float> f(c.begin(), c.end());
  std::vector<std::int64_t> idx(40 * 2);
  for (int t : {-1, -1000, kThreadLimit + 1, std::numeric_limits<int>::max()}) {
    INFO("threads " << t);
    CHECK_THROWS_WITH(constrained_centroid(view(c), {0.1, 0.1, 0.1}, out.data(), nullptr, t), Contains("threads"));
    CHECK_THROWS_AS(statistical_outlier_removal(index, 5, 2.0, SorDefinition::Pcl, t), std::invalid_argument);
    CHECK_THROWS_AS(farthest_point_sample(f.data(), 1, 40, 2, nullptr, idx.data(), t), std::invalid_argument);
    CHECK_THROWS_AS(ball_query(f.data(), 1, 40, f.data(), 2, 0.1f, 2, idx.data(), t), std::invalid_argument);
  }
  CHECK_NOTHROW(constrained_centroid(view(c), {0.1, 0.1, 0.1}, out.data(), nullptr, 0));
  CHECK_NOTHROW(constrained_centroid(view(c), {0.1, 0.1, 0.1}, out.data(), nullptr, kThreadLimit));
}

TEST_CASE("at the edge of the range the squares neither overflow nor lose the answer", "[limits]") {
  const double L = kCoordinateLimit;
  // The eight corners of the cube [-L, L]^3: nearest others at exactly 2L, farthest at 2L sqrt(3).
  Cloud corners;
  for (int i = 0; i < 8; ++i) corners.insert(corners.end(), {i & 1 ? L : -L, i & 2 ? L : -L, i & 4 ? L : -L});
  NeighborIndex index(view(corners));
  SorResult sor = statistical_outlier_removal(index, 3, 1.0, SorDefinition::Pcl);
  for (double m : sor.mean_distance) CHECK(m == 2 * L);
  CHECK(sor.threshold == 2 * L);
  CHECK(sor.keep == std::vector<std::uint8_t>(8, 1));
  std::vector<double> out(corners.size());
  std::vector<std::uint32_t> counts(8);
  // r_t = L: no other corner is that close, every point keeps its place.
  constrained_centroid(view(corners), {L, kInf, kInf}, out.data(), counts.data());
  CHECK(out == corners);
  CHECK(counts == std::vector<std::uint32_t>(8, 1));
  // No limit: every corner averages all eight, the centre, exactly.
  constrained_centroid(view(corners), {kInf, kInf, kInf}, out.data(), counts.data());
  for (double v : out) CHECK(v == 0.0);
  CHECK(counts == std::vector<std::uint32_t>(8, 8));
  // A cloud near one corner of the range against brute force, with the largest finite radius.
  Cloud near_edge = gaussian(300, 35, 2e6, 2e6, 2e6);
  for (std::size_t i = 0; i < near_edge.size(); ++i)
    near_edge[i] = std::fmax(-L, std::fmin(L, near_edge[i] + (i % 3 == 1 ? -7e6 : 7e6)));
  for (const auto& reg : {CorrectionRegion{L, L, L}, CorrectionRegion{3e6, 1e6, 2e6}, CorrectionRegion{L, 0.0, kInf}}) {
    std::vector<double> got(near_edge.size());
    std::vector<std::uint32_t> got_counts(300), want_counts;
    constrained_centroid(view(near_edge), reg, got.data(), got_counts.data());
    std::vector<double> want = brute_correction(near_edge, reg.radius, reg.y_limit, reg.z_limit, &want_counts);
    CHECK(got_counts == want_counts);
    for (std::size_t i = 0; i < got.size(); ++i) CHECK(got[i] == Approx(want[i]).epsilon(1e-12).margin(1e-4));
  }
}

TEST_CASE("a radius far below a nanometre works at any coordinate in the range", "[limits]") {
  // 1 / r_t would overflow (or, times 1e7, leave double's range) if the tree were scaled by it.
  Cloud c = with_duplicates(gaussian(30, 36, 3e6, 3e6, 3e6), 2);
  std::vector<double> out(c.size());
  std::vector<std::uint32_t> counts(c.size() / 3);
  for (double r : {1e-305, 1e-310, std::numeric_limits<double>::denorm_min()}) {
    constrained_centroid(view(c), {r, r, r}, out.data(), counts.data());
    CHECK(out == c);
    CHECK(counts == std::vector<std::uint32_t>(c.size() / 3, 2));  // each point and its duplicate
  }
}

TEST_CASE("SOR and correction scale exactly with the cloud by powers of two", "[limits]") {
  const Cloud base = clusters_with_outliers(1500, 37);  // |v| < 2.2
  NeighborIndex base_index(view(base));
  const SorResult sor_ref = statistical_outlier_removal(base_index, 10, 1.0, SorDefinition::Pcl);
  const SorResult o3d_ref = statistical_outlier_removal(base_index, 8, 2.0, SorDefinition::Open3d);
  const CorrectionRegion region{0.1, 0.03, 0.05};
  std::vector<double> corr_ref(base.size());
  std::vector<std::uint32_t> counts_ref(base.size() / 3);
  constrained_centroid(view(base), region, corr_ref.data(), counts_ref.data());
  REQUIRE(std::count(sor_ref.keep.begin(), sor_ref.keep.end(), 0) > 0);  // the mask has something to change
  for (int e : {-40, -12, -1, 1, 5, 12, 21}) {  // 2.2 * 2^21 = 4.6e6: still inside the range
    INFO("scale 2^" << e);
    const double s = std::ldexp(1.0, e);
    Cloud scaled(base);
    for (double& v : scaled) v *= s;
    NeighborIndex index(view(scaled));
    const SorResult sor = statistical_outlier_removal(index, 10, 1.0, SorDefinition::Pcl);
    CHECK(sor.keep == sor_ref.keep);
    CHECK(sor.threshold == sor_ref.threshold * s);
    bool means_exact = true;
    for (std::size_t i = 0; i < sor.mean_distance.size(); ++i)
      means_exact = means_exact && sor.mean_distance[i] == sor_ref.mean_distance[i] * s;
    CHECK(means_exact);
    const SorResult o3d = statistical_outlier_removal(index, 8, 2.0, SorDefinition::Open3d);
    CHECK(o3d.keep == o3d_ref.keep);
    std::vector<double> corr(base.size());
    std::vector<std::uint32_t> counts(base.size() / 3);
    constrained_centroid(view(scaled), {region.radius * s, region.y_limit * s, region.z_limit * s}, corr.data(),
                         counts.data());
    CHECK(counts == counts_ref);
    bool corr_exact = true;
    for (std::size_t i = 0; i < corr.size(); ++i) corr_exact = corr_exact && corr[i] == corr_ref[i] * s;
    CHECK(corr_exact);
  }
}
