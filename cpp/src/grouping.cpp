#include "sprintblur/grouping.hpp"

#include <limits>
#include <stdexcept>
#include <string>
#include <vector>
#include <cmath>

#include "sprintblur/limits.hpp"
#include "sprintblur/parallel.hpp"

namespace sprintblur {

namespace {

// Written out in this order so that the result matches a float32 NumPy reference bit for bit.
inline float sq_dist(const float* a, const float* b) {
  const float dx = a[0] - b[0];
  const float dy = a[1] - b[1];
  const float dz = a[2] - b[2];
  return dx * dx + dy * dy + dz * dz;
}

}  // namespace

void farthest_point_sample(const float* xyz, std::size_t batch, std::size_t n, std::size_t m,
                           const std::int64_t* start, std::int64_t* out, int threads) {
  if (n == 0) throw std::invalid_argument("farthest_point_sample: the clouds are empty");
  if (m > n)
    throw std::invalid_argument("farthest_point_sample: cannot pick " + std::to_string(m) +
                                " of " + std::to_string(n) + " points");
  if (start)
    for (std::size_t b = 0; b < batch; ++b)
      if (start[b] < 0 || static_cast<std::size_t>(start[b]) >= n)
        throw std::invalid_argument("farthest_point_sample: start index " + std::to_string(start[b]) +
                                    " out of range [0, " + std::to_string(n) + ")");
  check_threads(threads);
  check_coordinates(xyz, batch * n, "farthest_point_sample: xyz");
  if (m == 0) return;
  parallel_for(batch, threads, 1, [&](std::size_t b0, std::size_t b1) {
    std::vector<float> best(n);
    for (std::size_t b = b0; b < b1; ++b) {
      const float* pts = xyz + b * n * 3;
      std::int64_t* o = out + b * m;
      std::fill(best.begin(), best.end(), std::numeric_limits<float>::infinity());
      std::size_t cur = start ? static_cast<std::size_t>(start[b]) : 0;
      for (std::size_t j = 0; j < m; ++j) {
        o[j] = static_cast<std::int64_t>(cur);
        if (j + 1 == m) break;
        const float* c = pts + 3 * cur;
        float far_d = -1.0f;
        std::size_t far_i = 0;
        for (std::size_t i = 0; i < n; ++i) {
          const float d = sq_dist(pts + 3 * i, c);
          float& bi = best[i];
          if (d < bi) bi = d;
          if (bi > far_d) {
            far_d = bi;
            far_i = i;
          }
        }
        cur = far_i;
      }
    }
  });
}

void ball_query(const float* xyz, std::size_t batch, std::size_t n, const float* centers,
                std::size_t m, float radius, std::size_t k, std::int64_t* out, int threads) {
  if (n == 0) throw std::invalid_argument("ball_query: the clouds are empty");
  if (k == 0) throw std::invalid_argument("ball_query: k must be >= 1");
  check_radius(radius, "ball_query: radius", false);
  check_threads(threads);
  check_coordinates(xyz, batch * n, "ball_query: xyz");
  check_coordinates(centers, batch * m, "ball_query: centers");
  const float r2 = radius * radius;
  parallel_for(batch, threads, 1, [&](std::size_t b0, std::size_t b1) {
    for (std::size_t b = b0; b < b1; ++b) {
      const float* pts = xyz + b * n * 3;
      for (std::size_t j = 0; j < m; ++j) {
        const float* c = centers + (b * m + j) * 3;
        std::int64_t* o = out + (b * m + j) * k;
        std::size_t found = 0;
        for (std::size_t i = 0; i < n && found < k; ++i)
          if (sq_dist(pts + 3 * i, c) <= r2) o[found++] = static_cast<std::int64_t>(i);
        if (found == 0) {
          // Only possible when a centre is not one of the points: fall back to its nearest.
          float best = std::numeric_limits<float>::infinity();
          std::size_t bi = 0;
          for (std::size_t i = 0; i < n; ++i) {
            const float d = sq_dist(pts + 3 * i, c);
            if (d < best) {
              best = d;
              bi = i;
            }
          }
          o[found++] = static_cast<std::int64_t>(bi);
        }
        for (std::size_t s = found; s < k; ++s) o[s] = o[0];
      }
    }
  });
}

void gather_rows(const float* src, std::size_t batch, std::size_t n, std::size_t c,
                 const std::int64_t* idx, std::size_t count, float* out, int threads) {
  for (std::size_t t = 0; t < batch * count; ++t)
    if (idx[t] < 0 || static_cast<std::size_t>(idx[t]) >= n)
      throw std::out_of_range("gather_rows: index " + std::to_string(idx[t]) + " out of range [0, " +
                              std::to_string(n) + ")");
  parallel_for(batch, threads, 1, [&](std::size_t b0, std::size_t b1) {
    for (std::size_t b = b0; b < b1; ++b) {
      const float* s = src + b * n * c;
      for (std::size_t j = 0; j < count; ++j) {
        const float* row = s + static_cast<std::size_t>(idx[b * count + j]) * c;
        float* o = out + (b * count + j) * c;
        for (std::size_t q = 0; q < c; ++q) o[q] = row[q];
      }
    }
  });
}

}  // namespace sprintblur
