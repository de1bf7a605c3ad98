#pragma once
// The dynamic noise correction of the paper (section III-A): every point P_i becomes the
// centroid of the points P_j of the input cloud with
//   |P_j - P_i| <= radius, |y_j - y_i| <= y_limit and |z_j - z_i| <= z_limit,
// P_i itself included, so a point without other neighbours keeps its place. With infinite
// y and z limits this is the previous method (the sphere alone).
#include <cstddef>
#include <cstdint>
#include <vector>

#include "sprintblur/cloud.hpp"
#include "sprintblur/neighbor_index.hpp"
#include "sprintblur/outlier_removal.hpp"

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
// Coordinates outside the range of sprintblur/limits.hpp are refused (std::invalid_argument).
//
// Searches a uniform grid of cells of the region's bounding box (r_t, min(r_t, y_t),
// min(r_t, z_t)), testing every pair of points once (the region is symmetric) and adding it to
// both points' sums. Where that box is infinite or empty (r_t = inf or 0, y_t or z_t = 0), or its
// cells would be far too small for the cloud's extent, it uses constrained_centroid_kdtree.
// The result does not depend on the number of threads.
void constrained_centroid(CloudView cloud, const CorrectionRegion& region, double* out,
                          std::uint32_t* neighbour_counts = nullptr, int threads = 1);

// The same correction from a kd-tree scaled so that the region's box is a cube, one box query a
// point (the same neighbour sets; the sums in another order, so equal to about 1e-15 relative).
void constrained_centroid_kdtree(CloudView cloud, const CorrectionRegion& region, double* out,
                                 std::uint32_t* neighbour_counts = nullptr, int threads = 1);

// One frame's SOR, then the correction of its inliers with a region known beforehand, in one
// call: `corrected` and `counts` hold the inliers (in their order in the cloud), exactly as
// constrained_centroid on the cloud's kept points would give them.
struct SorCorrection {
  SorResult sor;
  std::vector<double> corrected;       // inliers x 3, row-major
  std::vector<std::uint32_t> counts;  // per inlier
};
SorCorrection sor_then_correct(CloudView cloud, int k, double std_ratio, SorDefinition definition,
                               const CorrectionRegion& region, int threads = 1);

}  // namespace sprintblur
