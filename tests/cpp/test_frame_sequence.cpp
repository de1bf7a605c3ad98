// Many frames at once: every frame's result is the single-frame one, errors name the frame.
#include <catch2/catch.hpp>

#include <memory>
#include <stdexcept>
#include <vector>

#include "clouds.hpp"
#include "sprintblur/frame_sequence.hpp"

using namespace sprintblur;
using namespace testing_clouds;
using Catch::Matchers::Contains;

namespace {
CloudView view(const Cloud& c) { return CloudView{c.data(), c.size() / 3}; }
}  // namespace

TEST_CASE("frame sequence: SOR and correction equal the single-frame calls", "[frame_sequence]") {
  const std::vector<Cloud> clouds = {gaussian(500, 40), clusters_with_outliers(900, 41), gaussian(30, 42)};
  std::vector<CloudView> views;
  for (const Cloud& c : clouds) views.push_back(view(c));
  std::vector<std::unique_ptr<bool[]>> keep(clouds.size());
  std::vector<std::vector<double>> mean(clouds.size()), out(clouds.size());
  std::vector<std::vector<std::uint32_t>> counts(clouds.size());
  std::vector<double> thr(clouds.size());
  std::vector<SorOutput> sor_out;
  std::vector<CorrectionOutput> cor_out;
  std::vector<CorrectionRegion> regions;
  for (std::size_t f = 0; f < clouds.size(); ++f) {
    const std::size_t n = views[f].size;
    keep[f].reset(new bool[n]());
    mean[f].assign(n, 0.0);
    out[f].assign(3 * n, 0.0);
    counts[f].assign(n, 0);
    sor_out.push_back({keep[f].get(), mean[f].data(), &thr[f]});
    cor_out.push_back({out[f].data(), counts[f].data()});
    regions.push_back({0.1 * static_cast<double>(f + 1), 0.05, 0.05});
  }
  statistical_outlier_removal_frames(views, 10, 2.0, SorDefinition::Pcl, sor_out, 3);
  constrained_centroid_frames(views, regions, cor_out, 3);
  for (std::size_t f = 0; f < clouds.size(); ++f) {
    const SorResult one = statistical_outlier_removal(views[f], 10, 2.0, SorDefinition::Pcl);
    CHECK(one.mean_distance == mean[f]);
    CHECK(one.threshold == thr[f]);
    for (std::size_t i = 0; i < views[f].size; ++i) CHECK(bool(one.keep[i]) == keep[f][i]);
    std::vector<double> o(3 * views[f].size);
    std::vector<std::uint32_t> c(views[f].size);
    constrained_centroid(views[f], regions[f], o.data(), c.data());
    CHECK(o == out[f]);
    CHECK(c == counts[f]);
  }
}

TEST_CASE("frame sequence: errors name the frame", "[frame_sequence]") {
  const Cloud a = gaussian(40, 43), small = gaussian(5, 44);
  std::vector<double> mean(40), thr(2);
  std::unique_ptr<bool[]> keep(new bool[40]());
  std::vector<SorOutput> outs = {{keep.get(), mean.data(), &thr[0]}, {keep.get(), mean.data(), &thr[1]}};
  CHECK_THROWS_WITH(statistical_outlier_removal_frames({view(a), view(small)}, 10, 2.0, SorDefinition::Pcl, outs, 1),
                    Contains("frame 1: k = 10"));
  std::vector<double> out(3 * 40);
  std::vector<std::uint32_t> counts(40);
  std::vector<CorrectionOutput> cor = {{out.data(), counts.data()}, {out.data(), counts.data()}};
  CHECK_THROWS_WITH(constrained_centroid_frames({view(a), view(a)}, {{0.1, 0.1, 0.1}, {-1.0, 0.1, 0.1}}, cor, 1),
                    Contains("frame 1: r_t"));
  CHECK_THROWS_AS(constrained_centroid_frames({view(a)}, {}, cor, 1), std::invalid_argument);
}
