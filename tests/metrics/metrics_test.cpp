#include "metrics/metrics.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace tgpt {
namespace {

FrameBuffers Pattern(int w, int h, double shift, double offset) {
  FrameBuffers f(w, h);
  f.AddLayer(Layer::kColor);
  for (int c = 0; c < 3; ++c) {
    auto p = f.LayerPlanes(Layer::kColor)[c];
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        p[size_t(y) * w + x] = float(0.45 + 0.3 * std::sin(0.3 * (x - shift)) * std::cos(0.25 * y) +
                                     0.05 * c + offset);
      }
    }
  }
  return f;
}

TEST(Metrics, RelMseByHand) {
  FrameBuffers ref(2, 1), test(2, 1);
  ref.AddLayer(Layer::kColor);
  test.AddLayer(Layer::kColor);
  for (const char* c : {"R", "G", "B"}) {
    ref.Channel(c)[0] = 1.0f;
    ref.Channel(c)[1] = 0.0f;
    test.Channel(c)[0] = 1.5f;
    test.Channel(c)[1] = 0.1f;
  }
  FrameMetrics m;
  ASSERT_TRUE(CompareFrames(test, ref, &m).ok());
  // ((0.25 / 1.01) + (0.01 / 0.01)) / 2
  EXPECT_NEAR(m.rel_mse, (0.25 / 1.01 + 1.0) / 2, 1e-7);
  EXPECT_NEAR(m.mse, (0.25 + 0.01) / 2, 1e-7);
}

TEST(Metrics, IdenticalFramesAreExact) {
  const FrameBuffers a = Pattern(40, 30, 0, 0);
  FrameMetrics m;
  ASSERT_TRUE(CompareFrames(a, a, &m).ok());
  EXPECT_EQ(m.rel_mse, 0);
  EXPECT_NEAR(m.ssim, 1.0, 1e-6);
  FrameMetrics worse;
  ASSERT_TRUE(CompareFrames(Pattern(40, 30, 0, 0.2), a, &worse).ok());
  EXPECT_GT(worse.rel_mse, 0);
  EXPECT_LT(worse.ssim, 1.0);
}

TEST(Metrics, FlickerIgnoresAConstantBiasButNotNoise) {
  const FrameBuffers r0 = Pattern(48, 40, 0, 0), r1 = Pattern(48, 40, 1.5, 0);
  PairMetrics biased;
  ASSERT_TRUE(
      CompareFramePairs(Pattern(48, 40, 0, 0.1), Pattern(48, 40, 1.5, 0.1), r0, r1, &biased).ok());
  EXPECT_NEAR(biased.temporal_rel_mse, 0.0, 1e-10);
  FrameBuffers n1 = r1;
  std::mt19937 rng(1);
  std::normal_distribution<float> g(0.0f, 0.05f);
  for (const char* c : {"R", "G", "B"}) {
    for (float& v : n1.Channel(c)) v += g(rng);
  }
  PairMetrics noisy;
  ASSERT_TRUE(CompareFramePairs(r0, n1, r0, r1, &noisy).ok());
  // E[(noise)^2 / (dr^2 + 0.01)] with dr small: about 0.0025 / 0.01.
  EXPECT_GT(noisy.temporal_rel_mse, 0.05);
  EXPECT_GT(noisy.tof, biased.tof);
}

// A noisy reference with its Variance layer: a perfect test image is
// measured at about the reported floor, frame and pair alike.
TEST(Metrics, ReferenceNoiseFloorPredictsTheMeasuredErrorOfAPerfectImage) {
  const FrameBuffers t0 = Pattern(96, 80, 0, 0), t1 = Pattern(96, 80, 1.5, 0);
  std::mt19937 rng(3);
  std::normal_distribution<float> g(0.0f, 1.0f);
  auto noisy = [&](const FrameBuffers& truth) {
    FrameBuffers r = truth;
    r.AddLayer(Layer::kVariance);
    for (int c = 0; c < 3; ++c) {
      auto p = r.LayerPlanes(Layer::kColor)[c];
      auto v = r.LayerPlanes(Layer::kVariance)[c];
      for (size_t i = 0; i < p.size(); ++i) {
        const float sigma = 0.02f + 0.05f * p[i];
        v[i] = sigma * sigma;
        p[i] += sigma * g(rng);
      }
    }
    return r;
  };
  const FrameBuffers r0 = noisy(t0), r1 = noisy(t1);
  FrameMetrics m;
  ASSERT_TRUE(CompareFrames(t0, r0, &m).ok());
  ASSERT_GT(m.rel_mse_floor, 0);
  EXPECT_NEAR(m.rel_mse / m.rel_mse_floor, 1.0, 0.1);
  PairMetrics p;
  ASSERT_TRUE(CompareFramePairs(t0, t1, r0, r1, &p).ok());
  ASSERT_GT(p.temporal_rel_mse_floor, 0);
  EXPECT_NEAR(p.temporal_rel_mse / p.temporal_rel_mse_floor, 1.0, 0.15);
  // Without the Variance layer there is no floor.
  FrameMetrics plain;
  ASSERT_TRUE(CompareFrames(t0, t0, &plain).ok());
  EXPECT_EQ(plain.rel_mse_floor, -1);
}

TEST(Metrics, TofIsZeroForTheSameMotion) {
  const FrameBuffers r0 = Pattern(64, 48, 0, 0), r1 = Pattern(64, 48, 2.0, 0);
  PairMetrics same;
  ASSERT_TRUE(CompareFramePairs(r0, r1, r0, r1, &same).ok());
  EXPECT_EQ(same.tof, 0.0);
  PairMetrics still;  // the test sequence does not move
  ASSERT_TRUE(CompareFramePairs(r0, r0, r0, r1, &still).ok());
  EXPECT_GT(still.tof, 0.5);  // about the 2-pixel motion the test lacks
}

TEST(Metrics, SizeMismatchIsAnError) {
  FrameMetrics m;
  EXPECT_FALSE(CompareFrames(Pattern(4, 4, 0, 0), Pattern(5, 4, 0, 0), &m).ok());
}

}  // namespace
}  // namespace tgpt
