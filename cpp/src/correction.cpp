#include "sprintblur/correction.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "sprintblur/cpu_features.hpp"
#include "sprintblur/limits.hpp"
#include "sprintblur/parallel.hpp"
#include "sprintblur/uniform_grid.hpp"

namespace sprintblur {

void validate_region(const CorrectionRegion& region) {
  check_radius(region.radius, "r_t", true);
  check_radius(region.y_limit, "y_t", true);
  check_radius(region.z_limit, "z_t", true);
}

namespace {

// The pairs of point P (at position i, px, py, pz) with the points at positions [b, e): the region's
// tests eight (or four) at a time, then, for the points that pass, in increasing position, the same additions
// as the scalar loop (so the same sums bit for bit; the squares and the sum of squares round as
// there, with no fused multiply-adds).
#if SPRINTBLUR_X86_KERNELS
__attribute__((target("avx512f"))) void visit_avx512(const double* X, const double* Y, const double* Z,
                                                      std::uint32_t b, std::uint32_t e, double px, double py,
                                                      double pz, double r2, double yl, double zl, double& ax,
                                                      double& ay, double& az, std::uint32_t& an, double* sx,
                                                      double* sy, double* sz, std::uint32_t* count) {
  const __m512d vx = _mm512_set1_pd(px), vy = _mm512_set1_pd(py), vz = _mm512_set1_pd(pz);
  const __m512d vr2 = _mm512_set1_pd(r2), vyl = _mm512_set1_pd(yl), vzl = _mm512_set1_pd(zl);
  for (std::uint32_t j = b; j < e; j += 8) {
    const std::uint32_t rest = e - j;
    const __mmask8 lanes = rest >= 8 ? static_cast<__mmask8>(0xFF) : static_cast<__mmask8>((1u << rest) - 1u);
    const __m512d dx = _mm512_sub_pd(_mm512_maskz_loadu_pd(lanes, X + j), vx);
    const __m512d dy = _mm512_sub_pd(_mm512_maskz_loadu_pd(lanes, Y + j), vy);
    const __m512d dz = _mm512_sub_pd(_mm512_maskz_loadu_pd(lanes, Z + j), vz);
    const __m512d d2 = _mm512_add_pd(_mm512_add_pd(_mm512_mul_pd(dx, dx), _mm512_mul_pd(dy, dy)), _mm512_mul_pd(dz, dz));
    __mmask8 in = _mm512_mask_cmp_pd_mask(lanes, _mm512_abs_pd(dy), vyl, _CMP_LE_OQ);
    in = _mm512_mask_cmp_pd_mask(in, _mm512_abs_pd(dz), vzl, _CMP_LE_OQ);
    in = _mm512_mask_cmp_pd_mask(in, d2, vr2, _CMP_LE_OQ);
    unsigned bits = in;
    while (bits != 0) {
      const std::uint32_t k = j + static_cast<std::uint32_t>(__builtin_ctz(bits));
      bits &= bits - 1;
      ax += X[k];
      ay += Y[k];
      az += Z[k];
      ++an;
      sx[k] += px;
      sy[k] += py;
      sz[k] += pz;
      ++count[k];
    }
  }
}

// -1 in the 32-bit lanes whose bit is set, for the counts.
struct Lanes32 {
  std::int32_t m[16][4];
};
constexpr Lanes32 make_lanes32() {
  Lanes32 t{};
  for (unsigned mask = 0; mask < 16; ++mask)
    for (unsigned l = 0; l < 4; ++l) t.m[mask][l] = (mask >> l) & 1u ? -1 : 0;
  return t;
}
constexpr Lanes32 kLanes32 = make_lanes32();

// Lanes 0..3 in order, as the 32-bit pairs of vpermps that bring the set ones to the front.
struct Front4 {
  std::int32_t perm[16][8];
};
constexpr Front4 make_front4() {
  Front4 t{};
  for (unsigned mask = 0; mask < 16; ++mask) {
    unsigned k = 0;
    for (unsigned l = 0; l < 4; ++l)
      if ((mask >> l) & 1u) {
        t.perm[mask][2 * k] = static_cast<std::int32_t>(2 * l);
        t.perm[mask][2 * k + 1] = static_cast<std::int32_t>(2 * l + 1);
        ++k;
      }
  }
  return t;
}
constexpr Front4 kFront4 = make_front4();

// The pairs of the points of a cell (positions [begin, end)) as pairs_of_cell visits them, four at
// a time: for each point, the rest of its run (to own_end), then the four rows. Without a branch
// a pair: the partners' sums take P where the tests pass (a blend: the others are stored back
// unchanged), the partners' coordinates are packed into `buf` in visit order and added up after,
// in that order, so every sum is the scalar loop's bit for bit. Where the run ends inside four
// lanes, the lanes past it are stored back only when `exclusive` (no other thread owns them;
// sx, sy, sz and count then have 4 entries of slack), else the passing ones are added one by one.
__attribute__((target("avx2,popcnt"))) void cell_pairs_avx2(
    const double* X, const double* Y, const double* Z, std::uint32_t begin, std::uint32_t end, std::uint32_t own_end,
    const std::pair<std::uint32_t, std::uint32_t>* rows, double r2, double yl, double zl, double* sx, double* sy,
    double* sz, std::uint32_t* count, bool exclusive, std::vector<double>& buf) {
  std::size_t most = own_end > begin ? own_end - begin : 0;
  for (int r = 0; r < 4; ++r) most += rows[r].second - rows[r].first;
  if (buf.size() < 3 * (most + 4)) buf.resize(3 * (most + 4));
  double* bx = buf.data();
  double* by = bx + most + 4;
  double* bz = by + most + 4;
  const __m256d vr2 = _mm256_set1_pd(r2), vyl = _mm256_set1_pd(yl), vzl = _mm256_set1_pd(zl);
  const __m256d sign = _mm256_set1_pd(-0.0);
  const __m256i lane_index = _mm256_setr_epi64x(0, 1, 2, 3);
  for (std::uint32_t i = begin; i < end; ++i) {
    const double px = X[i], py = Y[i], pz = Z[i];
    const __m256d vx = _mm256_set1_pd(px), vy = _mm256_set1_pd(py), vz = _mm256_set1_pd(pz);
    std::size_t an = 0;
    for (int r = -1; r < 4; ++r) {
      const std::uint32_t b = r < 0 ? i + 1 : rows[r].first, e = r < 0 ? own_end : rows[r].second;
      for (std::uint32_t j = b; j < e; j += 4) {
        const std::uint32_t rest = e - j;
        __m256d x, y, z;
        if (rest >= 4) {
          x = _mm256_loadu_pd(X + j);
          y = _mm256_loadu_pd(Y + j);
          z = _mm256_loadu_pd(Z + j);
        } else {
          const __m256i lanes = _mm256_cmpgt_epi64(_mm256_set1_epi64x(rest), lane_index);
          x = _mm256_maskload_pd(X + j, lanes);
          y = _mm256_maskload_pd(Y + j, lanes);
          z = _mm256_maskload_pd(Z + j, lanes);
        }
        const __m256d dx = _mm256_sub_pd(x, vx), dy = _mm256_sub_pd(y, vy), dz = _mm256_sub_pd(z, vz);
        const __m256d d2 =
            _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)), _mm256_mul_pd(dz, dz));
        __m256d in = _mm256_and_pd(_mm256_and_pd(_mm256_cmp_pd(_mm256_andnot_pd(sign, dy), vyl, _CMP_LE_OQ),
                                                 _mm256_cmp_pd(_mm256_andnot_pd(sign, dz), vzl, _CMP_LE_OQ)),
                                   _mm256_cmp_pd(d2, vr2, _CMP_LE_OQ));
        unsigned bits = static_cast<unsigned>(_mm256_movemask_pd(in));
        if (rest < 4) {
          bits &= (1u << rest) - 1u;
          if (!exclusive) {
            while (bits != 0) {
              const std::uint32_t k = j + static_cast<std::uint32_t>(__builtin_ctz(bits));
              bits &= bits - 1;
              bx[an] = X[k];
              by[an] = Y[k];
              bz[an] = Z[k];
              ++an;
              sx[k] += px;
              sy[k] += py;
              sz[k] += pz;
              ++count[k];
            }
            continue;
          }
          in = _mm256_and_pd(in, _mm256_castsi256_pd(_mm256_cmpgt_epi64(_mm256_set1_epi64x(rest), lane_index)));
        }
        const __m256i front = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(kFront4.perm[bits]));
        _mm256_storeu_pd(bx + an, _mm256_castps_pd(_mm256_permutevar8x32_ps(_mm256_castpd_ps(x), front)));
        _mm256_storeu_pd(by + an, _mm256_castps_pd(_mm256_permutevar8x32_ps(_mm256_castpd_ps(y), front)));
        _mm256_storeu_pd(bz + an, _mm256_castps_pd(_mm256_permutevar8x32_ps(_mm256_castpd_ps(z), front)));
        an += static_cast<std::size_t>(__builtin_popcount(bits));
        const __m256d ox = _mm256_loadu_pd(sx + j), oy = _mm256_loadu_pd(sy + j), oz = _mm256_loadu_pd(sz + j);
        _mm256_storeu_pd(sx + j, _mm256_blendv_pd(ox, _mm256_add_pd(ox, vx), in));
        _mm256_storeu_pd(sy + j, _mm256_blendv_pd(oy, _mm256_add_pd(oy, vy), in));
        _mm256_storeu_pd(sz + j, _mm256_blendv_pd(oz, _mm256_add_pd(oz, vz), in));
        __m128i* c = reinterpret_cast<__m128i*>(count + j);
        _mm_storeu_si128(c, _mm_sub_epi32(_mm_loadu_si128(c),
                                          _mm_loadu_si128(reinterpret_cast<const __m128i*>(kLanes32.m[bits]))));
      }
    }
    // The additions in visit order (a packed value is added where the scalar loop adds it).
    double ax = 0.0, ay = 0.0, az = 0.0;
    for (std::size_t t = 0; t < an; ++t) {
      ax += bx[t];
      ay += by[t];
      az += bz[t];
    }
    sx[i] += ax;
    sy[i] += ay;
    sz[i] += az;
    count[i] += static_cast<std::uint32_t>(an);
  }
}
#else
void cell_pairs_avx2(const double*, const double*, const double*, std::uint32_t, std::uint32_t, std::uint32_t,
                     const std::pair<std::uint32_t, std::uint32_t>*, double, double, double, double*, double*,
                     double*, std::uint32_t*, bool, std::vector<double>&) {}  // never called: active_kernels() is Scalar
