// Farthest-point sampling, ball query and row gathering against brute force.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cstdint>
#include <limits>
#include <random>
#include <stdexcept>
#include <vector>

#include "sprintblur/grouping.hpp"

using namespace sprintblur;

namespace {

std::vector<float> random_batch(std::size_t b, std::size_t n, unsigned seed) {
  std::mt19937 gen(seed);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  std::vector<float> v(b * n * 3);
  for (auto& x : v) x = u(gen);
  return v;
}

float d2(const float* a, const float* b) {
  const float dx = a[0] - b[0], dy = a[1] - b[1], dz = a[2] - b[2];
  return dx * dx + dy * dy + dz * dz;
}

// The obvious O(n m) version: keep min distance to the picked set, take the first maximum.
std::vector<std::int64_t> fps_brute(const float* pts, std::size_t n, std::size_t m, std::size_t start) {
  std::vector<float> best(n, std::numeric_limits<float>::infinity());
  std::vector<std::int64_t> out;
  std::size_t cur = start;
  for (std::size_t j = 0; j < m; ++j) {
    out.push_back(static_cast<std::int64_t>(cur));
    for (std::size_t i = 0; i < n; ++i) best[i] = std::min(best[i], d2(pts + 3 * i, pts + 3 * cur));
    cur = static_cast<std::size_t>(std::max_element(best.begin(), best.end()) - best.begin());
  }
  return out;
}

}  // namespace

TEST_CASE("farthest-point sampling equals the brute-force definition", "[grouping]") {
  const std::size_t b = 5, n = 300, m = 64;
  auto pts = random_batch(b, n, 7);
  std::vector<std::int64_t> start = {0, 17, 299, 5, 123};
  std::vector<std::int64_t> out(b * m);
  farthest_point_sample(pts.data(), b, n, m, start.data(), out.data(), 3);
  for (std::size_t k = 0; k < b; ++k) {
    auto ref = fps_brute(pts.data() + k * n * 3, n, m, static_cast<std::size_t>(start[k]));
    REQUIRE(std::equal(ref.begin(), ref.end(), out.begin() + k * m));
  }
}

TEST_CASE("farthest-point sampling picks distinct points and the far corners first", "[grouping]") {
  // Four corners of a square and its centre: from corner 0 the opposite corner 2 is farthest;
  // then corners 1 and 3 tie and the lower index wins; the centre comes last.
  std::vector<float> pts = {1, 1, 0, -1, 1, 0, -1, -1, 0, 1, -1, 0, 0, 0, 0};
  std::vector<std::int64_t> start = {0}, out(5);
  farthest_point_sample(pts.data(), 1, 5, 5, start.data(), out.data());
  CHECK(out == std::vector<std::int64_t>{0, 2, 1, 3, 4});
  std::vector<std::int64_t> all(5);
  farthest_point_sample(pts.data(), 1, 5, 5, nullptr, all.data());
  std::sort(all.begin(), all.end());
  CHECK(std::adjacent_find(all.begin(), all.end()) == all.end());
}

TEST_CASE("farthest-point sampling rejects bad sizes and starts", "[grouping]") {
  auto pts = random_batch(1, 10, 1);
  std::vector<std::int64_t> out(11);
  CHECK_THROWS_AS(farthest_point_sample(pts.data(), 1, 10, 11, nullptr, out.data()), std::invalid_argument);
  CHECK_THROWS_AS(farthest_point_sample(pts.data(), 1, 0, 0, nullptr, out.data()), std::invalid_argument);
  std::vector<std::int64_t> bad = {10};
  CHECK_THROWS_AS(farthest_point_sample(pts.data(), 1, 10, 3, bad.data(), out.data()), std::invalid_argument);
}

TEST_CASE("ball query returns the first k in-radius indices, padded with the first", "[grouping]") {
  const std::size_t b = 3, n = 400, m = 50, k = 16;
  const float r = 0.35f;
  auto pts = random_batch(b, n, 11);
  auto cen = random_batch(b, m, 12);
  std::vector<std::int64_t> out(b * m * k);
  ball_query(pts.data(), b, n, cen.data(), m, r, k, out.data(), 2);
  std::size_t short_groups = 0;
  for (std::size_t bb = 0; bb < b; ++bb)
    for (std::size_t j = 0; j < m; ++j) {
      const float* c = cen.data() + (bb * m + j) * 3;
      std::vector<std::int64_t> ref;
      for (std::size_t i = 0; i < n && ref.size() < k; ++i)
        if (d2(pts.data() + (bb * n + i) * 3, c) <= r * r) ref.push_back(static_cast<std::int64_t>(i));
      if (ref.empty()) {
        std::size_t best = 0;
        for (std::size_t i = 1; i < n; ++i)
          if (d2(pts.data() + (bb * n + i) * 3, c) < d2(pts.data() + (bb * n + best) * 3, c)) best = i;
        ref.push_back(static_cast<std::int64_t>(best));
      }
      if (ref.size() < k) ++short_groups;
      while (ref.size() < k) ref.push_back(ref[0]);
      REQUIRE(std::equal(ref.begin(), ref.end(), out.begin() + (bb * m + j) * k));
    }
  CHECK(short_groups > 0);  // the padding path was exercised
}

TEST_CASE("ball query of an empty ball falls back to the nearest point", "[grouping]") {
  std::vector<float> pts = {0, 0, 0, 5, 0, 0};
  std::vector<float> cen = {4, 0, 0};
  std::vector<std::int64_t> out(3);
  ball_query(pts.data(), 1, 2, cen.data(), 1, 0.5f, 3, out.data());
  CHECK(out == std::vector<std::int64_t>{1, 1, 1});
  CHECK_THROWS_AS(ball_query(pts.data(), 1, 2, cen.data(), 1, -1.0f, 3, out.data()), std::invalid_argument);
  CHECK_THROWS_AS(ball_query(pts.data(), 1, 2, cen.data(), 1, 0.5f, 0, out.data()), std::invalid_argument);
}

TEST_CASE("gather_rows copies the indexed rows and checks the indices", "[grouping]") {
  std::vector<float> src = {0, 1, 10, 11, 20, 21, 100, 101, 110, 111, 120, 121};  // (2, 3, 2)
  std::vector<std::int64_t> idx = {2, 0, 1, 1};                                    // (2, 2)
  std::vector<float> out(8);
  gather_rows(src.data(), 2, 3, 2, idx.data(), 2, out.data(), 2);
  CHECK(out == std::vector<float>{20, 21, 0, 1, 110, 111, 110, 111});
  std::vector<std::int64_t> bad = {0, 3, 0, 0};
  CHECK_THROWS_AS(gather_rows(src.data(), 2, 3, 2, bad.data(), 2, out.data()), std::out_of_range);
}
