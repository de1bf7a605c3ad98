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

  const std::uint64_t rows = static_cast<std::uint64_t>(dims_[1]) * static_cast<std::uint64_t>(dims_[2]);
  std::vector<std::uint64_t> key_of(n_);
  for (std::size_t i = 0; i < n_; ++i) key_of[i] = row_key(cell_of(cloud.coord(i, 1), 1), cell_of(cloud.coord(i, 2), 2));
  order_.resize(n_);
  // A row table is one uint32 a row: cheap next to the points up to 16 rows a point.
  dense_ = rows <= 16 * static_cast<std::uint64_t>(n_) + 65536;
  if (dense_) {
    // Counting sort by row (stable: index order within a row).
    start_.assign(static_cast<std::size_t>(rows) + 1, 0);
    for (std::size_t i = 0; i < n_; ++i) ++start_[key_of[i] + 1];
    for (std::size_t r = 1; r <= rows; ++r) start_[r] += start_[r - 1];
    std::vector<std::uint32_t> fill(start_.begin(), start_.end() - 1);
    for (std::size_t i = 0; i < n_; ++i) order_[fill[key_of[i]]++] = static_cast<std::uint32_t>(i);
  } else {
    std::vector<std::pair<std::uint64_t, std::uint32_t>> sorted(n_);
    for (std::size_t i = 0; i < n_; ++i) sorted[i] = {key_of[i], static_cast<std::uint32_t>(i)};
    std::sort(sorted.begin(), sorted.end());
    for (std::size_t p = 0; p < n_; ++p) order_[p] = sorted[p].second;
    for (std::size_t p = 0; p < n_; ++p)
      if (p == 0 || sorted[p].first != sorted[p - 1].first) {
        keys_.push_back(sorted[p].first);
        start_.push_back(static_cast<std::uint32_t>(p));
      }
    start_.push_back(static_cast<std::uint32_t>(n_));
  }
  // Within each row: by x, then by index (a deterministic order for ties).
  auto by_x = [&](std::uint32_t u, std::uint32_t v) {
    const double xu = cloud.coord(u, 0), xv = cloud.coord(v, 0);
    return xu < xv || (xu == xv && u < v);
  };
  for (std::size_t p = 0; p < n_;) {
    std::size_t e = p + 1;
    while (e < n_ && key_of[order_[e]] == key_of[order_[p]]) ++e;
    if (e - p > 1) std::sort(order_.begin() + static_cast<std::ptrdiff_t>(p), order_.begin() + static_cast<std::ptrdiff_t>(e), by_x);
    p = e;
  }
  x_.resize(n_);
  y_.resize(n_);
  z_.resize(n_);
  cell_x_.resize(n_);
  for (std::size_t p = 0; p < n_; ++p) {
    const double* q = cloud.point(order_[p]);
    x_[p] = q[0];
    y_[p] = q[1];
    z_[p] = q[2];
    cell_x_[p] = cell_of(q[0], 0);
  }
  // The occupied cells: runs of one row and one x cell.
  const std::uint64_t dy = static_cast<std::uint64_t>(dims_[1]);
  for (std::size_t p = 0; p < n_;) {
    const std::uint64_t k = key_of[order_[p]];
    std::size_t e = p + 1;
    while (e < n_ && key_of[order_[e]] == k && cell_x_[e] == cell_x_[p]) ++e;
    Cell cell;
    cell.c[0] = cell_x_[p];
    cell.c[1] = static_cast<std::int32_t>(k % dy);
    cell.c[2] = static_cast<std::int32_t>(k / dy);
    cell.begin = static_cast<std::uint32_t>(p);
    cell.end = static_cast<std::uint32_t>(e);
    cells_.push_back(cell);
    p = e;
  }
}

std::pair<std::uint32_t, std::uint32_t> UniformGrid::sparse_row(std::uint64_t k) const {
  const auto it = std::lower_bound(keys_.begin(), keys_.end(), k);
  if (it == keys_.end() || *it != k) return {0, 0};
  const std::size_t r = static_cast<std::size_t>(it - keys_.begin());
  return {start_[r], start_[r + 1]};
}

std::pair<std::uint32_t, std::uint32_t> UniformGrid::row(std::int64_t x_lo, std::int64_t x_hi, std::int64_t y,
                                                        std::int64_t z) const {
  const auto r = row(y, z);
  if (r.first == r.second || x_lo > x_hi) return {0, 0};
  const std::int32_t* cx = cell_x_.data();
  std::uint32_t b = r.first, e = r.second;
  if (x_lo > cx[b]) b = static_cast<std::uint32_t>(std::lower_bound(cx + b, cx + e, x_lo) - cx);
  if (x_hi < cx[e - 1]) e = static_cast<std::uint32_t>(std::upper_bound(cx + b, cx + e, x_hi) - cx);
  return b < e ? std::make_pair(b, e) : std::make_pair(std::uint32_t{0}, std::uint32_t{0});
}

}  // namespace sprintblur
