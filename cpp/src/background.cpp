#include "sprintblur/background.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "sprintblur/limits.hpp"

namespace sprintblur {

namespace {
constexpr double kCellLimit = 4611686018427387904.0;  // 2^62

std::uint64_t mix(const std::int64_t k[3]) {
  std::uint64_t h = static_cast<std::uint64_t>(k[0]) * 0x9E3779B97F4A7C15ull;
  h ^= static_cast<std::uint64_t>(k[1]) * 0xC2B2AE3D27D4EB4Full + (h >> 29);
  h ^= static_cast<std::uint64_t>(k[2]) * 0x165667B19E3779F9ull + (h >> 32);
  return h ^ (h >> 31);
}
}  // namespace

VoxelOccupancy::VoxelOccupancy(double voxel_size, double window, double t0)
    : size_(voxel_size), window_(window), t0_(t0), table_(1024) {
  if (!(std::isfinite(voxel_size) && voxel_size > 0.0))
    throw std::invalid_argument("voxel_size must be a finite number > 0, got " + std::to_string(voxel_size));
  if (!(std::isfinite(window) && window > 0.0))
    throw std::invalid_argument("window must be a finite number > 0, got " + std::to_string(window));
  if (!std::isfinite(t0)) throw std::invalid_argument("t0 must be finite");
}

void VoxelOccupancy::cell_of(const double* p, std::int64_t key[3]) const {
  for (int a = 0; a < 3; ++a) {
    const double c = std::floor(p[a] / size_);
    if (!(std::fabs(c) < kCellLimit))
      throw std::invalid_argument("voxel_size " + std::to_string(size_) + " m is too small for coordinates up to " +
                                  std::to_string(std::fabs(p[a])) + " m");
    key[a] = static_cast<std::int64_t>(c);
  }
}

std::size_t VoxelOccupancy::slot_of(const std::int64_t key[3]) const {
  const std::size_t mask = table_.size() - 1;
  std::size_t s = static_cast<std::size_t>(mix(key)) & mask;
  while (table_[s].count != 0 &&
         (table_[s].key[0] != key[0] || table_[s].key[1] != key[1] || table_[s].key[2] != key[2]))
    s = (s + 1) & mask;
  return s;
}

void VoxelOccupancy::grow() {
  std::vector<Entry> old(table_.size() * 2);
  old.swap(table_);
  for (const Entry& e : old)
    if (e.count != 0) table_[slot_of(e.key)] = e;
}

void VoxelOccupancy::add(CloudView cloud, const double* times) {
  check_coordinates(cloud.data, cloud.size, "points");
  for (std::size_t i = 0; i < cloud.size; ++i)
    if (!std::isfinite(times[i]))
      throw std::invalid_argument("times contains NaN or inf (row " + std::to_string(i) + ")");
  // Every cell number checked before anything is counted, so a refused piece leaves no trace.
  double largest = 0.0;
  for (std::size_t i = 0; i < 3 * cloud.size; ++i) largest = std::max(largest, std::fabs(cloud.data[i]));
  std::int64_t probe[3];
  const double corner[3] = {largest, -largest, 0.0};
  cell_of(corner, probe);
  std::lock_guard<std::mutex> lock(mutex_);
  for (std::size_t i = 0; i < cloud.size; ++i) {
    // Windows compared as doubles: an absurd time cannot overflow an integer.
    const double w = std::floor((times[i] - t0_) / window_);
    if (!have_last_ || w != last_window_) {
      ++runs_;
      last_window_ = w;
      have_last_ = true;
    }
    std::int64_t key[3];
    cell_of(cloud.point(i), key);
    std::size_t s = slot_of(key);
    if (table_[s].count == 0) {
      if (2 * (used_ + 1) > table_.size()) {
        grow();
        s = slot_of(key);
      }
      table_[s] = Entry{{key[0], key[1], key[2]}, runs_, 1};
      ++used_;
    } else if (table_[s].last_run != runs_) {
      table_[s].last_run = runs_;
      ++table_[s].count;
    }
  }
}

std::uint64_t VoxelOccupancy::windows() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return runs_;
}

std::size_t VoxelOccupancy::voxels() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return used_;
}

void VoxelOccupancy::window_counts(CloudView cloud, std::uint32_t* out) const {
  check_coordinates(cloud.data, cloud.size, "points");
  std::lock_guard<std::mutex> lock(mutex_);
  for (std::size_t i = 0; i < cloud.size; ++i) {
    std::int64_t key[3];
    cell_of(cloud.point(i), key);
    out[i] = table_[slot_of(key)].count;
  }
}

void VoxelOccupancy::static_mask(CloudView cloud, double fraction, std::uint8_t* out) const {
  if (!std::isfinite(fraction)) throw std::invalid_argument("static_fraction must be finite");
  check_coordinates(cloud.data, cloud.size, "points");
  std::lock_guard<std::mutex> lock(mutex_);
  // numpy's `count >= fraction * n_windows`: an integer against a double, compared as doubles.
  const double need = fraction * static_cast<double>(runs_);
  for (std::size_t i = 0; i < cloud.size; ++i) {
    std::int64_t key[3];
    cell_of(cloud.point(i), key);
    out[i] = static_cast<double>(table_[slot_of(key)].count) >= need ? 1 : 0;
  }
}

}  // namespace sprintblur
