#include "reconstruct/temporal_window.h"

#include <gtest/gtest.h>

namespace tgpt {
namespace {

TEST(TemporalWindow, WindowsCoverEveryFrame) {
  for (int frames : {1, 5, 9, 10, 11, 24, 37}) {
    for (auto [window, step] :
         {std::pair{10, 5}, std::pair{4, 2}, std::pair{3, 3}, std::pair{1, 1}}) {
      std::vector<FrameWindow> windows;
      ASSERT_TRUE(PlanWindows(frames, window, step, &windows).ok());
      std::vector<int> cover(size_t(frames), 0);
      for (const FrameWindow& w : windows) {
        EXPECT_LE(w.size(), window);
        EXPECT_GE(w.begin, 0);
        EXPECT_LE(w.end, frames);
        for (int j = w.begin; j < w.end; ++j) ++cover[size_t(j)];
      }
      for (int j = 0; j < frames; ++j)
        EXPECT_GE(cover[size_t(j)], 1) << frames << " " << window << " " << j;
      EXPECT_EQ(windows.back().end, frames);
    }
  }
  std::vector<FrameWindow> w;
  ASSERT_TRUE(PlanWindows(24, 10, 5, &w).ok());
  // [0,10) [5,15) [10,20), then [15,25) would run past the end: the last is [14,24).
  ASSERT_EQ(w.size(), 4u);
  EXPECT_EQ(w[1].begin, 5);
  EXPECT_EQ(w[2].begin, 10);
  EXPECT_EQ(w[3].begin, 14);
}

TEST(TemporalWindow, BadArguments) {
  std::vector<FrameWindow> w;
  EXPECT_FALSE(PlanWindows(0, 10, 5, &w).ok());
  EXPECT_FALSE(PlanWindows(5, 0, 1, &w).ok());
  EXPECT_FALSE(PlanWindows(5, 4, 0, &w).ok());
  EXPECT_FALSE(PlanWindows(5, 4, 5, &w).ok());
}

TEST(TemporalWindow, HannWeightsArePositiveAndSymmetric) {
  EXPECT_DOUBLE_EQ(HannWeight(0, 1), 1.0);
  for (int size : {2, 5, 10}) {
    for (int t = 0; t < size; ++t) {
      EXPECT_GT(HannWeight(t, size), 0.0);
      EXPECT_NEAR(HannWeight(t, size), HannWeight(size - 1 - t, size), 1e-12);
    }
  }
  EXPECT_GT(HannWeight(5, 10), HannWeight(0, 10));
}

}  // namespace
}  // namespace tgpt
