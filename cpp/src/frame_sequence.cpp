#include "sprintblur/frame_sequence.hpp"

#include <algorithm>
#include <stdexcept>
#include <string>

#include "sprintblur/parallel.hpp"

namespace sprintblur {

namespace {

std::invalid_argument in_frame(std::size_t f, const std::invalid_argument& e) {
  return std::invalid_argument("frame " + std::to_string(f) + ": " + e.what());
}

void require_outputs(std::size_t frames, std::size_t outputs) {
  if (frames != outputs)
    throw std::invalid_argument("one output a frame is needed: " + std::to_string(frames) + " frames, " +
                                std::to_string(outputs) + " outputs");
}

}  // namespace

void statistical_outlier_removal_into(CloudView cloud, int k, double std_ratio, SorDefinition definition,
                                      const SorOutput& out, int threads) {
  const SorResult r = statistical_outlier_removal(cloud, k, std_ratio, definition, threads);
  std::copy(r.keep.begin(), r.keep.end(), out.keep);
  std::copy(r.mean_distance.begin(), r.mean_distance.end(), out.mean_distance);
  if (out.threshold) *out.threshold = r.threshold;
}

void statistical_outlier_removal_frames(const std::vector<CloudView>& frames, int k, double std_ratio,
                                       SorDefinition definition, const std::vector<SorOutput>& outputs,
                                       int threads) {
  require_outputs(frames.size(), outputs.size());
  parallel_for(frames.size(), threads, 1, [&](std::size_t begin, std::size_t end) {
    for (std::size_t f = begin; f < end; ++f) {
      try {
        statistical_outlier_removal_into(frames[f], k, std_ratio, definition, outputs[f], 1);
      } catch (const std::invalid_argument& e) {
        throw in_frame(f, e);
      }
    }
  });
}

void validate_regions(const std::vector<CorrectionRegion>& regions) {
  for (std::size_t f = 0; f < regions.size(); ++f) {
    try {
      validate_region(regions[f]);
    } catch (const std::invalid_argument& e) {
      throw in_frame(f, e);
    }
  }
}

void constrained_centroid_frames(const std::vector<CloudView>& frames, const std::vector<CorrectionRegion>& regions,
                                const std::vector<CorrectionOutput>& outputs, int threads) {
  require_outputs(frames.size(), outputs.size());
  if (regions.size() != frames.size())
    throw std::invalid_argument("one region a frame is needed: " + std::to_string(frames.size()) + " frames, " +
                                std::to_string(regions.size()) + " regions");
  validate_regions(regions);
  check_threads(threads);
  parallel_for(frames.size(), threads, 1, [&](std::size_t begin, std::size_t end) {
    for (std::size_t f = begin; f < end; ++f) {
      try {
        constrained_centroid(frames[f], regions[f], outputs[f].corrected, outputs[f].counts, 1);
      } catch (const std::invalid_argument& e) {
        throw in_frame(f, e);
      }
    }
  });
}

}  // namespace sprintblur
