#pragma once
// Many frames at once: SOR or the correction of every frame of a sequence, in parallel over the
// frames (each frame on one thread, so every frame's result is the single-frame one). The
// outputs are preallocated by the caller, one set of buffers a frame; nothing here allocates
// a frame's result. An error in a frame is re-thrown as std::invalid_argument prefixed with
// "frame <f>: ".
#include <cstddef>
#include <cstdint>
#include <vector>

#include "sprintblur/cloud.hpp"
#include "sprintblur/correction.hpp"
#include "sprintblur/outlier_removal.hpp"

namespace sprintblur {

// Where one frame's SOR result goes: cloud.size entries of keep and mean_distance.
struct SorOutput {
  bool* keep = nullptr;
  double* mean_distance = nullptr;
  double* threshold = nullptr;
};

// SOR of one frame into preallocated buffers.
void statistical_outlier_removal_into(CloudView cloud, int k, double std_ratio, SorDefinition definition,
                                      const SorOutput& out, int threads = 1);

// frames.size() == outputs.size().
void statistical_outlier_removal_frames(const std::vector<CloudView>& frames, int k, double std_ratio,
                                       SorDefinition definition, const std::vector<SorOutput>& outputs,
                                       int threads = 0);

// Where one frame's correction goes: cloud.size x 3 corrected points and cloud.size counts.
struct CorrectionOutput {
  double* corrected = nullptr;
  std::uint32_t* counts = nullptr;
};

// Checks every region first (a bad one is reported with its frame before any work starts).
// frames, regions and outputs have one entry a frame.
void constrained_centroid_frames(const std::vector<CloudView>& frames, const std::vector<CorrectionRegion>& regions,
                                const std::vector<CorrectionOutput>& outputs, int threads = 0);

// Throws std::invalid_argument with "frame <f>: " before a bad region's own message.
void validate_regions(const std::vector<CorrectionRegion>& regions);

}  // namespace sprintblur
