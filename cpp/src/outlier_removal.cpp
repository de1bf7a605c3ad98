#include "sprintblur/outlier_removal.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <mutex>
#include <stdexcept>
#include <string>

#include "sprintblur/limits.hpp"
#include "sprintblur/parallel.hpp"
#include "sprintblur/uniform_grid.hpp"

#include "sprintblur/cpu_features.hpp"

namespace sprintblur {

namespace {

// Mean distance from every point to its nearest neighbours; `skip_self` drops the first hit.
void mean_knn_distances(const NeighborIndex& index, std::size_t neighbours, bool skip_self,
                        std::size_t divisor, int threads, std::vector<double>& out) {
  const CloudView& cloud = index.cloud();
  out.assign(cloud.size, 0.0);
  const std::vector<std::size_t>& order = index.leaf_order();
  parallel_for(cloud.size, threads, 4096, [&](std::size_t begin, std::size_t end) {
    std::vector<std::size_t> idx(neighbours);
    std::vector<double> d2(neighbours);
    for (std::size_t pos = begin; pos < end; ++pos) {
      const std::size_t i = order[pos];
      const std::size_t found = index.knn(cloud.point(i), neighbours, idx.data(), d2.data());
      double sum = 0.0;
      for (std::size_t j = skip_self ? 1 : 0; j < found; ++j) sum += std::sqrt(d2[j]);
      out[i] = sum / static_cast<double>(divisor);
    }
  });
}

// The runs of positions of the 3x3x3 cells around every cell (by dz, then dy; empty ones left
// out): cell c's are runs[first[c], first[c + 1]). The cells come in key order, so each of the
// nine rows around a row of cells is walked along once, cell by cell, rather than searched for
// every cell. For a dense grid (a table of rows).
struct CellRuns {
  std::vector<std::pair<std::uint32_t, std::uint32_t>> runs;
  std::vector<std::uint32_t> first;
  // Per run, the faces of the cell that its row lies beyond: 1 below in y, 2 above in y, 4 below
  // in z, 8 above in z.
  std::vector<std::uint8_t> beyond;
  double mean_candidates = 0.0;  // the mean number of points in the 3x3x3 cells around a point
  std::size_t max_candidates = 0;
};

CellRuns cell_runs(const UniformGrid& grid) {
  CellRuns out;
  const std::vector<UniformGrid::Cell>& cells = grid.cells();
  const std::size_t n = grid.size();
  // The first cell of every row (y, z), key y + dim_y z: row_cell[key] .. row_cell[key + 1].
  const std::size_t dim_y = static_cast<std::size_t>(grid.dim(1)), rows = dim_y * static_cast<std::size_t>(grid.dim(2));
  std::vector<std::uint32_t> row_cell(rows + 1, static_cast<std::uint32_t>(cells.size()));
  for (std::size_t c = cells.size(); c-- > 0;)
    row_cell[static_cast<std::size_t>(cells[c].c[1]) + dim_y * static_cast<std::size_t>(cells[c].c[2])] =
        static_cast<std::uint32_t>(c);
  for (std::size_t r = rows; r-- > 0;) row_cell[r] = std::min(row_cell[r], row_cell[r + 1]);
  out.first.reserve(cells.size() + 1);
  out.runs.reserve(9 * cells.size());
  out.beyond.reserve(9 * cells.size());
  double total = 0.0;
  std::uint32_t lo[9], hi[9], row_end[9];  // cells
  for (std::size_t c = 0; c < cells.size(); ++c) {
    const UniformGrid::Cell& cell = cells[c];
    if (c == 0 || cell.c[1] != cells[c - 1].c[1] || cell.c[2] != cells[c - 1].c[2]) {
      int r = 0;
      for (std::int64_t dz = -1; dz <= 1; ++dz)
        for (std::int64_t dy = -1; dy <= 1; ++dy, ++r) {
          const std::int64_t y = cell.c[1] + dy, z = cell.c[2] + dz;
          if (y < 0 || y >= grid.dim(1) || z < 0 || z >= grid.dim(2)) {
            lo[r] = hi[r] = row_end[r] = 0;
            continue;
          }
          const std::size_t key = static_cast<std::size_t>(y) + dim_y * static_cast<std::size_t>(z);
          lo[r] = hi[r] = row_cell[key];
          row_end[r] = row_cell[key + 1];
        }
    }
    out.first.push_back(static_cast<std::uint32_t>(out.runs.size()));
    std::size_t m = 0;
    for (int r = 0; r < 9; ++r) {
      while (lo[r] < row_end[r] && cells[lo[r]].c[0] < cell.c[0] - 1) ++lo[r];
      if (hi[r] < lo[r]) hi[r] = lo[r];
      while (hi[r] < row_end[r] && cells[hi[r]].c[0] <= cell.c[0] + 1) ++hi[r];
      if (lo[r] < hi[r]) {
        const std::uint32_t b = cells[lo[r]].begin, e = cells[hi[r] - 1].end;
        out.runs.emplace_back(b, e);
        const int dy = r % 3 - 1, dz = r / 3 - 1;
        out.beyond.push_back(static_cast<std::uint8_t>((dy < 0 ? 1 : 0) | (dy > 0 ? 2 : 0) | (dz < 0 ? 4 : 0) |
                                                       (dz > 0 ? 8 : 0)));
        m += e - b;
      }
    }
    out.max_candidates = std::max(out.max_candidates, m);
    total += static_cast<double>(m) * static_cast<double>(cell.end - cell.begin);
  }
  out.first.push_back(static_cast<std::uint32_t>(out.runs.size()));
  out.mean_candidates = n > 0 ? total / static_cast<double>(n) : 0.0;
  return out;
}

// A grid for k-nearest queries: cubic cells sized so that the 3x3x3 cells around a point hold
// about `target` points. Starts from the bounding box's volume per point and corrects for a
// surface (the count grows as the edge squared), which is what a LiDAR frame is. The sizing
// rounds of a larger cloud run on every s-th point (the count around a point shrinks by s), so
// the grid of the whole cloud is built once; the grid only sets the speed, never a result.
UniformGrid knn_grid(CloudView cloud, double target) {
  const std::size_t n = cloud.size;
  double lo[3], hi[3];
  for (int a = 0; a < 3; ++a) lo[a] = hi[a] = cloud.coord(0, a);
  for (std::size_t i = 1; i < n; ++i)
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], cloud.coord(i, a));
      hi[a] = std::max(hi[a], cloud.coord(i, a));
    }
  double extent = 0.0;
  for (int a = 0; a < 3; ++a) extent = std::max(extent, hi[a] - lo[a]);
  if (!(extent > 0.0)) {
    const double one[3] = {1.0, 1.0, 1.0};
    return UniformGrid(cloud, one);
  }
  double volume = 1.0;
  for (int a = 0; a < 3; ++a) volume *= std::max(hi[a] - lo[a], 1e-3 * extent);
  double edge = std::cbrt(volume / static_cast<double>(n) * target / 27.0);
  const std::size_t stride = std::max<std::size_t>(1, n / 256);
  std::vector<double> sample;
  CloudView trial = cloud;
  if (stride > 1) {
    sample.reserve(3 * (n / stride + 1));
    for (std::size_t i = 0; i < n; i += stride) sample.insert(sample.end(), cloud.point(i), cloud.point(i) + 3);
    trial = CloudView{sample.data(), sample.size() / 3};
  }
  const double share = static_cast<double>(n) / static_cast<double>(trial.size);
  for (int round = 0;; ++round) {
    const double reach[3] = {edge, edge, edge};
    UniformGrid grid(trial, reach);
    bool done = false;
    if (!grid.usable()) {
      done = round >= 8;
      if (!done) edge *= 4.0;
    } else if (!grid.dense()) {
      done = true;  // refused by the caller: no use refining it
    } else {
      const double ratio = target / (share * cell_runs(grid).mean_candidates);
      done = round >= 3 || (ratio > 0.7 && ratio < 1.4);
      if (!done) edge *= std::min(4.0, std::max(0.25, std::sqrt(ratio)));
    }
    if (done && stride == 1) return grid;
    if (done) break;
  }
  // The whole cloud's extent may need coarser cells. A large cloud's sample (one point in
  // hundreds) can be far off, so there the estimate is checked on the whole cloud (at 100k points
  // it made the cells several times too small); a small one's check would cost more than it saves.
  for (int round = 0, checks = n >= 32768 ? 0 : 2;; ++round) {
    const double reach[3] = {edge, edge, edge};
    UniformGrid grid(cloud, reach);
    if (!grid.usable()) {
      if (round >= 8) return grid;
      edge *= 4.0;
      continue;
    }
    if (!grid.dense() || checks >= 2) return grid;
    const double ratio = target / cell_runs(grid).mean_candidates;
    if (ratio > 0.7 && ratio < 1.4) return grid;
    edge *= std::min(4.0, std::max(0.25, std::sqrt(ratio)));
    ++checks;
  }
}

