#pragma once
// What the CPU running the core can do, asked once: kernels compiled for AVX2 or AVX-512F (with
// the compiler's target attribute) run only where it says so, so the library itself still runs on
// any x86-64 or other CPU. SPRINTBLUR_X86_KERNELS is 1 where such kernels can be compiled
// (SPRINTBLUR_AVX512_KERNELS is the same switch, by its older name); defining
// SPRINTBLUR_NO_VECTOR_KERNELS builds the scalar code alone, as on other CPUs.
#include <atomic>

#if (defined(__x86_64__) || defined(__i386__)) && (defined(__GNUC__) || defined(__clang__)) && \
    !defined(SPRINTBLUR_NO_VECTOR_KERNELS)
#define SPRINTBLUR_X86_KERNELS 1
#include <immintrin.h>
#else
#define SPRINTBLUR_X86_KERNELS 0
#endif
#define SPRINTBLUR_AVX512_KERNELS SPRINTBLUR_X86_KERNELS

namespace sprintblur {

// The kernel sets, each giving the scalar code's results bit for bit.
enum class Kernels { Scalar = 0, Avx2 = 1, Avx512 = 2 };

// The best set this CPU runs.
inline Kernels cpu_kernels() {
#if SPRINTBLUR_X86_KERNELS
  // (Every AVX2 CPU has POPCNT; the AVX2 kernels use both.)
  static const Kernels best = __builtin_cpu_supports("avx512f") ? Kernels::Avx512
                              : (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("popcnt"))
                                  ? Kernels::Avx2
                                  : Kernels::Scalar;
  return best;
#else
  return Kernels::Scalar;
#endif
}

namespace detail {
inline std::atomic<int> kernel_cap{static_cast<int>(Kernels::Avx512)};
}

// Caps the kernels used from now on (so tests can run every path the CPU has and compare them);
// returns the previous cap. Not meant to be changed while a computation runs.
inline Kernels limit_kernels(Kernels cap) {
  return static_cast<Kernels>(detail::kernel_cap.exchange(static_cast<int>(cap)));
}

// The set in use: the CPU's best, at most the cap.
inline Kernels active_kernels() {
  const int best = static_cast<int>(cpu_kernels()), cap = detail::kernel_cap.load(std::memory_order_relaxed);
  return static_cast<Kernels>(best < cap ? best : cap);
}

inline bool cpu_has_avx512f() { return active_kernels() == Kernels::Avx512; }
inline bool cpu_has_avx2() { return active_kernels() >= Kernels::Avx2; }

}  // namespace sprintblur
