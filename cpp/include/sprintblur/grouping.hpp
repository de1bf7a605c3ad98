#pragma once
// Grouping kernels for PointNet++ (farthest-point sampling, ball query) on batches of
// float32 clouds stored row-major as (batch, n, 3). Each batch item is independent, so the
// kernels split the batch over threads.
#include <cstddef>
#include <cstdint>

namespace sprintblur {

// Farthest-point sampling: for each of the `batch` clouds of `n` points, picks `m` indices.
// The first pick is `start[b]` (or 0 when start is null); each next pick is the point whose
// squared distance to the picked set is largest (the lowest index wins a tie).
// out: (batch, m). Throws std::invalid_argument when m > n, n == 0, a start is out of range or
// a coordinate is outside the range of sprintblur/limits.hpp.
void farthest_point_sample(const float* xyz, std::size_t batch, std::size_t n, std::size_t m,
                           const std::int64_t* start, std::int64_t* out, int threads = 0);

// Ball query: for each of the `m` centres of a batch item, the first `k` point indices (in
// index order) whose squared distance to the centre is <= radius^2. When fewer than k lie in
// the ball, the remaining slots repeat the first one found; when none lies in it, the nearest
// point fills every slot. out: (batch, m, k). Throws std::invalid_argument for k == 0,
// n == 0, a radius that is negative, not finite or above kRadiusLimit, or a coordinate outside
// the range of sprintblur/limits.hpp.
void ball_query(const float* xyz, std::size_t batch, std::size_t n, const float* centers,
                std::size_t m, float radius, std::size_t k, std::int64_t* out, int threads = 0);

// Gathers rows: out[b, j, :] = src[b, idx[b, j], :] for c channels and `count` indices per
// batch item. Throws std::out_of_range for an index outside [0, n).
void gather_rows(const float* src, std::size_t batch, std::size_t n, std::size_t c,
                 const std::int64_t* idx, std::size_t count, float* out, int threads = 0);

}  // namespace sprintblur
