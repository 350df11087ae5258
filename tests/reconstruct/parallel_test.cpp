// The deterministic loops and sums (reconstruct/parallel.h): LaneSums adds
// in its documented order, calls its term once per index in order, and
// every sum gives the same bits on one thread and on many.
#include "reconstruct/parallel.h"

#include <gtest/gtest.h>
#include <oneapi/tbb/global_control.h>

#include <cstring>
#include <random>
#include <vector>

namespace tgpt::internal {
namespace {

// The bits of a double, so that EXPECT_EQ compares them rather than values.
uint64_t Bits(double v) {
  uint64_t b;
  std::memcpy(&b, &v, sizeof b);
  return b;
}

std::vector<double> RandomValues(size_t n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1e3, 1e3);
  std::vector<double> v(n);
  for (double& x : v) x = u(rng) * u(rng);  // a wide range of magnitudes
  return v;
}

TEST(LaneSums, AddsInFourInterleavedLanesAndCallsTheTermOncePerIndexInOrder) {
  const std::vector<double> a = RandomValues(40, 3), b = RandomValues(40, 4);
  for (int64_t begin : {0, 3}) {
    for (int64_t n = 0; n <= 13; ++n) {
      // The transcription of the contract: lane (i - begin) mod 4, then
      // (s0 + s1) + (s2 + s3).
      double lanes[2][4] = {};
      for (int64_t i = begin; i < begin + n; ++i) {
        lanes[0][(i - begin) % 4] += a[size_t(i)];
        lanes[1][(i - begin) % 4] += b[size_t(i)];
      }
      std::vector<int64_t> calls;
      const std::array<double, 2> got = LaneSums<2>(begin, begin + n, [&](int64_t i) {
        calls.push_back(i);
        return std::array<double, 2>{a[size_t(i)], b[size_t(i)]};
      });
      for (int k = 0; k < 2; ++k) {
        const double want = (lanes[k][0] + lanes[k][1]) + (lanes[k][2] + lanes[k][3]);
        EXPECT_EQ(Bits(got[size_t(k)]), Bits(want)) << "n " << n << " begin " << begin;
      }
      ASSERT_EQ(calls.size(), size_t(n));
      for (int64_t i = 0; i < n; ++i) EXPECT_EQ(calls[size_t(i)], begin + i);
      EXPECT_EQ(Bits(LaneSum(begin, begin + n, [&](int64_t i) { return a[size_t(i)]; })),
                Bits((lanes[0][0] + lanes[0][1]) + (lanes[0][2] + lanes[0][3])));
    }
  }
}

TEST(DeterministicSum, GivesTheSameBitsOnOneThreadAndOnMany) {
  const int64_t n = 5 * kChunk + 123;
  std::vector<float> x(static_cast<size_t>(n)), y(static_cast<size_t>(n));
  std::mt19937 rng(9);
  std::normal_distribution<float> g(0.0f, 10.0f);
  for (int64_t i = 0; i < n; ++i) {
    x[size_t(i)] = g(rng);
    y[size_t(i)] = g(rng);
  }
  auto sums = [&] {
    const std::array<double, 2> two = DeterministicSums<2>(n, [&](int64_t b, int64_t e) {
      return LaneSums<2>(b, e, [&](int64_t i) {
        return std::array<double, 2>{double(x[size_t(i)]), double(x[size_t(i)]) * y[size_t(i)]};
      });
    });
    return std::array<uint64_t, 3>{Bits(Dot(x.data(), y.data(), n)), Bits(two[0]), Bits(two[1])};
  };
  std::array<uint64_t, 3> one;
  {
    tbb::global_control threads(tbb::global_control::max_allowed_parallelism, 1);
    one = sums();
  }
  tbb::global_control threads(tbb::global_control::max_allowed_parallelism, 8);
  EXPECT_EQ(sums(), one);
  EXPECT_EQ(one[0], one[2]) << "Dot is the same sum as the lanes' product";
}

}  // namespace
}  // namespace tgpt::internal