// The squared distances from q to the points of the runs, in run order, into d2 (m of them),
// and those <= limit, in the same order, into near; returns how many those are. Each distance
// is ((dx dx + dy dy) + dz dz) with the same roundings as the scalar loop (no fused
// multiply-adds), so the values are bit for bit the scalar ones.
#if SPRINTBLUR_X86_KERNELS
__attribute__((target("avx512f"))) std::size_t distances_within_avx512(
    const double* X, const double* Y, const double* Z, const std::pair<std::uint32_t, std::uint32_t>* runs,
    std::size_t run_count, const double q[3], double limit, double* d2, double* near, std::size_t& m) {
  const __m512d qx = _mm512_set1_pd(q[0]), qy = _mm512_set1_pd(q[1]), qz = _mm512_set1_pd(q[2]);
  const __m512d lim = _mm512_set1_pd(limit);
  std::size_t total = 0, kept = 0;
  for (std::size_t r = 0; r < run_count; ++r) {
    const std::uint32_t b = runs[r].first, len = runs[r].second - runs[r].first;
    for (std::uint32_t j = 0; j < len; j += 8) {
      const std::uint32_t rest = len - j;
      const __mmask8 lanes = rest >= 8 ? static_cast<__mmask8>(0xFF) : static_cast<__mmask8>((1u << rest) - 1u);
      const __m512d dx = _mm512_sub_pd(_mm512_maskz_loadu_pd(lanes, X + b + j), qx);
      const __m512d dy = _mm512_sub_pd(_mm512_maskz_loadu_pd(lanes, Y + b + j), qy);
      const __m512d dz = _mm512_sub_pd(_mm512_maskz_loadu_pd(lanes, Z + b + j), qz);
      const __m512d d = _mm512_add_pd(_mm512_add_pd(_mm512_mul_pd(dx, dx), _mm512_mul_pd(dy, dy)), _mm512_mul_pd(dz, dz));
      _mm512_mask_storeu_pd(d2 + total + j, lanes, d);
      const __mmask8 in = _mm512_mask_cmp_pd_mask(lanes, d, lim, _CMP_LE_OQ);
      _mm512_mask_compressstoreu_pd(near + kept, in, d);
      kept += static_cast<std::size_t>(__builtin_popcount(static_cast<unsigned>(in)));
    }
    total += len;
  }
  m = total;
  return kept;
}