void visit_avx512(const double*, const double*, const double*, std::uint32_t, std::uint32_t, double, double,
                  double, double, double, double, double&, double&, double&, std::uint32_t&, double*, double*,
                  double*, std::uint32_t*) {}  // never called: cpu_has_avx512f() is false
#endif

// The region is symmetric (|p_i - p_j| <= r etc. holds for (i, j) exactly when for (j, i): the
// differences only change sign), so every pair is tested once and added to both points' sums.
// Cells of the region's box: each point's region lies in its 3x3x3 cells; of those, a cell pairs
// with itself and the 13 cells after it in key order, four rows of cells plus the rest of its own.
//
// The pairs are visited slab by slab (a slab: the cells of one z); a slab's pairs touch only it
// and the next one, so the even slabs can run in parallel, then the odd ones. Every point's sums
// are added up in the same order whatever the number of threads.
void grid_correction(CloudView cloud, const CorrectionRegion& region, const UniformGrid& grid, double* out,
                     std::uint32_t* neighbour_counts, int threads) {
  const std::size_t n = cloud.size;
  const double r2 = region.radius * region.radius;
  const double yl = region.y_limit, zl = region.z_limit;
  const double* X = grid.x();
  const double* Y = grid.y();
  const double* Z = grid.z();
  std::vector<double> sx(X, X + n), sy(Y, Y + n), sz(Z, Z + n);  // P_i itself
  std::vector<std::uint32_t> count(n, 1);
  const Kernels kernels = active_kernels();
  const bool wide_simd = kernels == Kernels::Avx512, avx2 = kernels == Kernels::Avx2;
  const std::vector<UniformGrid::Cell>& cells = grid.cells();
  // Cells of each slab: [slab_begin[s], slab_begin[s + 1]).
  const std::size_t slabs = static_cast<std::size_t>(grid.dim(2));
  std::vector<std::size_t> slab_begin(slabs + 1, cells.size());
  for (std::size_t c = cells.size(); c-- > 0;) slab_begin[static_cast<std::size_t>(cells[c].c[2])] = c;
  for (std::size_t s = slabs; s-- > 0;) slab_begin[s] = std::min(slab_begin[s], slab_begin[s + 1]);

  // Small clouds stay on the calling thread (the same order of additions either way).
  const int workers = n >= 4096 ? threads : 1;
  const bool exclusive = workers == 1;
  if (avx2) {  // slack for the AVX2 stores
    for (auto* v : {&sx, &sy, &sz}) v->resize(n + 4);
    count.resize(n + 4);
  }
  auto pairs_of_cell = [&](const UniformGrid::Cell& cell, std::vector<double>& buf) {
    const std::int64_t cx = cell.c[0], cy = cell.c[1], cz = cell.c[2];
    std::pair<std::uint32_t, std::uint32_t> rows[4] = {grid.row(cx - 1, cx + 1, cy + 1, cz),
                                                       grid.row(cx - 1, cx + 1, cy - 1, cz + 1),
                                                       grid.row(cx - 1, cx + 1, cy, cz + 1),
                                                       grid.row(cx - 1, cx + 1, cy + 1, cz + 1)};
    // The rest of the own cell and the next cell along x: one run of positions.
    const std::uint32_t own_end = grid.row(cx, cx + 1, cy, cz).second;
    if (avx2) {
      cell_pairs_avx2(X, Y, Z, cell.begin, cell.end, own_end, rows, r2, yl, zl, sx.data(), sy.data(), sz.data(),
                      count.data(), exclusive, buf);
      return;
    }
    for (std::uint32_t i = cell.begin; i < cell.end; ++i) {
      const double px = X[i], py = Y[i], pz = Z[i];
      double ax = 0.0, ay = 0.0, az = 0.0;
      std::uint32_t an = 0;
      auto visit = [&](std::uint32_t b, std::uint32_t e) {
        if (wide_simd) {
          visit_avx512(X, Y, Z, b, e, px, py, pz, r2, yl, zl, ax, ay, az, an, sx.data(), sy.data(), sz.data(),
                       count.data());
          return;
        }
        for (std::uint32_t j = b; j < e; ++j) {
          const double dx = X[j] - px, dy = Y[j] - py, dz = Z[j] - pz;
          if (std::fabs(dy) <= yl && std::fabs(dz) <= zl && dx * dx + dy * dy + dz * dz <= r2) {
            ax += X[j];
            ay += Y[j];
            az += Z[j];
            ++an;
            sx[j] += px;
            sy[j] += py;
            sz[j] += pz;
            ++count[j];
          }
        }
      };
      visit(i + 1, own_end);
      for (const auto& r : rows) visit(r.first, r.second);
      sx[i] += ax;
      sy[i] += ay;
      sz[i] += az;
      count[i] += an;
    }
  };
  for (std::size_t parity = 0; parity < 2; ++parity) {
    const std::size_t jobs = (slabs + 1 - parity) / 2;
    parallel_for(jobs, workers, 1, [&](std::size_t begin, std::size_t end) {
      std::vector<double> buf;
      for (std::size_t job = begin; job < end; ++job) {
        const std::size_t s = 2 * job + parity;
        for (std::size_t c = slab_begin[s]; c < slab_begin[s + 1]; ++c) pairs_of_cell(cells[c], buf);
      }
    });
  }
  const std::vector<std::uint32_t>& order = grid.order();
  for (std::size_t p = 0; p < n; ++p) {
    const std::size_t i = order[p];
    const double c = static_cast<double>(count[p]);
    out[3 * i + 0] = sx[p] / c;
    out[3 * i + 1] = sy[p] / c;
    out[3 * i + 2] = sz[p] / c;
    if (neighbour_counts) neighbour_counts[i] = count[p];
  }
}

