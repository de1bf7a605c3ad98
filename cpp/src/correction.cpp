#include "sprintblur/correction.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "sprintblur/limits.hpp"
#include "sprintblur/parallel.hpp"

namespace sprintblur {

void validate_region(const CorrectionRegion& region) {
  check_radius(region.radius, "r_t", true);
  check_radius(region.y_limit, "y_t", true);
  check_radius(region.z_limit, "z_t", true);
}

void constrained_centroid(CloudView cloud, const CorrectionRegion& region, double* out,
                          std::uint32_t* neighbour_counts, int threads) {
  validate_region(region);
  check_threads(threads);
  if (cloud.size == 0) return;
  const double r2 = region.radius * region.radius;
  // The region lies inside the box x +- r, y +- min(r, y_t), z +- min(r, z_t): query that box,
  // which stays small when y_t and z_t are, then apply the exact tests.
  const double half[3] = {region.radius, std::min(region.radius, region.y_limit),
                          std::min(region.radius, region.z_limit)};
  // Scale the tree so the box is a cube (axes with a zero or unbounded extent stay as they are).
  double scale[3];
  // Extents below 1e-200 m are scaled as if they were 1e-200 m: 1 / half would overflow (or
  // push coordinates of 1e7 m past double's range), and any positive scale gives the same result.
  for (int a = 0; a < 3; ++a)
    scale[a] = (std::isfinite(half[a]) && half[a] > 0.0) ? 1.0 / std::max(half[a], 1e-200) : 1.0;
  const NeighborIndex index(cloud, scale);
  const std::vector<std::size_t>& order = index.leaf_order();
  parallel_for(cloud.size, threads, 2048, [&](std::size_t begin, std::size_t end) {
    for (std::size_t pos = begin; pos < end; ++pos) {
      const std::size_t i = order[pos];
      const double* p = cloud.point(i);
      double lo[3], hi[3];
      for (int a = 0; a < 3; ++a) {
        // Widen the pruning box by a relative hair so rounding in p +- h never drops a point
        // that the exact test below would accept.
        const double pad = half[a] + 1e-12 * (std::fabs(p[a]) + half[a]);
        lo[a] = p[a] - pad;
        hi[a] = p[a] + pad;
      }
      double sx = 0.0, sy = 0.0, sz = 0.0;
      std::uint32_t count = 0;
      index.for_each_in_box(lo, hi, [&](std::size_t, const double* q) {
        const double dx = q[0] - p[0], dy = q[1] - p[1], dz = q[2] - p[2];
        if (std::fabs(dy) <= region.y_limit && std::fabs(dz) <= region.z_limit &&
            dx * dx + dy * dy + dz * dz <= r2) {
          sx += q[0];
          sy += q[1];
          sz += q[2];
          ++count;
        }
      });
      // count >= 1 always: P_i passes its own tests.
      const double c = static_cast<double>(count);
      out[3 * i + 0] = sx / c;
      out[3 * i + 1] = sy / c;
      out[3 * i + 2] = sz / c;
      if (neighbour_counts) neighbour_counts[i] = count;
    }
  });
}

}  // namespace sprintblur