// The values of v[0, m) that are <= limit, in order, into out; returns how many.
__attribute__((target("avx512f"))) std::size_t compress_avx512(const double* v, std::size_t m, double limit,
                                                               double* out) {
  const __m512d lim = _mm512_set1_pd(limit);
  std::size_t kept = 0;
  for (std::size_t j = 0; j < m; j += 8) {
    const std::size_t rest = m - j;
    const __mmask8 lanes = rest >= 8 ? static_cast<__mmask8>(0xFF) : static_cast<__mmask8>((1u << rest) - 1u);
    const __m512d d = _mm512_maskz_loadu_pd(lanes, v + j);
    const __mmask8 in = _mm512_mask_cmp_pd_mask(lanes, d, lim, _CMP_LE_OQ);
    _mm512_mask_compressstoreu_pd(out + kept, in, d);
    kept += static_cast<std::size_t>(__builtin_popcount(static_cast<unsigned>(in)));
  }
  return kept;
}

// The m <= 16 values of v sorted ascending into out (16 entries; beyond m, inf), without a
// branch: each value's rank is the count of smaller ones plus the equal ones before it (a
// permutation of 0..15), and each value is stored at its rank.
__attribute__((target("avx512f"))) void sort16_avx512(const double* v, std::size_t m, double* out) {
  const __m512d inf = _mm512_set1_pd(std::numeric_limits<double>::infinity());
  const __mmask8 la = m >= 8 ? static_cast<__mmask8>(0xFF) : static_cast<__mmask8>((1u << m) - 1u);
  const __mmask8 lb = m >= 16 ? static_cast<__mmask8>(0xFF)
                              : (m > 8 ? static_cast<__mmask8>((1u << (m - 8)) - 1u) : static_cast<__mmask8>(0));
  const __m512d a = _mm512_mask_loadu_pd(inf, la, v);
  const __m512d b = _mm512_mask_loadu_pd(inf, lb, v + 8);
  alignas(64) double all[16];
  _mm512_store_pd(all, a);
  _mm512_store_pd(all + 8, b);
  const __m512i one = _mm512_set1_epi64(1);
  __m512i ra = _mm512_setzero_si512(), rb = _mm512_setzero_si512();
  for (unsigned j = 0; j < 16; ++j) {
    const __m512d x = _mm512_set1_pd(all[j]);
    // Lanes after j: ties with value j count for them.
    const __mmask8 after_a = j < 8 ? static_cast<__mmask8>(0xFFu << (j + 1)) : static_cast<__mmask8>(0);
    const __mmask8 after_b = j < 8 ? static_cast<__mmask8>(0xFF) : static_cast<__mmask8>(0xFFu << (j - 7));
    const __mmask8 ma = _mm512_cmp_pd_mask(x, a, _CMP_LT_OQ) | (_mm512_cmp_pd_mask(x, a, _CMP_EQ_OQ) & after_a);
    const __mmask8 mb = _mm512_cmp_pd_mask(x, b, _CMP_LT_OQ) | (_mm512_cmp_pd_mask(x, b, _CMP_EQ_OQ) & after_b);
    ra = _mm512_mask_add_epi64(ra, ma, ra, one);
    rb = _mm512_mask_add_epi64(rb, mb, rb, one);
  }
  _mm512_i64scatter_pd(out, ra, a, 8);
  _mm512_i64scatter_pd(out, rb, b, 8);
}

// AVX2 has no compress store: the lanes <= limit are moved to the front by a permutation looked
// up from the comparison's four bits, all four lanes are stored and the count advances by the
// kept ones (so the output needs 4 entries of slack).
struct Compress4 {
  std::int32_t perm[16][8];
  std::uint8_t count[16];
};
constexpr Compress4 make_compress4() {
  Compress4 t{};
  for (unsigned mask = 0; mask < 16; ++mask) {
    unsigned k = 0;
    for (unsigned lane = 0; lane < 4; ++lane)
      if (mask & (1u << lane)) {
        t.perm[mask][2 * k] = static_cast<std::int32_t>(2 * lane);
        t.perm[mask][2 * k + 1] = static_cast<std::int32_t>(2 * lane + 1);
        ++k;
      }
    t.count[mask] = static_cast<std::uint8_t>(k);
  }
  return t;
}
constexpr Compress4 kCompress4 = make_compress4();

// The first `rest` of four lanes (rest 0..4), as a maskload mask.
__attribute__((target("avx2"))) inline __m256i first_lanes(std::uint32_t rest) {
  return _mm256_cmpgt_epi64(_mm256_set1_epi64x(static_cast<long long>(rest)), _mm256_setr_epi64x(0, 1, 2, 3));
}

