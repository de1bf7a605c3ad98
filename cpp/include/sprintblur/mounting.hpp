#pragma once
// From the sensor's axes to the track's: the real returns of a stream (finite, and not the
// (0, 0, 0) that Livox writes where a beam got no echo) turned by a rotation and shifted, in one
// pass over the rows.
#include <cstddef>
#include <cstdint>
#include <vector>

namespace sprintblur {

// The rows of `points` (n x 3, row-major) that are real returns, in order.
std::vector<std::int64_t> return_rows(const double* points, std::size_t n);

// out[k] = rotation * points[rows[k]] + shift for every k (rotation row-major 3 x 3), each
// coordinate summed as ((r0 x + r1 y) + r2 z) + s; rotation == nullptr copies the rows.
void transform_rows(const double* points, const std::int64_t* rows, std::size_t m, const double* rotation,
                    const double* shift, double* out);

}  // namespace sprintblur
