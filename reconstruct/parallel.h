// Deterministic parallel loops and reductions (oneTBB).
//
// Reductions use parallel_deterministic_reduce over fixed-size chunks, so a
// sum is added in the same order whatever the thread count: the same input
// gives bit-identical output on 1 or 64 threads.
#pragma once

#include <oneapi/tbb/blocked_range.h>
#include <oneapi/tbb/parallel_for.h>
#include <oneapi/tbb/parallel_reduce.h>

#include <array>
#include <cmath>
#include <cstdint>

namespace tgpt::internal {

// Elements per chunk of a parallel loop over a vector.
inline constexpr int64_t kChunk = 1 << 14;

/// Calls f(begin, end) on chunks of [0, n) in parallel.
template <typename F>
void ParallelFor(int64_t n, int64_t grain, const F& f) {
  tbb::parallel_for(
      tbb::blocked_range<int64_t>(0, n, std::max<int64_t>(grain, 1)),
      [&](const tbb::blocked_range<int64_t>& r) { f(r.begin(), r.end()); },
      tbb::simple_partitioner());
}

/// Sum over [0, n) of f(begin, end) (a double partial sum per chunk of at
/// most `grain` items), in a fixed order.
template <typename F>
double DeterministicSum(int64_t n, int64_t grain, const F& f) {
  return tbb::parallel_deterministic_reduce(
      tbb::blocked_range<int64_t>(0, n, std::max<int64_t>(grain, 1)),
      0.0,
      [&](const tbb::blocked_range<int64_t>& r, double acc) { return acc + f(r.begin(), r.end()); },
      [](double a, double b) { return a + b; },
      tbb::simple_partitioner());
}

template <typename F>
double DeterministicSum(int64_t n, const F& f) {
  return DeterministicSum(n, kChunk, f);
}

/// K sums at once: f(begin, end) returns a std::array<double, K>; chunks
/// of at most `grain` items.
template <size_t K, typename F>
std::array<double, K> DeterministicSums(int64_t n, int64_t grain, const F& f) {
  using Sums = std::array<double, K>;
  auto add = [](Sums a, const Sums& b) {
    for (size_t k = 0; k < K; ++k) a[k] += b[k];
    return a;
  };
  return tbb::parallel_deterministic_reduce(
      tbb::blocked_range<int64_t>(0, n, std::max<int64_t>(grain, 1)),
      Sums{},
      [&](const tbb::blocked_range<int64_t>& r, const Sums& acc) {
        return add(acc, f(r.begin(), r.end()));
      },
      add,
      tbb::simple_partitioner());
}

template <size_t K, typename F>
std::array<double, K> DeterministicSums(int64_t n, const F& f) {
  return DeterministicSums<K>(n, kChunk, f);
}

/// <a, b> with double accumulation.
inline double Dot(const float* a, const float* b, int64_t n) {
  return DeterministicSum(n, [&](int64_t begin, int64_t end) {
    double s = 0;
    for (int64_t i = begin; i < end; ++i) s += double(a[i]) * double(b[i]);
    return s;
  });
}

/// True when every x[i], i < n, is finite (the one finite check of a solver's answer).
inline bool AllFinite(const float* x, int64_t n) {
  return DeterministicSum(n, [&](int64_t begin, int64_t end) {
           for (int64_t i = begin; i < end; ++i) {
             if (!std::isfinite(x[i])) return 1.0;
           }
           return 0.0;
         }) == 0.0;
}

}  // namespace tgpt::internal
