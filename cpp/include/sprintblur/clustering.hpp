#pragma once
// Euclidean clustering: connected components of the graph joining points closer than
// `tolerance`. Used to split a frame into objects when finding the runner in a full scene.
#include <cstdint>
#include <vector>

#include "sprintblur/cloud.hpp"

namespace sprintblur {

// Returns a label per point: clusters numbered 0, 1, ... by decreasing size (ties: by the
// smallest point index), -1 for points in clusters smaller than `min_size`.
// tolerance: > 0 and <= kRadiusLimit; coordinates as in sprintblur/limits.hpp (else
// std::invalid_argument).
// Joins the points on a uniform grid of cells of the tolerance, every pair tested once; a
// kd-tree where the cells would be far too small for the cloud's extent.
std::vector<std::int32_t> euclidean_clusters(CloudView cloud, double tolerance, std::size_t min_size);

// The same labels from box queries in a kd-tree (the reference for the grid).
std::vector<std::int32_t> euclidean_clusters_kdtree(CloudView cloud, double tolerance, std::size_t min_size);

}  // namespace sprintblur
