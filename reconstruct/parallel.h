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

/// The K sums over i in [begin, end) of term(i) (a std::array<double, K>),
/// each in four interleaved partial sums (lane (i - begin) mod 4) added as
/// (s0 + s1) + (s2 + s3) at the end: a fixed order, and four chains of
/// dependent additions instead of one. With one double accumulator a row
/// loop waits an addition's latency (about 4 cycles) per element, which
/// bounded the solvers' fused passes (cg's update, A^T W^2 A p with
/// <p, A^T W^2 A p>). term(i) is called once per i, in order, and may write.
template <size_t K, typename F>
std::array<double, K> LaneSums(int64_t begin, int64_t end, const F& term) {
  std::array<std::array<double, K>, 4> lanes{};
  int64_t i = begin;
  for (; i + 4 <= end; i += 4) {
    for (int l = 0; l < 4; ++l) {
      const std::array<double, K> t = term(i + l);
      for (size_t k = 0; k < K; ++k) lanes[size_t(l)][k] += t[k];
    }
  }
  for (size_t l = 0; i < end; ++i, ++l) {
    const std::array<double, K> t = term(i);
    for (size_t k = 0; k < K; ++k) lanes[l][k] += t[k];
  }
  std::array<double, K> sums;
  for (size_t k = 0; k < K; ++k) {
    sums[k] = (lanes[0][k] + lanes[1][k]) + (lanes[2][k] + lanes[3][k]);
  }
  return sums;
}

/// LaneSums for one sum: term(i) returns a double.
template <typename F>
double LaneSum(int64_t begin, int64_t end, const F& term) {
  return LaneSums<1>(begin, end, [&](int64_t i) { return std::array<double, 1>{term(i)}; })[0];
}

/// <a, b> with double accumulation.
inline double Dot(const float* a, const float* b, int64_t n) {
  return DeterministicSum(n, [&](int64_t begin, int64_t end) {
    return LaneSum(begin, end, [&](int64_t i) { return double(a[i]) * double(b[i]); });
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