// The region lies inside the box x +- r, y +- min(r, y_t), z +- min(r, z_t).
void region_box(const CorrectionRegion& region, double half[3]) {
  half[0] = region.radius;
  half[1] = std::min(region.radius, region.y_limit);
  half[2] = std::min(region.radius, region.z_limit);
}

}  // namespace

namespace {

// constrained_centroid once the region, threads and coordinates are checked.
void checked_centroid(CloudView cloud, const CorrectionRegion& region, double* out, std::uint32_t* neighbour_counts,
                      int threads) {
  double half[3];
  region_box(region, half);
  // A uniform grid of the box's cells where the box is finite and not empty and the grid is not
  // too fine for the cloud; the kd-tree otherwise (r_t = inf, r_t = 0, or a box far below the
  // cloud's extent).
  if (std::isfinite(half[0]) && std::isfinite(half[1]) && std::isfinite(half[2]) && half[0] > 0.0 &&
      half[1] > 0.0 && half[2] > 0.0) {
    const UniformGrid grid(cloud, half);
    if (grid.usable()) {
      grid_correction(cloud, region, grid, out, neighbour_counts, threads);
      return;
    }
  }
  constrained_centroid_kdtree(cloud, region, out, neighbour_counts, threads);
}

}  // namespace

void constrained_centroid(CloudView cloud, const CorrectionRegion& region, double* out,
                          std::uint32_t* neighbour_counts, int threads) {
  validate_region(region);
  check_threads(threads);
  if (cloud.size == 0) return;
  check_coordinates(cloud.data, cloud.size, "points");
  checked_centroid(cloud, region, out, neighbour_counts, threads);
}

