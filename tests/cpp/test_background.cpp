// The background model against a direct count of windows per voxel.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <map>
#include <random>
#include <set>
#include <stdexcept>
#include <tuple>
#include <vector>

#include "sprintblur/background.hpp"

using namespace sprintblur;

namespace {

using Key = std::tuple<long long, long long, long long>;

Key key_of(const double* p, double size) {
  return {static_cast<long long>(std::floor(p[0] / size)), static_cast<long long>(std::floor(p[1] / size)),
          static_cast<long long>(std::floor(p[2] / size))};
}

// Windows are runs of equal floor((t - t0) / window); a voxel counts once a run.
std::map<Key, unsigned> direct_counts(const std::vector<double>& pts, const std::vector<double>& t, double size,
                                      double window, double t0, unsigned& runs) {
  std::map<Key, std::set<unsigned>> seen;
  runs = 0;
  double last = 0;
  for (std::size_t i = 0; i < t.size(); ++i) {
    const double w = std::floor((t[i] - t0) / window);
    if (i == 0 || w != last) ++runs;
    last = w;
    seen[key_of(&pts[3 * i], size)].insert(runs);
  }
  std::map<Key, unsigned> counts;
  for (auto& [k, s] : seen) counts[k] = static_cast<unsigned>(s.size());
  return counts;
}

}  // namespace

TEST_CASE("window counts per voxel match a direct count, added whole or in pieces", "[background]") {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-20.0, 20.0);
  const std::size_t n = 20000;
  std::vector<double> pts(3 * n), t(n);
  for (std::size_t i = 0; i < n; ++i) {
    for (int a = 0; a < 3; ++a) pts[3 * i + a] = i % 3 ? u(rng) * 0.05 : u(rng);  // a dense core and a spread
    t[i] = 0.001 * static_cast<double>(i / 4);
  }
  // A stretch where time goes back: its windows are new runs, not the earlier ones.
  for (std::size_t i = 12000; i < 12500; ++i) t[i] = 1.0;
  const double size = 0.15, window = 0.5, t0 = t[0];
  unsigned runs = 0;
  const auto expect = direct_counts(pts, t, size, window, t0, runs);
  VoxelOccupancy whole(size, window, t0), pieces(size, window, t0);
  whole.add(CloudView{pts.data(), n}, t.data());
  for (std::size_t a = 0; a < n; a += 777) {
    const std::size_t m = std::min<std::size_t>(777, n - a);
    pieces.add(CloudView{pts.data() + 3 * a, m}, t.data() + a);
  }
  CHECK(whole.windows() == runs);
  CHECK(pieces.windows() == runs);
  CHECK(whole.voxels() == expect.size());
  std::vector<std::uint32_t> c1(n), c2(n);
  whole.window_counts(CloudView{pts.data(), n}, c1.data());
  pieces.window_counts(CloudView{pts.data(), n}, c2.data());
  CHECK(c1 == c2);
  std::vector<std::uint8_t> mask(n), by_id(n);
  whole.static_mask(CloudView{pts.data(), n}, 0.5, mask.data());
  // The ids handed out while adding give the same mask without looking the voxels up again.
  VoxelOccupancy with_ids(size, window, t0);
  std::vector<std::uint32_t> ids(n);
  with_ids.add(CloudView{pts.data(), n}, t.data(), ids.data());
  with_ids.static_of_ids(ids.data(), n, 0.5, by_id.data());
  CHECK(by_id == mask);
  CHECK(*std::max_element(ids.begin(), ids.end()) + 1 == with_ids.voxels());
  const std::uint32_t stray = static_cast<std::uint32_t>(with_ids.voxels());
  CHECK_THROWS_AS(with_ids.static_of_ids(&stray, 1, 0.5, by_id.data()), std::invalid_argument);
  for (std::size_t i = 0; i < n; ++i) {
    const unsigned want = expect.at(key_of(&pts[3 * i], size));
    REQUIRE(c1[i] == want);
    REQUIRE(mask[i] == (static_cast<double>(want) >= 0.5 * runs ? 1 : 0));
  }
  // A point in a voxel never added counts 0 windows.
  const double far[3] = {1000.0, 1000.0, 1000.0};
  std::uint32_t none = 7;
  whole.window_counts(CloudView{far, 1}, &none);
  CHECK(none == 0);
}

TEST_CASE("the background model refuses bad arguments and input", "[background]") {
  CHECK_THROWS_AS(VoxelOccupancy(0.0, 0.5, 0.0), std::invalid_argument);
  CHECK_THROWS_AS(VoxelOccupancy(0.15, std::nan(""), 0.0), std::invalid_argument);
  CHECK_THROWS_AS(VoxelOccupancy(0.15, 0.5, INFINITY), std::invalid_argument);
  VoxelOccupancy occ(0.15, 0.5, 0.0);
  const double bad[3] = {0.0, std::nan(""), 0.0}, t[1] = {0.0}, tbad[1] = {INFINITY};
  const double ok[3] = {1.0, 2.0, 3.0};
  CHECK_THROWS_AS(occ.add(CloudView{bad, 1}, t), std::invalid_argument);
  CHECK_THROWS_AS(occ.add(CloudView{ok, 1}, tbad), std::invalid_argument);
  // Cells past 2^62 cannot be numbered: refused, not wrapped.
  VoxelOccupancy tiny(1e-300, 0.5, 0.0);
  CHECK_THROWS_AS(tiny.add(CloudView{ok, 1}, t), std::invalid_argument);
  CHECK(occ.windows() == 0);
  CHECK(tiny.windows() == 0);
  CHECK(tiny.voxels() == 0);
}

TEST_CASE("a voxel next to a static one along the neighbour axis counts as static", "[background]") {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-2.0, 2.0);
  const double size = 0.2;
  std::vector<double> pts(3 * 300), t(300, 0.25);
  for (double& v : pts) v = u(rng);
  VoxelOccupancy occ(size, 1.0, 0.0);
  occ.add(CloudView{pts.data(), 300}, t.data());
  std::set<Key> cells;
  for (std::size_t i = 0; i < 300; ++i) cells.insert(key_of(&pts[3 * i], size));
  std::vector<double> query(3 * 5000);
  for (double& v : query) v = 1.3 * u(rng);
  for (int axis = -1; axis <= 2; ++axis) {
    std::vector<std::uint8_t> got(5000);
    occ.static_mask(CloudView{query.data(), 5000}, 1.0, got.data(), axis);
    std::size_t hits = 0;
    for (std::size_t i = 0; i < 5000; ++i) {
      const Key k = key_of(&query[3 * i], size);
      bool want = cells.count(k) > 0;
      for (int d = -1; axis >= 0 && d <= 1; d += 2) {
        Key n = k;
        if (axis == 0) std::get<0>(n) += d;
        if (axis == 1) std::get<1>(n) += d;
        if (axis == 2) std::get<2>(n) += d;
        want = want || cells.count(n) > 0;
      }
      REQUIRE(got[i] == (want ? 1 : 0));
      hits += got[i];
    }
    CHECK(hits > 0);
    CHECK(hits < 5000);
  }
  std::vector<std::uint8_t> out(1);
  CHECK_THROWS_AS(occ.static_mask(CloudView{query.data(), 1}, 1.0, out.data(), 3), std::invalid_argument);
}
