#pragma once
// The static background of a scene: how many time windows each voxel is occupied in. A voxel
// seen in at least a share of the windows is background (track, fences, stands); a runner
// passes through a voxel within a window or two.
//
// Points are added in stream order, in as many pieces as wanted (a file read chunk by chunk
// gives the counts of reading it whole). A window is a run of consecutive points with the same
// floor((t - t0) / window): a voxel counts once in every run it is seen in, so a gap in the
// recording neither allocates anything nor makes the static scene look transient.
// Voxels are floor(p / voxel_size) per axis, the cells of numpy's np.floor(points / size).
//
// add() and static_mask() may be called from several threads (add takes a lock).
#include <cstddef>
#include <cstdint>
#include <mutex>
#include <vector>

#include "sprintblur/cloud.hpp"

namespace sprintblur {

class VoxelOccupancy {
 public:
  // voxel_size, window: finite and > 0; t0 finite (else std::invalid_argument).
  VoxelOccupancy(double voxel_size, double window, double t0);

  // times: one finite value a point. Coordinates as in sprintblur/limits.hpp; a voxel size so
  // small that a cell number reaches 2^62 is refused (std::invalid_argument). ids: where given,
  // each point's voxel number (0, 1, ... in order of first sight), for static_of_ids().
  void add(CloudView cloud, const double* times, std::uint32_t* ids = nullptr);
  // out[i] = 1 where voxel ids[i] was occupied in >= fraction * windows() windows; an id that is
  // not a voxel's is refused (std::invalid_argument).
  void static_of_ids(const std::uint32_t* ids, std::size_t n, double fraction, std::uint8_t* out) const;

  std::uint64_t windows() const;
  std::size_t voxels() const;
  // out[i] = 1 where point i's voxel was occupied in >= fraction * windows() windows; with
  // neighbour_axis 0, 1 or 2, also where the voxel one step either way along that axis was (a
  // surface on a cell boundary: the view grid's range bins). -1: the voxel alone.
  void static_mask(CloudView cloud, double fraction, std::uint8_t* out, int neighbour_axis = -1) const;
  // How many windows point i's voxel was occupied in (0 for a voxel never added).
  void window_counts(CloudView cloud, std::uint32_t* out) const;

 private:
  static constexpr std::uint32_t kNoVoxel = 0xFFFFFFFFu;  // an empty slot
  struct Entry {
    std::int64_t key[3];
    std::uint32_t id;
  };
  // Coordinates in range and every cell number below 2^62 (else std::invalid_argument).
  void check_cells(CloudView cloud) const;
  std::size_t slot_of(const std::int64_t key[3]) const;
  std::size_t slot_of(const std::int64_t key[3], std::uint64_t hash) const;
  void hashes_of(CloudView cloud, std::size_t begin, std::size_t m, std::int64_t (*keys)[3],
                 std::uint64_t* hashes) const;
  // f(i, the window count of point i's voxel) for every point, in blocks as add() goes.
  template <class F>
  void for_each_count(CloudView cloud, F&& f) const {
    constexpr std::size_t kBlock = 32;
    std::int64_t keys[kBlock][3];
    std::uint64_t hashes[kBlock];
    for (std::size_t b = 0; b < cloud.size; b += kBlock) {
      const std::size_t m = cloud.size - b < kBlock ? cloud.size - b : kBlock;
      hashes_of(cloud, b, m, keys, hashes);
      for (std::size_t j = 0; j < m; ++j) {
        const std::uint32_t id = table_[slot_of(keys[j], hashes[j])].id;
        f(b + j, id == kNoVoxel ? 0u : count_[id]);
      }
    }
  }
  void grow();

  double size_, window_, t0_;
  std::vector<Entry> table_;  // open addressing, a power of two, at most half full
  std::vector<std::uint32_t> count_;      // by voxel id: windows it was occupied in
  std::vector<std::uint64_t> last_run_;   // by voxel id: the last window it was seen in
  std::uint64_t runs_ = 0;
  bool have_last_ = false;
  double last_window_ = 0.0;
  mutable std::mutex mutex_;
};

}  // namespace sprintblur