void constrained_centroid_kdtree(CloudView cloud, const CorrectionRegion& region, double* out,
                                 std::uint32_t* neighbour_counts, int threads) {
  validate_region(region);
  check_threads(threads);
  if (cloud.size == 0) return;
  const double r2 = region.radius * region.radius;
  // Query the region's box, which stays small when y_t and z_t are, then apply the exact tests.
  double half[3];
  region_box(region, half);
  // Scale the tree so the box is a cube (axes with a zero or unbounded extent stay as they are).
  double scale[3];
  // Extents below 1e-200 m are scaled as if they were 1e-200 m: 1 / half would overflow (or
  // push coordinates of 1e7 m past double's range), and any positive scale gives the same result.
  for (int a = 0; a < 3; ++a)
    scale[a] = (std::isfinite(half[a]) && half[a] > 0.0) ? 1.0 / std::max(half[a], 1e-200) : 1.0;
  const NeighborIndex index(cloud, scale);
  const std::vector<std::size_t>& order = index.leaf_order();
  parallel_for(cloud.size, threads, 2048, [&](std::size_t begin, std::size_t end) {
    for (std::size_t pos = begin; pos < end; ++pos) {
      const std::size_t i = order[pos];
      const double* p = cloud.point(i);
      double lo[3], hi[3];
      for (int a = 0; a < 3; ++a) {
        // Widen the pruning box by a relative hair so rounding in p +- h never drops a point
        // that the exact test below would accept.
        const double pad = half[a] + 1e-12 * (std::fabs(p[a]) + half[a]);
        lo[a] = p[a] - pad;
        hi[a] = p[a] + pad;
      }
      double sx = 0.0, sy = 0.0, sz = 0.0;
      std::uint32_t count = 0;
      index.for_each_in_box(lo, hi, [&](std::size_t, const double* q) {
        const double dx = q[0] - p[0], dy = q[1] - p[1], dz = q[2] - p[2];
        if (std::fabs(dy) <= region.y_limit && std::fabs(dz) <= region.z_limit &&
            dx * dx + dy * dy + dz * dz <= r2) {
          sx += q[0];
          sy += q[1];
          sz += q[2];
          ++count;
        }
      });
      // count >= 1 always: P_i passes its own tests.
      const double c = static_cast<double>(count);
      out[3 * i + 0] = sx / c;
      out[3 * i + 1] = sy / c;
      out[3 * i + 2] = sz / c;
      if (neighbour_counts) neighbour_counts[i] = count;
    }
  });
}

SorCorrection sor_then_correct(CloudView cloud, int k, double std_ratio, SorDefinition definition,
                               const CorrectionRegion& region, int threads) {
  validate_region(region);
  SorCorrection result;
  result.sor = statistical_outlier_removal(cloud, k, std_ratio, definition, threads);
  std::vector<double> kept;
  kept.reserve(3 * cloud.size);
  for (std::size_t i = 0; i < result.sor.keep.size(); ++i)
    if (result.sor.keep[i]) kept.insert(kept.end(), cloud.point(i), cloud.point(i) + 3);
  const std::size_t n = kept.size() / 3;
  result.corrected.resize(kept.size());
  result.counts.resize(n);
  // (The inliers' coordinates were checked by the SOR, the threads too.)
  if (n > 0) checked_centroid(CloudView{kept.data(), n}, region, result.corrected.data(), result.counts.data(), threads);
  return result;
}

}  // namespace sprintblur
