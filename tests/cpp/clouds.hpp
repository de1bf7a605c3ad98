#pragma once
// Test clouds and brute-force references shared by the C++ tests.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numeric>
#include <random>
#include <vector>

namespace testing_clouds {

using Cloud = std::vector<double>;  // row-major x, y, z

inline Cloud gaussian(std::size_t n, unsigned seed, double sx = 0.3, double sy = 0.2, double sz = 0.5) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0.0, 1.0);
  Cloud c(3 * n);
  for (std::size_t i = 0; i < n; ++i) {
    c[3 * i] = sx * g(rng);
    c[3 * i + 1] = sy * g(rng);
    c[3 * i + 2] = 1.0 + sz * g(rng);
  }
  return c;
}

// Tight clusters plus a uniform scatter of far points: the case SOR exists for.
inline Cloud clusters_with_outliers(std::size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0.0, 0.02);
  std::uniform_real_distribution<double> u(-2.0, 2.0);
  Cloud c;
  for (std::size_t i = 0; i < n; ++i) {
    if (i % 20 == 0) {
      c.insert(c.end(), {u(rng), u(rng), u(rng)});
    } else {
      const double cx = static_cast<double>(i % 3) * 0.5;
      c.insert(c.end(), {cx + g(rng), g(rng), 1.0 + g(rng)});
    }
  }
  return c;
}

// A cloud in which every point appears `copies` times: duplicates at distance 0.
inline Cloud with_duplicates(const Cloud& base, int copies) {
  Cloud c;
  for (int k = 0; k < copies; ++k) c.insert(c.end(), base.begin(), base.end());
  return c;
}

// Points on an integer grid: many exactly tied distances.
inline Cloud grid(int nx, int ny, int nz, double step) {
  Cloud c;
  for (int i = 0; i < nx; ++i)
    for (int j = 0; j < ny; ++j)
      for (int k = 0; k < nz; ++k) c.insert(c.end(), {i * step, j * step, k * step});
  return c;
}

inline std::vector<double> brute_correction(const Cloud& c, double r, double yt, double zt,
                                            std::vector<std::uint32_t>* counts = nullptr) {
  const std::size_t n = c.size() / 3;
  std::vector<double> out(3 * n);
  if (counts) counts->assign(n, 0);
  for (std::size_t i = 0; i < n; ++i) {
    double s[3] = {0, 0, 0};
    std::uint32_t cnt = 0;
    for (std::size_t j = 0; j < n; ++j) {
      const double dx = c[3 * j] - c[3 * i], dy = c[3 * j + 1] - c[3 * i + 1], dz = c[3 * j + 2] - c[3 * i + 2];
      if (std::fabs(dy) <= yt && std::fabs(dz) <= zt && dx * dx + dy * dy + dz * dz <= r * r) {
        for (int a = 0; a < 3; ++a) s[a] += c[3 * j + a];
        ++cnt;
      }
    }
    for (int a = 0; a < 3; ++a) out[3 * i + a] = s[a] / cnt;
    if (counts) (*counts)[i] = cnt;
  }
  return out;
}

}  // namespace testing_clouds
