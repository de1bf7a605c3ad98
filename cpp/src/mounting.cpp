#include "sprintblur/mounting.hpp"

#include <cmath>

namespace sprintblur {

std::vector<std::int64_t> return_rows(const double* points, std::size_t n) {
  std::vector<std::int64_t> rows;
  rows.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    const double x = points[3 * i], y = points[3 * i + 1], z = points[3 * i + 2];
    const bool finite = std::isfinite(x) && std::isfinite(y) && std::isfinite(z);
    if (finite && (x != 0.0 || y != 0.0 || z != 0.0)) rows.push_back(static_cast<std::int64_t>(i));
  }
  return rows;
}

void transform_rows(const double* points, const std::int64_t* rows, std::size_t m, const double* rotation,
                    const double* shift, double* out) {
  for (std::size_t k = 0; k < m; ++k) {
    const double* p = points + 3 * rows[k];
    double* o = out + 3 * k;
    if (rotation == nullptr) {
      o[0] = p[0];
      o[1] = p[1];
      o[2] = p[2];
      continue;
    }
    for (int a = 0; a < 3; ++a) {
      const double* r = rotation + 3 * a;
      double v = p[0] * r[0];
      v += p[1] * r[1];
      v += p[2] * r[2];
      v += shift[a];
      o[a] = v;
    }
  }
}

}  // namespace sprintblur
