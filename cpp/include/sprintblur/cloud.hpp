#pragma once
// A borrowed, read-only view of a point cloud: n points stored row-major as x, y, z doubles.
#include <cstddef>

namespace sprintblur {

struct CloudView {
  const double* data = nullptr;
  std::size_t size = 0;

  const double* point(std::size_t i) const { return data + 3 * i; }
  double coord(std::size_t i, int axis) const { return data[3 * i + axis]; }
};

}  // namespace sprintblur
