#include "sprintblur/background.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "sprintblur/limits.hpp"

namespace sprintblur {

namespace {
constexpr double kCellLimit = 4611686018427387904.0;  // 2^62

// floor(v) for |v| < 2^62 without a libm call (the baseline x86-64 has no rounding instruction):
// the conversion truncates toward zero and is exact for such values.
inline double fast_floor(double v) {
  const double t = static_cast<double>(static_cast<std::int64_t>(v));
  return t > v ? t - 1.0 : t;
}

std::uint64_t mix(const std::int64_t k[3]) {
  std::uint64_t h = static_cast<std::uint64_t>(k[0]) * 0x9E3779B97F4A7C15ull;
  h ^= static_cast<std::uint64_t>(k[1]) * 0xC2B2AE3D27D4EB4Full + (h >> 29);
  h ^= static_cast<std::uint64_t>(k[2]) * 0x165667B19E3779F9ull + (h >> 32);
  return h ^ (h >> 31);
}
}  // namespace

VoxelOccupancy::VoxelOccupancy(double voxel_size, double window, double t0)
    : size_(voxel_size), window_(window), t0_(t0), table_(1024, Entry{{0, 0, 0}, kNoVoxel}) {
  if (!(std::isfinite(voxel_size) && voxel_size > 0.0))
    throw std::invalid_argument("voxel_size must be a finite number > 0, got " + std::to_string(voxel_size));
  if (!(std::isfinite(window) && window > 0.0))
    throw std::invalid_argument("window must be a finite number > 0, got " + std::to_string(window));
  if (!std::isfinite(t0)) throw std::invalid_argument("t0 must be finite");
}

void VoxelOccupancy::check_cells(CloudView cloud) const {
  check_coordinates(cloud.data, cloud.size, "points");
  double largest = 0.0;
  for (std::size_t i = 0; i < 3 * cloud.size; ++i) largest = std::max(largest, std::fabs(cloud.data[i]));
  if (!(largest / size_ < kCellLimit))
    throw std::invalid_argument("voxel_size " + std::to_string(size_) + " m is too small for coordinates up to " +
                                std::to_string(largest) + " m");
}

std::size_t VoxelOccupancy::slot_of(const std::int64_t key[3]) const { return slot_of(key, mix(key)); }

std::size_t VoxelOccupancy::slot_of(const std::int64_t key[3], std::uint64_t hash) const {
  const std::size_t mask = table_.size() - 1;
  std::size_t s = static_cast<std::size_t>(hash) & mask;
  while (table_[s].id != kNoVoxel &&
         (table_[s].key[0] != key[0] || table_[s].key[1] != key[1] || table_[s].key[2] != key[2]))
    s = (s + 1) & mask;
  return s;
}

void VoxelOccupancy::grow() {
  std::vector<Entry> old(table_.size() * 2, Entry{{0, 0, 0}, kNoVoxel});
  old.swap(table_);
  for (const Entry& e : old)
    if (e.id != kNoVoxel) table_[slot_of(e.key)] = e;
}

void VoxelOccupancy::add(CloudView cloud, const double* times, std::uint32_t* ids) {
  // Every value checked before anything is counted, so a refused piece leaves no trace.
  check_cells(cloud);
  for (std::size_t i = 0; i < cloud.size; ++i)
    if (!std::isfinite(times[i]))
      throw std::invalid_argument("times contains NaN or inf (row " + std::to_string(i) + ")");
  std::lock_guard<std::mutex> lock(mutex_);
  // In blocks: the keys and hashes of a block first, their slots fetched ahead, then counted
  // (the table is far larger than the caches and the stream jumps between voxels).
  constexpr std::size_t kBlock = 32;
  std::int64_t keys[kBlock][3];
  std::uint64_t hashes[kBlock];
  for (std::size_t b = 0; b < cloud.size; b += kBlock) {
    const std::size_t m = std::min(kBlock, cloud.size - b);
    hashes_of(cloud, b, m, keys, hashes);
    for (std::size_t j = 0; j < m; ++j) {
      const std::size_t i = b + j;
      // Windows compared as doubles: an absurd time cannot overflow an integer.
      const double u = (times[i] - t0_) / window_;
      const double w = std::fabs(u) < kCellLimit ? fast_floor(u) : std::floor(u);
      if (!have_last_ || w != last_window_) {
        ++runs_;
        last_window_ = w;
        have_last_ = true;
      }
      std::size_t s = slot_of(keys[j], hashes[j]);
      std::uint32_t id = table_[s].id;
      if (id == kNoVoxel) {
        if (count_.size() + 1 >= kNoVoxel) throw std::invalid_argument("more than 2^32 - 2 voxels");
        if (2 * (count_.size() + 1) > table_.size()) {
          grow();
          s = slot_of(keys[j], hashes[j]);
        }
        id = static_cast<std::uint32_t>(count_.size());
        table_[s] = Entry{{keys[j][0], keys[j][1], keys[j][2]}, id};
        count_.push_back(1);
        last_run_.push_back(runs_);
      } else if (last_run_[id] != runs_) {
        last_run_[id] = runs_;
        ++count_[id];
      }
      if (ids != nullptr) ids[i] = id;
    }
  }
}

void VoxelOccupancy::hashes_of(CloudView cloud, std::size_t begin, std::size_t m, std::int64_t (*keys)[3],
                               std::uint64_t* hashes) const {
  const std::size_t mask = table_.size() - 1;
  for (std::size_t j = 0; j < m; ++j) {
    const double* p = cloud.point(begin + j);
    for (int a = 0; a < 3; ++a) keys[j][a] = static_cast<std::int64_t>(fast_floor(p[a] / size_));
    hashes[j] = mix(keys[j]);
    __builtin_prefetch(&table_[static_cast<std::size_t>(hashes[j]) & mask]);
  }
}

std::uint64_t VoxelOccupancy::windows() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return runs_;
}