__attribute__((target("avx2"))) inline std::size_t compress_store4(__m256d d, unsigned in, double* out) {
  const __m256i perm = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(kCompress4.perm[in]));
  _mm256_storeu_pd(out, _mm256_castps_pd(_mm256_permutevar8x32_ps(_mm256_castpd_ps(d), perm)));
  return kCompress4.count[in];
}

// As distances_within_avx512, four at a time; d2 and near need 4 entries of slack. The last four
// lanes of a run read on past it (masked off after) unless that would pass the n points, and d2
// is written only where `all` asks for it.
__attribute__((target("avx2"))) std::size_t distances_within_avx2(
    const double* X, const double* Y, const double* Z, std::size_t n,
    const std::pair<std::uint32_t, std::uint32_t>* runs, std::size_t run_count, const double q[3], double limit,
    bool all, double* d2, double* near, std::size_t& m) {
  const __m256d qx = _mm256_set1_pd(q[0]), qy = _mm256_set1_pd(q[1]), qz = _mm256_set1_pd(q[2]);
  const __m256d lim = _mm256_set1_pd(limit);
  std::size_t total = 0, kept = 0;
  for (std::size_t r = 0; r < run_count; ++r) {
    const std::uint32_t b = runs[r].first, len = runs[r].second - runs[r].first;
    const double *xs = X + b, *ys = Y + b, *zs = Z + b;
    double* o = d2 + total;
    std::uint32_t j = 0;
    for (; j + 4 <= len; j += 4) {
      const __m256d dx = _mm256_sub_pd(_mm256_loadu_pd(xs + j), qx);
      const __m256d dy = _mm256_sub_pd(_mm256_loadu_pd(ys + j), qy);
      const __m256d dz = _mm256_sub_pd(_mm256_loadu_pd(zs + j), qz);
      const __m256d d = _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)), _mm256_mul_pd(dz, dz));
      if (all) _mm256_storeu_pd(o + j, d);
      const unsigned in = static_cast<unsigned>(_mm256_movemask_pd(_mm256_cmp_pd(d, lim, _CMP_LE_OQ)));
      kept += compress_store4(d, in, near + kept);
    }
    if (j < len) {
      const std::uint32_t rest = len - j;
      __m256d x, y, z;
      if (b + j + 4 <= n) {
        x = _mm256_loadu_pd(xs + j);
        y = _mm256_loadu_pd(ys + j);
        z = _mm256_loadu_pd(zs + j);
      } else {
        const __m256i lanes = first_lanes(rest);
        x = _mm256_maskload_pd(xs + j, lanes);
        y = _mm256_maskload_pd(ys + j, lanes);
        z = _mm256_maskload_pd(zs + j, lanes);
      }
      const __m256d dx = _mm256_sub_pd(x, qx), dy = _mm256_sub_pd(y, qy), dz = _mm256_sub_pd(z, qz);
      const __m256d d = _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)), _mm256_mul_pd(dz, dz));
      if (all) _mm256_storeu_pd(o + j, d);  // the lanes past the run are overwritten or unused
      const unsigned in =
          static_cast<unsigned>(_mm256_movemask_pd(_mm256_cmp_pd(d, lim, _CMP_LE_OQ))) & ((1u << rest) - 1u);
      kept += compress_store4(d, in, near + kept);
    }
    total += len;
  }
  m = total;
  return kept;
}

// As compress_avx512; out needs 4 entries of slack.
__attribute__((target("avx2"))) std::size_t compress_avx2(const double* v, std::size_t m, double limit,
                                                          double* out) {
  const __m256d lim = _mm256_set1_pd(limit);
  std::size_t kept = 0, j = 0;
  for (; j + 4 <= m; j += 4) {
    const __m256d d = _mm256_loadu_pd(v + j);
    const unsigned in = static_cast<unsigned>(_mm256_movemask_pd(_mm256_cmp_pd(d, lim, _CMP_LE_OQ)));
    kept += compress_store4(d, in, out + kept);
  }
  if (j < m) {
    const std::uint32_t rest = static_cast<std::uint32_t>(m - j);
    const __m256d d = _mm256_maskload_pd(v + j, first_lanes(rest));
    const unsigned in =
        static_cast<unsigned>(_mm256_movemask_pd(_mm256_cmp_pd(d, lim, _CMP_LE_OQ))) & ((1u << rest) - 1u);
    kept += compress_store4(d, in, out + kept);
  }
  return kept;
}

// The ranks of the lanes of a[] against values 4 JV .. 4 JV + 3 (those below m): rank of p =
// #{j < p: v_j <= v_p} + #{j > p: v_j < v_p}, the same permutation as sort16_avx512's.
template <unsigned JV>
__attribute__((target("avx2"))) inline void rank_against(const __m256d a[4], __m256i c[4], const double* all,
                                                         std::size_t m) {
  for (unsigned l = 0; l < 4 && 4 * JV + l < m; ++l) {
    const __m256d x = _mm256_set1_pd(all[4 * JV + l]);
    for (unsigned i = 0; i < 4; ++i) {
      __m256d hit;
      if (i < JV) {
        hit = _mm256_cmp_pd(x, a[i], _CMP_LT_OQ);
      } else if (i > JV) {
        hit = _mm256_cmp_pd(x, a[i], _CMP_LE_OQ);
      } else {  // lanes after l: <=, the others (l itself included) <
        const __m256d after = _mm256_castsi256_pd(
            _mm256_cmpgt_epi64(_mm256_setr_epi64x(0, 1, 2, 3), _mm256_set1_epi64x(static_cast<long long>(l))));
        hit = _mm256_blendv_pd(_mm256_cmp_pd(x, a[i], _CMP_LT_OQ), _mm256_cmp_pd(x, a[i], _CMP_LE_OQ), after);
      }
      c[i] = _mm256_sub_epi64(c[i], _mm256_castpd_si256(hit));
    }
  }
}

