#pragma once
// A minimal fork-join loop: splits [0, n) into contiguous chunks, one per thread.
// Exceptions thrown by a worker are re-thrown in the caller.
#include <algorithm>
#include <cstddef>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

#include "sprintblur/limits.hpp"

namespace sprintblur {

// 0 means every core; negative or absurdly large counts are refused (std::invalid_argument).
inline int resolve_threads(int threads) {
  check_threads(threads);
  if (threads > 0) return threads;
  unsigned hw = std::thread::hardware_concurrency();
  return hw == 0 ? 1 : static_cast<int>(hw);
}

// body(begin, end) is called on disjoint ranges. Small jobs stay on the calling thread,
// since starting a thread costs tens of microseconds.
template <class Body>
void parallel_for(std::size_t n, int threads, std::size_t min_chunk, Body&& body) {
  const std::size_t workers = std::min<std::size_t>(
      static_cast<std::size_t>(resolve_threads(threads)),
      std::max<std::size_t>(1, n / std::max<std::size_t>(1, min_chunk)));
  if (workers <= 1) {
    if (n > 0) body(std::size_t{0}, n);
    return;
  }
  std::exception_ptr error;
  std::mutex error_mutex;
  std::vector<std::thread> pool;
  pool.reserve(workers);
  const std::size_t chunk = (n + workers - 1) / workers;
  for (std::size_t w = 0; w < workers; ++w) {
    const std::size_t begin = w * chunk;
    const std::size_t end = std::min(n, begin + chunk);
    if (begin >= end) break;
    pool.emplace_back([&, begin, end] {
      try {
        body(begin, end);
      } catch (...) {
        std::lock_guard<std::mutex> lock(error_mutex);
        if (!error) error = std::current_exception();
      }
    });
  }
  for (auto& t : pool) t.join();
  if (error) std::rethrow_exception(error);
}

}  // namespace sprintblur
