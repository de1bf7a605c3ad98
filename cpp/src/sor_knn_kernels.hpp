#pragma once
// The SIMD kernels of the grid kNN (sor_grid_knn.cpp): squared distances and the first filter,
// compress, the small sort and the square-root sums, with AVX2 or AVX-512F where the CPU has them
// (picked at run time, cpu_features.hpp); every kernel gives the scalar loop's values and order.
// Included by sor_grid_knn.cpp alone.
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <utility>

#include "sprintblur/cpu_features.hpp"

namespace sprintblur {
namespace {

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

}  // namespace
}  // namespace sprintblur
