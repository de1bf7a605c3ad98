#include "sprintblur/outlier_removal.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

#include "sprintblur/limits.hpp"
#include "sprintblur/parallel.hpp"

namespace sprintblur {

namespace {

// Mean distance from every point to its nearest neighbours; `skip_self` drops the first hit.
void mean_knn_distances(const NeighborIndex& index, std::size_t neighbours, bool skip_self,
                        std::size_t divisor, int threads, std::vector<double>& out) {
  const CloudView& cloud = index.cloud();
  out.assign(cloud.size, 0.0);
  const std::vector<std::size_t>& order = index.leaf_order();
  parallel_for(cloud.size, threads, 4096, [&](std::size_t begin, std::size_t end) {
    std::vector<std::size_t> idx(neighbours);
    std::vector<double> d2(neighbours);
    for (std::size_t pos = begin; pos < end; ++pos) {
      const std::size_t i = order[pos];
      const std::size_t found = index.knn(cloud.point(i), neighbours, idx.data(), d2.data());
      double sum = 0.0;
      for (std::size_t j = skip_self ? 1 : 0; j < found; ++j) sum += std::sqrt(d2[j]);
      out[i] = sum / static_cast<double>(divisor);
    }
  });
}

}  // namespace

SorResult statistical_outlier_removal(const NeighborIndex& index, int k, double std_ratio,
                                      SorDefinition definition, int threads) {
  const std::size_t n = index.size();
  SorResult result;
  if (!std::isfinite(std_ratio))
    throw std::invalid_argument("std_ratio must be finite, got " + std::to_string(std_ratio));
  if (k < 1) throw std::invalid_argument("k must be at least 1, got " + std::to_string(k));
  check_threads(threads);
  if (n == 0) return result;
  const std::size_t kk = static_cast<std::size_t>(k);

  if (definition == SorDefinition::Pcl) {
    if (kk + 1 > n)
      throw std::invalid_argument("k = " + std::to_string(k) + " needs at least " +
                                  std::to_string(k + 1) + " points (k neighbours besides the point), the cloud has " +
                                  std::to_string(n));
    mean_knn_distances(index, kk + 1, true, kk, threads, result.mean_distance);
    double sum = 0.0, sq_sum = 0.0;
    for (double m : result.mean_distance) {
      sum += m;
      sq_sum += m * m;
    }
    const double count = static_cast<double>(n);
    const double mean = sum / count;
    const double variance = std::max(0.0, (sq_sum - sum * sum / count) / (count - 1.0));
    result.threshold = mean + std_ratio * std::sqrt(variance);
    result.keep.resize(n);
    for (std::size_t i = 0; i < n; ++i)
      result.keep[i] = result.mean_distance[i] <= result.threshold ? 1 : 0;
    return result;
  }

  if (kk > n || n < 2)
    throw std::invalid_argument("k = " + std::to_string(k) + " (the point itself included) needs at least " +
                                std::to_string(std::max<std::size_t>(kk, 2)) + " points, the cloud has " +
                                std::to_string(n));
  mean_knn_distances(index, kk, false, kk, threads, result.mean_distance);
  // As Open3D: points whose mean is 0 (exact duplicates, or k = 1) count in the divisor but
  // not in the sums, and are never kept.
  double sum = 0.0;
  for (double m : result.mean_distance)
    if (m > 0.0) sum += m;
  const double count = static_cast<double>(n);
  const double mean = sum / count;
  double sq_sum = 0.0;
  for (double m : result.mean_distance)
    if (m > 0.0) sq_sum += (m - mean) * (m - mean);
  result.threshold = mean + std_ratio * std::sqrt(sq_sum / (count - 1.0));
  result.keep.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    const double m = result.mean_distance[i];
    result.keep[i] = (m > 0.0 && m < result.threshold) ? 1 : 0;
  }
  return result;
}

}  // namespace sprintblur
