#pragma once
// The dynamic noise correction of the paper (section III-A): every point P_i becomes the
// centroid of the points P_j of the input cloud with
//   |P_j - P_i| <= radius, |y_j - y_i| <= y_limit and |z_j - z_i| <= z_limit,
// P_i itself included, so a point without other neighbours keeps its place. With infinite
// y and z limits this is the previous method (the sphere alone).
#include <cstddef>
#include <cstdint>

#include "sprintblur/cloud.hpp"
#include "sprintblur/neighbor_index.hpp"

namespace sprintblur {

struct CorrectionRegion {
  double radius = 0.0;   // r_t, metres, 0..1e7 or +inf
  double y_limit = 0.0;  // y_t, metres, 0..1e7 or +inf
  double z_limit = 0.0;  // z_t, metres, 0..1e7 or +inf
};

// Throws std::invalid_argument for a negative or NaN radius or limit, or a finite one above
// kRadiusLimit (sprintblur/limits.hpp); +inf is allowed.
void validate_region(const CorrectionRegion& region);

// Writes the corrected cloud (cloud.size x 3, row-major) to `out`, which must not alias the
// input. If `neighbour_counts` is given, it receives n for every point (>= 1, itself included).
// Builds its own kd-tree, shaped to the region's bounding box. Coordinates outside the range of
// sprintblur/limits.hpp are refused (std::invalid_argument).
void constrained_centroid(CloudView cloud, const CorrectionRegion& region, double* out,
                          std::uint32_t* neighbour_counts = nullptr, int threads = 1);

}  // namespace sprintblur
