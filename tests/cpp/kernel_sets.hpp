#pragma once
// The kernel sets a test compares: every set this CPU runs (scalar first), a scope that caps the
// core to one set, and a bitwise comparison of results.
#include <cstring>
#include <vector>

#include "sprintblur/cpu_features.hpp"

namespace testing_kernels {

inline std::vector<sprintblur::Kernels> kernel_sets() {
  using sprintblur::Kernels;
  std::vector<Kernels> sets{Kernels::Scalar};
  if (sprintblur::cpu_kernels() >= Kernels::Avx2) sets.push_back(Kernels::Avx2);
  if (sprintblur::cpu_kernels() >= Kernels::Avx512) sets.push_back(Kernels::Avx512);
  return sets;
}

struct KernelCap {
  sprintblur::Kernels previous;
  explicit KernelCap(sprintblur::Kernels cap) : previous(sprintblur::limit_kernels(cap)) {}
  ~KernelCap() { sprintblur::limit_kernels(previous); }
};

inline bool same_bits(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), sizeof(double) * a.size()) == 0;
}

}  // namespace testing_kernels
