// sprintblur_bench: medians of repeated runs on runner-like clouds of 1k..100k points, in
// thread CPU time (the machine may be shared), the candidates interleaved round by round.
// Times SOR (the uniform grid, the kd-tree it replaced, PCL's on the same float cloud, brute force
// up to 2,000 points), the
// proposed and previous corrections (grid and kd-tree), SOR + proposed as the chain runs them
// (also with the scalar kernels where the CPU has vector ones), and Euclidean clustering (grid
// and kd-tree); prints ratios against those baselines.
//   usage: sprintblur_bench [--repeats N] [--sizes 1000,2000,...] [--r 0.4 --yt 0.05 --zt 0.05]
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <chrono>
#include <ctime>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include <pcl/filters/statistical_outlier_removal.h>
#include <pcl/point_types.h>

#include "runner_cloud.hpp"
#include "sprintblur/clustering.hpp"
#include "sprintblur/correction.hpp"
#include "sprintblur/cpu_features.hpp"
#include "sprintblur/neighbor_index.hpp"
#include "sprintblur/outlier_removal.hpp"

using namespace sprintblur;

static double cpu_ms() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return 1e3 * static_cast<double>(ts.tv_sec) + 1e-6 * static_cast<double>(ts.tv_nsec);
}

// SOR's PCL-definition mask by brute force: every distance, the k smallest summed nearest first.
static std::vector<std::uint8_t> brute_sor_mask(const std::vector<double>& c, int k, double ratio) {
  const std::size_t n = c.size() / 3;
  std::vector<double> mean(n), d(n);
  for (std::size_t i = 0; i < n; ++i) {
    for (std::size_t j = 0; j < n; ++j) {
      const double dx = c[3 * j] - c[3 * i], dy = c[3 * j + 1] - c[3 * i + 1], dz = c[3 * j + 2] - c[3 * i + 2];
      d[j] = dx * dx + dy * dy + dz * dz;
    }
    std::nth_element(d.begin(), d.begin() + k, d.end());
    std::sort(d.begin(), d.begin() + k + 1);
    double sum = 0.0;
    for (int j = 1; j <= k; ++j) sum += std::sqrt(d[static_cast<std::size_t>(j)]);
    mean[i] = sum / k;
  }
  double sum = 0.0, sq = 0.0;
  for (double m : mean) {
    sum += m;
    sq += m * m;
  }
  const double mu = sum / static_cast<double>(n);
  const double var = std::max(0.0, (sq - sum * sum / static_cast<double>(n)) / (static_cast<double>(n) - 1.0));
  const double thr = mu + ratio * std::sqrt(var);
  std::vector<std::uint8_t> keep(n);
  for (std::size_t i = 0; i < n; ++i) keep[i] = mean[i] <= thr ? 1 : 0;
  return keep;
}

static double median(std::vector<double> t) {
  std::nth_element(t.begin(), t.begin() + t.size() / 2, t.end());
  return t[t.size() / 2];
}

// Runs the candidates in turn, round after round, so that a busy machine slows them alike
// and their ratios stay meaningful. Returns each one's median in ms of CPU time.
static std::vector<double> median_ms(int repeats, const std::vector<std::function<void()>>& fns) {
  std::vector<std::vector<double>> times(fns.size());
  for (auto& fn : fns) fn();  // warm-up
  for (int i = 0; i < repeats; ++i)
    for (std::size_t f = 0; f < fns.size(); ++f) {
      const double a = cpu_ms();
      fns[f]();
      times[f].push_back(cpu_ms() - a);
    }
  std::vector<double> out;
  for (auto& t : times) out.push_back(median(t));
  return out;
}

