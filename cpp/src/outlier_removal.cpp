#include "sprintblur/outlier_removal.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "sprintblur/limits.hpp"
#include "sprintblur/parallel.hpp"
#include "sprintblur/sor_grid_knn.hpp"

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

void check_sor_args(int k, double std_ratio, int threads) {
  if (!std::isfinite(std_ratio))
    throw std::invalid_argument("std_ratio must be finite, got " + std::to_string(std_ratio));
  if (k < 1) throw std::invalid_argument("k must be at least 1, got " + std::to_string(k));
  check_threads(threads);
}

void check_sor_size(std::size_t n, std::size_t kk, SorDefinition definition) {
  if (definition == SorDefinition::Pcl) {
    if (kk + 1 > n)
      throw std::invalid_argument("k = " + std::to_string(kk) + " needs at least " + std::to_string(kk + 1) +
                                  " points (k neighbours besides the point), the cloud has " + std::to_string(n));
  } else if (kk > n || n < 2) {
    throw std::invalid_argument("k = " + std::to_string(kk) + " (the point itself included) needs at least " +
                                std::to_string(std::max<std::size_t>(kk, 2)) + " points, the cloud has " +
                                std::to_string(n));
  }
}

// Threshold and mask from the mean distances.
void finish(SorResult& result, double std_ratio, SorDefinition definition) {
  const std::size_t n = result.mean_distance.size();
  const double count = static_cast<double>(n);
  result.keep.resize(n);
  if (definition == SorDefinition::Pcl) {
    double sum = 0.0, sq_sum = 0.0;
    for (double m : result.mean_distance) {
      sum += m;
      sq_sum += m * m;
    }
    const double mean = sum / count;
    const double variance = std::max(0.0, (sq_sum - sum * sum / count) / (count - 1.0));
    result.threshold = mean + std_ratio * std::sqrt(variance);
    for (std::size_t i = 0; i < n; ++i) result.keep[i] = result.mean_distance[i] <= result.threshold ? 1 : 0;
    return;
  }
  // As Open3D: points whose mean is 0 (exact duplicates, or k = 1) count in the divisor but
  // not in the sums, and are never kept.
  double sum = 0.0;
  for (double m : result.mean_distance)
    if (m > 0.0) sum += m;
  const double mean = sum / count;
  double sq_sum = 0.0;
  for (double m : result.mean_distance)
    if (m > 0.0) sq_sum += (m - mean) * (m - mean);
  result.threshold = mean + std_ratio * std::sqrt(sq_sum / (count - 1.0));
  for (std::size_t i = 0; i < n; ++i) {
    const double m = result.mean_distance[i];
    result.keep[i] = (m > 0.0 && m < result.threshold) ? 1 : 0;
  }
}

}  // namespace

void check_sor_arguments(std::size_t n, int k, double std_ratio, SorDefinition definition) {
  check_sor_args(k, std_ratio, 1);
  check_sor_size(n, static_cast<std::size_t>(k), definition);
}

SorResult statistical_outlier_removal(CloudView cloud, int k, double std_ratio, SorDefinition definition,
                                      int threads) {
  check_sor_args(k, std_ratio, threads);
  check_coordinates(cloud.data, cloud.size, "points");
  SorResult result;
  const std::size_t n = cloud.size;
  if (n == 0) return result;
  const std::size_t kk = static_cast<std::size_t>(k);
  check_sor_size(n, kk, definition);
  const bool pcl = definition == SorDefinition::Pcl;
  const std::size_t neighbours = pcl ? kk + 1 : kk;
  // The grid is faster for the k of the paper and its neighbourhood (k = 10, 11 points with the
  // point itself: 1.2-1.4x on runner frames); for a much smaller or larger k the kd-tree is.
  const bool grid_pays = neighbours >= 8 && neighbours <= 20;
  if (!grid_pays || !grid_mean_knn_distances(cloud, neighbours, pcl, kk, threads, result.mean_distance)) {
    const NeighborIndex index(cloud);
    return statistical_outlier_removal(index, k, std_ratio, definition, threads);
  }
  finish(result, std_ratio, definition);
  return result;
}

SorResult statistical_outlier_removal(const NeighborIndex& index, int k, double std_ratio,
                                      SorDefinition definition, int threads) {
  check_sor_args(k, std_ratio, threads);
  SorResult result;
  const std::size_t n = index.size();
  if (n == 0) return result;
  const std::size_t kk = static_cast<std::size_t>(k);
  check_sor_size(n, kk, definition);
  const bool pcl = definition == SorDefinition::Pcl;
  mean_knn_distances(index, pcl ? kk + 1 : kk, pcl, kk, threads, result.mean_distance);
  finish(result, std_ratio, definition);
  return result;
}

}  // namespace sprintblur