// As sort16_avx512, the ranks counted in vectors; out[0, m) is written.
__attribute__((target("avx2"))) void sort16_avx2(const double* v, std::size_t m, double* out) {
  alignas(32) double all[16];
  const double inf = std::numeric_limits<double>::infinity();
  for (std::size_t j = 0; j < 16; ++j) all[j] = j < m ? v[j] : inf;
  const __m256d a[4] = {_mm256_load_pd(all), _mm256_load_pd(all + 4), _mm256_load_pd(all + 8),
                        _mm256_load_pd(all + 12)};
  __m256i c[4] = {_mm256_setzero_si256(), _mm256_setzero_si256(), _mm256_setzero_si256(), _mm256_setzero_si256()};
  rank_against<0>(a, c, all, m);
  rank_against<1>(a, c, all, m);
  rank_against<2>(a, c, all, m);
  rank_against<3>(a, c, all, m);
  alignas(32) std::int64_t rank[16];
  for (int i = 0; i < 4; ++i) _mm256_store_si256(reinterpret_cast<__m256i*>(rank + 4 * i), c[i]);
  for (std::size_t p = 0; p < m; ++p) out[rank[p]] = all[p];
}
#else
void sort16_avx512(const double*, std::size_t, double*) {}
std::size_t compress_avx512(const double*, std::size_t, double, double*) { return 0; }
std::size_t distances_within_avx512(const double*, const double*, const double*,
                                    const std::pair<std::uint32_t, std::uint32_t>*, std::size_t, const double*,
                                    double, double*, double*, std::size_t& m) {
  m = 0;
  return 0;  // never called: active_kernels() is Scalar
}
void sort16_avx2(const double*, std::size_t, double*) {}
std::size_t compress_avx2(const double*, std::size_t, double, double*) { return 0; }
std::size_t distances_within_avx2(const double*, const double*, const double*, std::size_t,
                                  const std::pair<std::uint32_t, std::uint32_t>*, std::size_t, const double*,
                                  double, bool, double*, double*, std::size_t& m) {
  m = 0;
  return 0;
}
#endif

#if SPRINTBLUR_X86_KERNELS
// The square roots of v[b, e) summed in order (as the scalar loop: sqrt rounds exactly, so four at
// a time gives the same values).
__attribute__((target("avx2"))) double sum_sqrt_avx2(const double* v, std::size_t b, std::size_t e) {
  alignas(32) double r[4];
  double sum = 0.0;
  for (std::size_t j = b; j < e; j += 4) {
    const std::uint32_t rest = static_cast<std::uint32_t>(std::min<std::size_t>(4, e - j));
    _mm256_store_pd(r, _mm256_sqrt_pd(_mm256_maskload_pd(v + j, first_lanes(rest))));
    for (std::uint32_t l = 0; l < rest; ++l) sum += r[l];
  }
  return sum;
}
#else
double sum_sqrt_avx2(const double*, std::size_t, std::size_t) { return 0.0; }
#endif