std::size_t VoxelOccupancy::voxels() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return count_.size();
}

void VoxelOccupancy::static_of_ids(const std::uint32_t* ids, std::size_t n, double fraction, std::uint8_t* out) const {
  if (!std::isfinite(fraction)) throw std::invalid_argument("static_fraction must be finite");
  std::lock_guard<std::mutex> lock(mutex_);
  for (std::size_t i = 0; i < n; ++i)
    if (ids[i] >= count_.size())
      throw std::invalid_argument("voxel id " + std::to_string(ids[i]) + " (row " + std::to_string(i) +
                                  ") is not one of the " + std::to_string(count_.size()) + " voxels");
  const double need = fraction * static_cast<double>(runs_);
  for (std::size_t i = 0; i < n; ++i) out[i] = static_cast<double>(count_[ids[i]]) >= need ? 1 : 0;
}

void VoxelOccupancy::window_counts(CloudView cloud, std::uint32_t* out) const {
  check_cells(cloud);
  std::lock_guard<std::mutex> lock(mutex_);
  for_each_count(cloud, [&](std::size_t i, std::uint32_t count) { out[i] = count; });
}

void VoxelOccupancy::static_mask(CloudView cloud, double fraction, std::uint8_t* out, int neighbour_axis) const {
  if (!std::isfinite(fraction)) throw std::invalid_argument("static_fraction must be finite");
  if (neighbour_axis < -1 || neighbour_axis > 2)
    throw std::invalid_argument("neighbour_axis must be -1, 0, 1 or 2, got " + std::to_string(neighbour_axis));
  check_cells(cloud);
  std::lock_guard<std::mutex> lock(mutex_);
  // numpy's `count >= fraction * n_windows`: an integer against a double, compared as doubles.
  const double need = fraction * static_cast<double>(runs_);
  auto is_static = [&](const std::int64_t key[3]) {
    const std::uint32_t id = table_[slot_of(key)].id;
    return id != kNoVoxel && static_cast<double>(count_[id]) >= need;
  };
  for_each_count(cloud, [&](std::size_t i, std::uint32_t count) { out[i] = static_cast<double>(count) >= need ? 1 : 0; });
  if (neighbour_axis < 0) return;
  for (std::size_t i = 0; i < cloud.size; ++i) {
    if (out[i]) continue;
    const double* p = cloud.point(i);
    std::int64_t key[3];
    for (int a = 0; a < 3; ++a) key[a] = static_cast<std::int64_t>(fast_floor(p[a] / size_));
    key[neighbour_axis] -= 1;
    if (is_static(key)) {
      out[i] = 1;
      continue;
    }
    key[neighbour_axis] += 2;
    out[i] = is_static(key) ? 1 : 0;
  }
}

}  // namespace sprintblur