int main(int argc, char** argv) {
  int repeats = 21;
  std::vector<std::size_t> sizes = {1000, 2000, 10000, 100000};
  double r = 0.4, yt = 0.05, zt = 0.05;
  for (int i = 1; i < argc; ++i) {
    std::string a = argv[i];
    auto next = [&]() -> const char* {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "%s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--repeats") repeats = std::max(1, std::atoi(next()));
    else if (a == "--r") r = std::atof(next());
    else if (a == "--yt") yt = std::atof(next());
    else if (a == "--zt") zt = std::atof(next());
    else if (a == "--sizes") {
      sizes.clear();
      std::string s = next();
      for (std::size_t p = 0; p < s.size();) {
        std::size_t q = s.find(',', p);
        sizes.push_back(std::stoul(s.substr(p, q - p)));
        p = q == std::string::npos ? s.size() : q + 1;
      }
    } else {
      std::fprintf(stderr, "usage: %s [--repeats N] [--sizes a,b,...] [--r R --yt Y --zt Z]\n", argv[0]);
      return 2;
    }
  }
  std::printf("single thread, median of %d interleaved runs (CPU time), r_t = %.3f m, y_t = %.3f m, z_t = %.3f m\n",
              repeats, r, yt, zt);
  const Kernels kernels = active_kernels();
  std::printf("SOR and correction kernels: %s\n", kernels == Kernels::Avx512 ? "AVX-512F"
                                                   : kernels == Kernels::Avx2 ? "AVX2"
                                                                              : "scalar/SSE2");
  std::printf("%8s | %8s %8s %8s %6s %6s | %8s %8s %6s | %8s %8s %6s | %8s %8s %6s | %8s %8s %6s\n", "points",
              "sor", "sor_kd", "pcl_sor", "kd/us", "pcl/us", "proposed", "prop_kd", "kd/us", "previous", "prev_kd",
              "kd/us", "sor+prop", "chain_kd", "kd/us", "cluster", "clus_kd", "kd/us");
  double per_point_2k = 0, per_point_100k = 0;
  std::vector<std::string> brute_lines, scalar_lines;
  for (std::size_t n : sizes) {
    std::vector<double> cloud = bench::runner_cloud(n, 42);
    for (double& v : cloud) v = static_cast<double>(static_cast<float>(v));  // what PCL sees
    CloudView view{cloud.data(), n};
    pcl::PointCloud<pcl::PointXYZ>::Ptr pc(new pcl::PointCloud<pcl::PointXYZ>);
    pc->resize(n);
    for (std::size_t i = 0; i < n; ++i) (*pc)[i] = pcl::PointXYZ(cloud[3 * i], cloud[3 * i + 1], cloud[3 * i + 2]);
    std::vector<double> out(cloud.size());
    const int reps = n >= 100000 ? std::max(3, repeats / 4) : repeats;
    const double inf = std::numeric_limits<double>::infinity();
    // The chain's per-frame work: SOR, then the correction on the inliers.
    auto chain = [&](bool grid) {
      if (grid) {  // ours: the combined entry point
        sor_then_correct(view, 10, 2.0, SorDefinition::Pcl, {r, yt, zt}, 1);
        return;
      }
      SorResult s = statistical_outlier_removal(NeighborIndex(view), 10, 2.0, SorDefinition::Pcl, 1);
      std::vector<double> kept;
      kept.reserve(cloud.size());
      for (std::size_t i = 0; i < n; ++i)
        if (s.keep[i]) kept.insert(kept.end(), cloud.begin() + 3 * i, cloud.begin() + 3 * i + 3);
      const CloudView inliers{kept.data(), kept.size() / 3};
      constrained_centroid_kdtree(inliers, {r, yt, zt}, out.data(), nullptr, 1);
    };
    const std::vector<double> t = median_ms(reps, {
        [&] { statistical_outlier_removal(view, 10, 2.0, SorDefinition::Pcl, 1); },
        [&] { statistical_outlier_removal(NeighborIndex(view), 10, 2.0, SorDefinition::Pcl, 1); },
        [&] {
          pcl::StatisticalOutlierRemoval<pcl::PointXYZ> f;
          f.setInputCloud(pc);
          f.setMeanK(10);
          f.setStddevMulThresh(2.0);
          pcl::Indices kept;
          f.filter(kept);
        },
        [&] { constrained_centroid(view, {r, yt, zt}, out.data(), nullptr, 1); },
        [&] { constrained_centroid_kdtree(view, {r, yt, zt}, out.data(), nullptr, 1); },
        [&] { constrained_centroid(view, {r, inf, inf}, out.data(), nullptr, 1); },
        [&] { constrained_centroid_kdtree(view, {r, inf, inf}, out.data(), nullptr, 1); },
        [&] { chain(true); },
        [&] { chain(false); },
        [&] { euclidean_clusters(view, 0.25, 3); },
        [&] { euclidean_clusters_kdtree(view, 0.25, 3); },
        [&] {  // the chain again with the scalar kernels, for their ratio in the same run
          const Kernels cap = limit_kernels(Kernels::Scalar);
          sor_then_correct(view, 10, 2.0, SorDefinition::Pcl, {r, yt, zt}, 1);
          limit_kernels(cap);
        }});
    if (kernels != Kernels::Scalar)
      scalar_lines.push_back("  " + std::to_string(n) + " points: sor+prop " + std::to_string(t[7]) +
                             " ms, with the scalar kernels " + std::to_string(t[11]) + " ms, scalar/us " +
                             std::to_string(t[11] / t[7]));
    if (n <= 2000) {
      // Brute force on its own (it is far slower), interleaved with ours.
      const SorResult ours = statistical_outlier_removal(view, 10, 2.0, SorDefinition::Pcl, 1);
      const bool same = ours.keep == brute_sor_mask(cloud, 10, 2.0);
      const std::vector<double> b = median_ms(std::max(3, reps / 4), {
          [&] { statistical_outlier_removal(view, 10, 2.0, SorDefinition::Pcl, 1); },
          [&] { brute_sor_mask(cloud, 10, 2.0); }});
      brute_lines.push_back("  " + std::to_string(n) + " points: sor " + std::to_string(b[0]) + " ms, brute force " +
                            std::to_string(b[1]) + " ms, brute/us " + std::to_string(b[1] / b[0]) +
                            (same ? ", masks equal" : ", MASKS DIFFER"));
    }
    const double us_per_point = 1e3 * t[7] / static_cast<double>(n);
    if (n == 2000) per_point_2k = us_per_point;
    if (n == 100000) per_point_100k = us_per_point;
    std::printf("%8zu | %8.3f %8.3f %8.3f %6.2f %6.2f | %8.3f %8.3f %6.2f | %8.3f %8.3f %6.2f | %8.3f %8.3f %6.2f | %8.3f %8.3f %6.2f\n",
                n, t[0], t[1], t[2], t[1] / t[0], t[2] / t[0], t[3], t[4], t[4] / t[3], t[5], t[6], t[6] / t[5], t[7],
                t[8], t[8] / t[7], t[9], t[10], t[10] / t[9]);
  }
  std::printf("times in ms; kd/us = the kd-tree path's time / ours (the grid), pcl/us = "
              "pcl::StatisticalOutlierRemoval's / ours; chain = SOR (k 10, ratio 2) + proposed on the inliers; "
              "cluster = Euclidean clusters at 0.25 m\n");
  if (!scalar_lines.empty()) std::printf("SOR + proposed, these kernels against the scalar ones:\n");
  for (const std::string& line : scalar_lines) std::printf("%s\n", line.c_str());
  if (!brute_lines.empty()) std::printf("SOR (k 10, ratio 2) against brute force:\n");
  for (const std::string& line : brute_lines) std::printf("%s\n", line.c_str());
  if (per_point_2k > 0 && per_point_100k > 0)
    std::printf("per-point cost of SOR+proposed, 100k vs 2k points: %.2fx\n", per_point_100k / per_point_2k);
  return 0;
}