// The k nearest of every point from the cells around it, batched by cell: the runs of positions
// of the 3x3x3 cells around each cell are found once for all of its points. For a point, every
// distance to those candidates is computed in one pass; the candidates closer than the point's
// clearance (its distance to the outside of the 3x3x3 cells, a hair on the safe side of every
// rounding) are kept without a branch, first only those within a guess from the previous point
// (cheaper to pick from) if k of them are; when at least k are kept, the k nearest of the whole
// cloud are among them and are picked by insertion into a sorted array. Otherwise (a sparse
// neighbourhood) the point's cells are widened once to 5x5x5, and a point whose k-th distance is
// still beyond their clearance is looked up in a kd-tree, built only when there is one.
// The k smallest distances are then the kd-tree's, bit for bit.
// With AVX2 or AVX-512F, the distances and the first filter run four or eight at a time, the kept
// values are cut down to a tighter bound while k of them lie within it, and up to 16 of them are
// sorted by rank without a branch; the values and their order are the scalar path's.
// Returns false when no grid can be built (the caller uses the kd-tree).
bool grid_mean_knn_distances(CloudView cloud, std::size_t neighbours, bool skip_self, std::size_t divisor,
                             int threads, std::vector<double>& out) {
  const std::size_t n = cloud.size;
  // Cells with about 16 k points in the 3x3x3 around each point: large enough that almost every
  // point's k nearest lie within its clearance (measured on runner frames: 12-16 k is fastest).
  const double target = 16.0 * static_cast<double>(neighbours);
  const UniformGrid grid = knn_grid(cloud, target);
  // A scene far larger than its cells (rows found by binary search) is the kd-tree's case.
  if (!grid.usable() || !grid.dense()) return false;
  const CellRuns around = cell_runs(grid);
  // Points piled up far beyond the rest (many duplicates, say) would make the cells around them
  // hold most of the cloud: the kd-tree stays O(n log n) there.
  if (around.mean_candidates > 4.0 * target) return false;
  out.assign(n, 0.0);
  const double* X = grid.x();
  const double* Y = grid.y();
  const double* Z = grid.z();
  const std::vector<std::uint32_t>& order = grid.order();
  const std::vector<UniformGrid::Cell>& cells = grid.cells();
  const double inf = std::numeric_limits<double>::infinity();
  // A guess for the next point's squared k-th distance: 1.5 times the last one.
  const double guess_factor = 1.5;
  double margin[3];
  for (int a = 0; a < 3; ++a) margin[a] = 1e-9 * grid.cell_size(a) + 1e-12 * grid.extent();
  const double margin_max = std::max(margin[0], std::max(margin[1], margin[2]));
  const Kernels kernels = active_kernels();
  const bool wide_simd = kernels == Kernels::Avx512, avx2 = kernels == Kernels::Avx2;
  const bool vector = wide_simd || avx2;
  std::vector<std::size_t> far_points;
  std::mutex far_mutex;
  parallel_for(cells.size(), n >= 4096 ? threads : 1, 64, [&](std::size_t begin, std::size_t end) {
    std::vector<std::size_t> far;
    // (4 entries of slack for the AVX2 stores)
    std::vector<double> best(neighbours), d2(around.max_candidates + 4), near(around.max_candidates + 4),
        tighter(around.max_candidates + 4);
    double sorted16[16];
    std::vector<std::pair<std::uint32_t, std::uint32_t>> wide;
    auto gather_wide = [&](const UniformGrid::Cell& cell) {
      wide.clear();
      std::size_t m = 0;
      for (std::int64_t dz = -2; dz <= 2; ++dz)
        for (std::int64_t dy = -2; dy <= 2; ++dy) {
          const auto r = grid.row(cell.c[0] - 2, cell.c[0] + 2, cell.c[1] + dy, cell.c[2] + dz);
          if (r.first < r.second) {
            wide.push_back(r);
            m += r.second - r.first;
          }
        }
      if (d2.size() < m) d2.resize(m);
      return m;
    };
    // The distance from q to the outside of the (2R + 1)^3 cells around its own, less a margin
    // for rounding; inf where those cells reach past the grid on every side.
    auto clearance = [&](const UniformGrid::Cell& cell, std::int64_t R, const double* q) {
      double gap = inf;
      for (int a = 0; a < 3; ++a) {
        const double c = grid.cell_size(a), t = q[a] - grid.origin(a);
        if (cell.c[a] - R > 0) gap = std::min(gap, t - static_cast<double>(cell.c[a] - R) * c);
        if (cell.c[a] + R < grid.dim(a) - 1) gap = std::min(gap, static_cast<double>(cell.c[a] + R + 1) * c - t);
      }
      if (gap == inf) return gap;
      return std::max(0.0, gap * (1.0 - 1e-9) - margin_max);
    };
    // The distances from q to the candidates, into d2; the count of them.
    auto distances = [&](const double* q, const std::pair<std::uint32_t, std::uint32_t>* from, std::size_t count) {
      const double qx = q[0], qy = q[1], qz = q[2];
      std::size_t m = 0;
      for (std::size_t r = 0; r < count; ++r) {
        const auto& run = from[r];
        const double* xs = X + run.first;
        const double* ys = Y + run.first;
        const double* zs = Z + run.first;
        double* o = d2.data() + m;
        const std::uint32_t len = run.second - run.first;
        for (std::uint32_t j = 0; j < len; ++j) {
          const double dx = xs[j] - qx, dy = ys[j] - qy, dz = zs[j] - qz;
          o[j] = dx * dx + dy * dy + dz * dz;
        }
        m += len;
      }
      return m;
    };
    // The k smallest of v[0, m), sorted, into best; returns how many.
    auto select = [&](const double* v, std::size_t m) {
      std::size_t count = 0;
      double worst = inf;
      for (std::size_t j = 0; j < m; ++j) {
        const double d = v[j];
        if (!(d < worst)) continue;
        std::size_t pos = count < neighbours ? count++ : neighbours - 1;
        while (pos > 0 && best[pos - 1] > d) {
          best[pos] = best[pos - 1];
          --pos;
        }
        best[pos] = d;
        if (count == neighbours) worst = best[neighbours - 1];
      }
      return count;
    };
    // The values of v[0, m) that are <= limit, in order, into out; returns how many.
    auto compress = [&](const double* v, std::size_t m, double limit, double* o) {
      if (wide_simd) return compress_avx512(v, m, limit, o);
      if (avx2) return compress_avx2(v, m, limit, o);
      std::size_t kept = 0;
      for (std::size_t j = 0; j < m; ++j) {
        o[kept] = v[j];
        kept += v[j] <= limit ? 1 : 0;
      }
      return kept;
    };
    // The distances from q to the candidates of the runs whose rows can hold a point within
    // `bound`, into d2 (m of them; all of them only where `all` asks), and those <= bound into
    // near; returns how many those are. A
    // row past a face of the point's own cell is left out where the gap to that face (on the safe
    // side of every rounding, as the clearance) squared is beyond the bound: none of its points
    // could pass.
    std::pair<std::uint32_t, std::uint32_t> use[9];
    auto within = [&](const std::pair<std::uint32_t, std::uint32_t>* runs, const std::uint8_t* beyond,
                      std::size_t run_count, const double* q, const double* face2, double bound, bool all,
                      std::size_t& m) {
      const unsigned out = (face2[0] > bound ? 1u : 0u) | (face2[1] > bound ? 2u : 0u) |
                           (face2[2] > bound ? 4u : 0u) | (face2[3] > bound ? 8u : 0u);
      std::size_t u = 0;
      for (std::size_t r = 0; r < run_count; ++r) {
        use[u] = runs[r];
        u += (beyond[r] & out) == 0 ? 1 : 0;
      }
      if (wide_simd) return distances_within_avx512(X, Y, Z, use, u, q, bound, d2.data(), near.data(), m);
      if (avx2) return distances_within_avx2(X, Y, Z, n, use, u, q, bound, all, d2.data(), near.data(), m);
      m = distances(q, use, u);
      return compress(d2.data(), m, bound, near.data());
    };
    double guess = inf;  // carried along: consecutive cells are neighbours along x
    for (std::size_t c = begin; c < end; ++c) {
      const UniformGrid::Cell& cell = cells[c];
      const std::pair<std::uint32_t, std::uint32_t>* runs = around.runs.data() + around.first[c];
      const std::uint8_t* beyond = around.beyond.data() + around.first[c];
      const std::size_t run_count = around.first[c + 1] - around.first[c];
      for (std::uint32_t p = cell.begin; p < cell.end; ++p) {
        const double q[3] = {X[p], Y[p], Z[p]};
        const double clear = clearance(cell, 1, q);
        // The squared gaps to the faces of the own cell across y and z (as the clearance's).
        double face2[4];
        for (int a = 1; a <= 2; ++a) {
          const double c = grid.cell_size(a), t = q[a] - grid.origin(a);
          const double below = std::max(0.0, (t - static_cast<double>(cell.c[a]) * c) * (1.0 - 1e-9) - margin_max);
          const double above =
              std::max(0.0, (static_cast<double>(cell.c[a] + 1) * c - t) * (1.0 - 1e-9) - margin_max);
          face2[2 * a - 2] = below * below;
          face2[2 * a - 1] = above * above;
        }
        std::size_t found = 0;
        // First within a guess from the last point of the cell (nearby, so a similar k-th
        // distance), then within the clearance itself.
        const double certain = clear * clear;
        const double first = std::min(certain, guess);
        std::size_t m = 0;
        // (Where the cells around reach past the grid on every side, every point of them is a
        // candidate: all distances kept, no row left out.)
        const bool everything = clear == inf;
        std::size_t kept = within(runs, beyond, run_count, q, face2, everything ? inf : first, everything, m);
        const double* sorted = best.data();
        if (clear == inf) {
          found = select(d2.data(), m);
        } else {
          double bound = first;
          // Below `low` lie fewer than k of them (low_count).
          double low = 0.0;
          std::size_t low_count = 0;
          if (kept < neighbours && first != certain) {
            low = first;
            low_count = kept;
            kept = within(runs, beyond, run_count, q, face2, certain, false, m);
            bound = certain;
          }
          if (kept >= neighbours) {
            double* pick = near.data();
            double* spare = tighter.data();
            // Fewer values to pick from where k of them lie within a tighter bound: on a surface
            // the count within a bound grows about as the bound (a squared distance), so the
            // cut is interpolated between the counts known, aiming at the middle of k..16.
            if (vector && neighbours <= 16) {
              const double aim = 0.5 * static_cast<double>(neighbours + 16);
              for (int tries = 0; tries < 4 && kept > 16; ++tries) {
                const double share = (aim - static_cast<double>(low_count)) / static_cast<double>(kept - low_count);
                const double cut = low + (bound - low) * share;
                const std::size_t c2 = compress(pick, kept, cut, spare);
                if (c2 >= neighbours) {
                  std::swap(pick, spare);
                  kept = c2;
                  bound = cut;
                } else {
                  low = cut;
                  low_count = c2;
                }
              }
            }
            if (vector && kept <= 16) {
              if (wide_simd) sort16_avx512(pick, kept, sorted16);
              else sort16_avx2(pick, kept, sorted16);
              sorted = sorted16;
              found = neighbours;
            } else {
              found = select(pick, kept);
            }
          } else {
            // Once the 5x5x5 cells; a point still further from its k-th neighbour (an outlier,
            // far from the rest) is left to the kd-tree, which does not grow with the distance.
            const std::size_t mw = gather_wide(cell);
            distances(q, wide.data(), wide.size());
            found = select(d2.data(), mw);
            const double gap = clearance(cell, 2, q);
            if (!(gap == inf || (found == neighbours && best[neighbours - 1] <= gap * gap))) {
              far.push_back(order[p]);
              continue;
            }
          }
        }
        if (found == neighbours) guess = guess_factor * sorted[neighbours - 1];
        const std::size_t from = skip_self ? 1 : 0;
        double sum = 0.0;
        if (avx2 && found > from) {
          sum = sum_sqrt_avx2(sorted, from, found);
        } else {
          for (std::size_t j = from; j < found; ++j) sum += std::sqrt(sorted[j]);
        }
        out[order[p]] = sum / static_cast<double>(divisor);
      }
    }
    std::lock_guard<std::mutex> lock(far_mutex);
    far_points.insert(far_points.end(), far.begin(), far.end());
  });
  if (!far_points.empty()) {
    const NeighborIndex index(cloud);
    std::sort(far_points.begin(), far_points.end());  // (the order does not change any result)
    parallel_for(far_points.size(), far_points.size() >= 256 ? threads : 1, 128,
                 [&](std::size_t begin, std::size_t end) {
                   std::vector<std::size_t> idx(neighbours);
                   std::vector<double> dist(neighbours);
                   for (std::size_t f = begin; f < end; ++f) {
                     const std::size_t i = far_points[f];
                     const std::size_t found = index.knn(cloud.point(i), neighbours, idx.data(), dist.data());
                     double sum = 0.0;
                     for (std::size_t j = skip_self ? 1 : 0; j < found; ++j) sum += std::sqrt(dist[j]);
                     out[i] = sum / static_cast<double>(divisor);
                   }
                 });
  }
  return true;
}

