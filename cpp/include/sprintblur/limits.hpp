#pragma once
// The numeric range the core accepts, and the checks every entry point applies.
//
// Accepted:
//   * coordinates: finite, |v| <= kCoordinateLimit (1e7 m, 10,000 km; any track or scene is far
//     inside). Differences are then <= 2e7 and squared distances <= 1.2e15, far from double's
//     overflow (1.8e308) and, in the float32 grouping kernels, from float's (3.4e38).
//   * radii and limits (r_t, y_t, z_t, a cluster tolerance, a search radius): >= 0 and either
//     <= kRadiusLimit (1e7 m) or +inf where the entry point allows "no limit". Squares <= 1e14.
//   * thread counts: 0 (every core) to kThreadLimit.
// Inside this range scaling a cloud by a power of two scales every square, sum and mean by an
// exact power of two as well, so masks and neighbour sets do not change (checked in the tests)
// as long as the differences that matter stay above about 1e-150 m: smaller ones square to
// subnormals or 0, i.e. such points count as coincident (any sensor's resolution is far coarser).
// Beyond the range squares overflow to inf or lose every digit, so the core refuses such input
// with std::invalid_argument instead of returning a silently wrong answer.
#include <cmath>
#include <cstddef>
#include <sstream>
#include <stdexcept>
#include <string>

namespace sprintblur {

inline constexpr double kCoordinateLimit = 1e7;
inline constexpr double kRadiusLimit = 1e7;
inline constexpr int kThreadLimit = 4096;

namespace limits_detail {
inline std::string format(double v) {
  std::ostringstream s;
  s.precision(17);
  s << v;
  return s.str();
}
}  // namespace limits_detail

// Throws for a NaN, an inf or |v| > kCoordinateLimit among the n * 3 values, naming the row.
template <class Real>
void check_coordinates(const Real* data, std::size_t n_points, const std::string& name) {
  for (std::size_t i = 0; i < 3 * n_points; ++i) {
    const double v = static_cast<double>(data[i]);
    if (!std::isfinite(v))
      throw std::invalid_argument(name + " contains NaN or inf (row " + std::to_string(i / 3) + ")");
    if (std::fabs(v) > kCoordinateLimit)
      throw std::invalid_argument(name + " has coordinate " + limits_detail::format(v) + " (row " +
                                  std::to_string(i / 3) + "), outside the accepted range |v| <= 1e7 m");
  }
}

// A radius or limit: not NaN, >= 0, and <= kRadiusLimit unless it is +inf and `allow_inf`.
inline void check_radius(double v, const std::string& name, bool allow_inf) {
  const std::string shown = limits_detail::format(v);
  if (std::isnan(v) || v < 0.0)
    throw std::invalid_argument(name + " must be >= 0" + (allow_inf ? " (inf allowed)" : "") + ", got " + shown);
  if (std::isinf(v)) {
    if (allow_inf) return;
    throw std::invalid_argument(name + " must be finite, got " + shown);
  }
  if (v > kRadiusLimit)
    throw std::invalid_argument(name + " = " + shown + " exceeds the accepted range (<= 1e7 m" +
                                (allow_inf ? ", or inf" : "") + ")");
}

// 0 means every core.
inline void check_threads(long long threads) {
  if (threads < 0 || threads > kThreadLimit)
    throw std::invalid_argument("threads must be 0.." + std::to_string(kThreadLimit) + " (0 = every core), got " +
                                std::to_string(threads));
}

}  // namespace sprintblur
