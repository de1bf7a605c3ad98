#pragma once
// The k nearest neighbours of every point of a cloud from a uniform grid, for SOR: the mean
// distance of each point to its k nearest (bit for bit the kd-tree's), the candidates of the
// 3x3x3 cells around a cell gathered once for all of its points.
#include <cstddef>
#include <vector>

#include "sprintblur/cloud.hpp"

namespace sprintblur {

// out[i]: the mean distance from point i to its `neighbours` nearest (the first, the point itself,
// left out with `skip_self`), divided by `divisor`. Returns false, out untouched, where no grid
// can be built (the caller then uses the kd-tree).
bool grid_mean_knn_distances(CloudView cloud, std::size_t neighbours, bool skip_self, std::size_t divisor,
                             int threads, std::vector<double>& out);

}  // namespace sprintblur