void check_sor_args(int k, double std_ratio, int threads) {
  if (!std::isfinite(std_ratio))
    throw std::invalid_argument("std_ratio must be finite, got " + std::to_string(std_ratio));
  if (k < 1) throw std::invalid_argument("k must be at least 1, got " + std::to_string(k));
  check_threads(threads);
}

void check_sor_size(std::size_t n, std::size_t kk, SorDefinition definition) {
  if (definition == SorDefinition::Pcl) {
    if (kk + 1 > n)
      throw std::invalid_argument("k = " + std::to_string(kk) + " needs at least " + std::to_string(kk + 1) +
                                  " points (k neighbours besides the point), the cloud has " + std::to_string(n));
  } else if (kk > n || n < 2) {
    throw std::invalid_argument("k = " + std::to_string(kk) + " (the point itself included) needs at least " +
                                std::to_string(std::max<std::size_t>(kk, 2)) + " points, the cloud has " +
                                std::to_string(n));
  }
}

// Threshold and mask from the mean distances.
void finish(SorResult& result, double std_ratio, SorDefinition definition) {
  const std::size_t n = result.mean_distance.size();
  const double count = static_cast<double>(n);
  result.keep.resize(n);
  if (definition == SorDefinition::Pcl) {
    double sum = 0.0, sq_sum = 0.0;
    for (double m : result.mean_distance) {
      sum += m;
      sq_sum += m * m;
    }
    const double mean = sum / count;
    const double variance = std::max(0.0, (sq_sum - sum * sum / count) / (count - 1.0));
    result.threshold = mean + std_ratio * std::sqrt(variance);
    for (std::size_t i = 0; i < n; ++i) result.keep[i] = result.mean_distance[i] <= result.threshold ? 1 : 0;
    return;
  }
  // As Open3D: points whose mean is 0 (exact duplicates, or k = 1) count in the divisor but
  // not in the sums, and are never kept.
  double sum = 0.0;
  for (double m : result.mean_distance)
    if (m > 0.0) sum += m;
  const double mean = sum / count;
  double sq_sum = 0.0;
  for (double m : result.mean_distance)
    if (m > 0.0) sq_sum += (m - mean) * (m - mean);
  result.threshold = mean + std_ratio * std::sqrt(sq_sum / (count - 1.0));
  for (std::size_t i = 0; i < n; ++i) {
    const double m = result.mean_distance[i];
    result.keep[i] = (m > 0.0 && m < result.threshold) ? 1 : 0;
  }
}

}  // namespace

