#include "sprintblur/uniform_grid.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace sprintblur {

namespace {
constexpr double kMaxCellsPerAxis = 1 << 20;
}

UniformGrid::UniformGrid(CloudView cloud, const double reach[3]) : n_(cloud.size) {
  if (n_ >= std::numeric_limits<std::uint32_t>::max()) return;
  double lo[3] = {0, 0, 0}, hi[3] = {0, 0, 0};
  if (n_ > 0) {
    for (int a = 0; a < 3; ++a) lo[a] = hi[a] = cloud.coord(0, a);
    for (std::size_t i = 1; i < n_; ++i)
      for (int a = 0; a < 3; ++a) {
        const double v = cloud.coord(i, a);
        lo[a] = std::min(lo[a], v);
        hi[a] = std::max(hi[a], v);
      }
  }
  extent_ = 0.0;
  for (int a = 0; a < 3; ++a) extent_ = std::max(extent_, hi[a] - lo[a]);
  for (int a = 0; a < 3; ++a) {
    if (!(std::isfinite(reach[a]) && reach[a] > 0.0)) return;
    origin_[a] = lo[a];
    // A relative hair for the division's rounding, an absolute one for the subtraction's
    // (p - origin is exact to 1.1e-16 of the extent): then |p - q| <= reach can never put p and q
    // two cells apart.
    cell_[a] = reach[a] * (1.0 + 1e-6) + 1e-12 * extent_;
    const double span = std::floor((hi[a] - lo[a]) / cell_[a]);
    if (!(span < kMaxCellsPerAxis)) return;
    dims_[a] = static_cast<std::int32_t>(span) + 1;
  }
  usable_ = true;
  if (n_ == 0) return;

  const std::uint64_t total =
      static_cast<std::uint64_t>(dims_[0]) * static_cast<std::uint64_t>(dims_[1]) * static_cast<std::uint64_t>(dims_[2]);
  std::vector<std::uint64_t> key_of(n_);
  for (std::size_t i = 0; i < n_; ++i)
    key_of[i] = key(cell_of(cloud.coord(i, 0), 0), cell_of(cloud.coord(i, 1), 1), cell_of(cloud.coord(i, 2), 2));
  order_.resize(n_);
  dense_ = total <= 4 * static_cast<std::uint64_t>(n_) + 4096;
  if (dense_) {
    // Counting sort (stable: points of one cell keep their index order).
    start_.assign(static_cast<std::size_t>(total) + 1, 0);
    for (std::size_t i = 0; i < n_; ++i) ++start_[key_of[i] + 1];
    for (std::size_t c = 1; c <= total; ++c) start_[c] += start_[c - 1];
    std::vector<std::uint32_t> fill(start_.begin(), start_.end() - 1);
    for (std::size_t i = 0; i < n_; ++i) order_[fill[key_of[i]]++] = static_cast<std::uint32_t>(i);
  } else {
    std::vector<std::pair<std::uint64_t, std::uint32_t>> sorted(n_);
    for (std::size_t i = 0; i < n_; ++i) sorted[i] = {key_of[i], static_cast<std::uint32_t>(i)};
    std::sort(sorted.begin(), sorted.end());
    for (std::size_t p = 0; p < n_; ++p) order_[p] = sorted[p].second;
  }
  x_.resize(n_);
  y_.resize(n_);
  z_.resize(n_);
  for (std::size_t p = 0; p < n_; ++p) {
    const double* q = cloud.point(order_[p]);
    x_[p] = q[0];
    y_[p] = q[1];
    z_[p] = q[2];
  }
  // The occupied cells, from the runs of equal keys.
  const std::uint64_t dx = static_cast<std::uint64_t>(dims_[0]), dy = static_cast<std::uint64_t>(dims_[1]);
  for (std::size_t p = 0; p < n_;) {
    const std::uint64_t k = key_of[order_[p]];
    std::size_t e = p + 1;
    while (e < n_ && key_of[order_[e]] == k) ++e;
    Cell cell;
    cell.c[0] = static_cast<std::int32_t>(k % dx);
    cell.c[1] = static_cast<std::int32_t>((k / dx) % dy);
    cell.c[2] = static_cast<std::int32_t>(k / (dx * dy));
    cell.begin = static_cast<std::uint32_t>(p);
    cell.end = static_cast<std::uint32_t>(e);
    cells_.push_back(cell);
    if (!dense_) keys_.push_back(k);
    p = e;
  }
}

std::int32_t UniformGrid::cell_of(double v, int axis) const {
  const double t = std::floor((v - origin_[axis]) / cell_[axis]);
  if (!(t > 0.0)) return 0;
  if (t >= static_cast<double>(dims_[axis] - 1)) return dims_[axis] - 1;
  return static_cast<std::int32_t>(t);
}

std::pair<std::uint32_t, std::uint32_t> UniformGrid::row(std::int64_t x_lo, std::int64_t x_hi, std::int64_t y,
                                                        std::int64_t z) const {
  if (n_ == 0 || y < 0 || y >= dims_[1] || z < 0 || z >= dims_[2]) return {0, 0};
  x_lo = std::max<std::int64_t>(x_lo, 0);
  x_hi = std::min<std::int64_t>(x_hi, dims_[0] - 1);
  if (x_lo > x_hi) return {0, 0};
  const std::uint64_t a = key(x_lo, y, z), b = key(x_hi, y, z);
  if (dense_) return {start_[a], start_[b + 1]};
  const auto first = std::lower_bound(keys_.begin(), keys_.end(), a);
  const auto last = std::upper_bound(first, keys_.end(), b);
  const auto pos = [&](std::vector<std::uint64_t>::const_iterator it) {
    return it == keys_.end() ? static_cast<std::uint32_t>(n_) : cells_[static_cast<std::size_t>(it - keys_.begin())].begin;
  };
  return {pos(first), pos(last)};
}

}  // namespace sprintblur
