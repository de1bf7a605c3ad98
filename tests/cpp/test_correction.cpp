// The constrained-centroid correction against brute force.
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
#include "sprintblur/correction.hpp"
#include "sprintblur/cpu_features.hpp"

using namespace sprintblur;
using namespace testing_clouds;
using namespace testing_kernels;

namespace {
CloudView view(const Cloud& c) { return CloudView{c.data(), c.size() / 3}; }
const double kInf = std::numeric_limits<double>::infinity();
}  // namespace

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

TEST_CASE("correction of an empty cloud writes nothing", "[correction]") {
  Cloud c;
  constrained_centroid(view(c), {0.5, 0.1, 0.1}, nullptr);
}

TEST_CASE("threaded and single-threaded corrections agree", "[parallel][correction]") {
  Cloud c = gaussian(20000, 15);
  std::vector<double> a(c.size()), b(c.size());
  constrained_centroid(view(c), {0.1, 0.03, 0.03}, a.data(), nullptr, 1);
  constrained_centroid(view(c), {0.1, 0.03, 0.03}, b.data(), nullptr, 4);
  CHECK(a == b);
}

namespace {
// A lattice whose zeros are signed both ways, and a pair in neighbouring cells that fails its tests.
Cloud signed_zero_lattice() {
  Cloud c = grid(7, 5, 9, 0.04);
  for (std::size_t i = 0; i < c.size(); ++i) {
    c[i] += (i % 3 == 0 ? 5.0 : i % 3 == 1 ? -0.08 : -0.16);
    if (std::fabs(c[i]) < 1e-12) c[i] = (i / 3) % 2 ? -0.0 : 0.0;
  }
  c.insert(c.end(), {-0.5, 0.0, 0.0, -0.0, -0.0, -0.0});
  return c;
}
}  // namespace

TEST_CASE("the correction gives the scalar kernels' results bit for bit with every kernel set",
          "[correction][simd]") {
  // 6,000 points run on several threads (the slabs in parallel, no lanes stored past a run); on
  // the 0.25 m lattice the distances and limits tie exactly.
  const Cloud clouds[] = {gaussian(700, 51), with_duplicates(gaussian(200, 52), 3), grid(8, 6, 10, 0.05),
                          with_duplicates(grid(6, 5, 7, 0.25), 2), signed_zero_lattice(),
                          clusters_with_outliers(6000, 53)};
  const double regions[][3] = {{0.4, 0.05, 0.05}, {0.1, 0.05, 0.05}, {0.2, kInf, kInf}, {0.15, 0.02, 0.08},
                               {0.5, 0.25, 0.25}};
  for (const Cloud& c : clouds) {
    const std::size_t n = c.size() / 3;
    for (const auto& reg : regions) {
      const CorrectionRegion region{reg[0], reg[1], reg[2]};
      std::vector<double> want(c.size());
      std::vector<std::uint32_t> want_counts(n);
      {
        KernelCap cap(Kernels::Scalar);
        constrained_centroid(view(c), region, want.data(), want_counts.data(), 1);
      }
      for (Kernels set : kernel_sets()) {
        for (int threads : {1, 3}) {
          INFO("n " << n << " r " << reg[0] << " set " << static_cast<int>(set) << " threads " << threads);
          KernelCap cap(set);
          std::vector<double> got(c.size());
          std::vector<std::uint32_t> counts(n);
          constrained_centroid(view(c), region, got.data(), counts.data(), threads);
          CHECK(same_bits(got, want));
          CHECK(counts == want_counts);
        }
      }
    }
  }
}

TEST_CASE("sor_then_correct gives the same bits with every kernel set", "[correction][sor][simd]") {
  const Cloud clouds[] = {clusters_with_outliers(2000, 54), signed_zero_lattice()};
  for (const Cloud& c : clouds) {
    SorCorrection want;
    {
      KernelCap cap(Kernels::Scalar);
      want = sor_then_correct(view(c), 10, 2.0, SorDefinition::Pcl, {0.4, 0.05, 0.05});
    }
    for (Kernels set : kernel_sets()) {
      INFO("n " << c.size() / 3 << " set " << static_cast<int>(set));
      KernelCap cap(set);
      const SorCorrection got = sor_then_correct(view(c), 10, 2.0, SorDefinition::Pcl, {0.4, 0.05, 0.05});
      CHECK(same_bits(got.sor.mean_distance, want.sor.mean_distance));
      CHECK(got.sor.keep == want.sor.keep);
      CHECK(same_bits(got.corrected, want.corrected));
      CHECK(got.counts == want.counts);
    }
  }
}