void check_sor_arguments(std::size_t n, int k, double std_ratio, SorDefinition definition) {
  check_sor_args(k, std_ratio, 1);
  check_sor_size(n, static_cast<std::size_t>(k), definition);
}

SorResult statistical_outlier_removal(CloudView cloud, int k, double std_ratio, SorDefinition definition,
                                      int threads) {
  check_sor_args(k, std_ratio, threads);
  check_coordinates(cloud.data, cloud.size, "points");
  SorResult result;
  const std::size_t n = cloud.size;
  if (n == 0) return result;
  const std::size_t kk = static_cast<std::size_t>(k);
  check_sor_size(n, kk, definition);
  const bool pcl = definition == SorDefinition::Pcl;
  const std::size_t neighbours = pcl ? kk + 1 : kk;
  // The grid is faster for the k of the paper and its neighbourhood (k = 10, 11 points with the
  // point itself: 1.2-1.4x on runner frames); for a much smaller or larger k the kd-tree is.
  const bool grid_pays = neighbours >= 8 && neighbours <= 20;
  if (!grid_pays || !grid_mean_knn_distances(cloud, neighbours, pcl, kk, threads, result.mean_distance)) {
    const NeighborIndex index(cloud);
    return statistical_outlier_removal(index, k, std_ratio, definition, threads);
  }
  finish(result, std_ratio, definition);
  return result;
}

SorResult statistical_outlier_removal(const NeighborIndex& index, int k, double std_ratio,
                                      SorDefinition definition, int threads) {
  check_sor_args(k, std_ratio, threads);
  SorResult result;
  const std::size_t n = index.size();
  if (n == 0) return result;
  const std::size_t kk = static_cast<std::size_t>(k);
  check_sor_size(n, kk, definition);
  const bool pcl = definition == SorDefinition::Pcl;
  mean_knn_distances(index, pcl ? kk + 1 : kk, pcl, kk, threads, result.mean_distance);
  finish(result, std_ratio, definition);
  return result;
}

}  // namespace sprintblur
