#include "io/validate.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

namespace tgpt {
namespace {

FrameBuffers FrameWithBadValues() {
  FrameBuffers frame(3, 2);
  frame.AddLayer(Layer::kColor);
  frame.Channel("R")[0] = std::numeric_limits<float>::quiet_NaN();
  frame.Channel("R")[1] = std::numeric_limits<float>::infinity();
  frame.Channel("G")[4] = -std::numeric_limits<float>::infinity();
  frame.Channel("B")[2] = 7.0f;
  frame.Channel("B")[3] = -1.0f;
  return frame;
}

TEST(Validate, StatsCountNonFinitePerChannel) {
  const FrameBuffers frame = FrameWithBadValues();
  const std::vector<ChannelStats> stats = ComputeChannelStats(frame);
  ASSERT_EQ(stats.size(), 3u);
  EXPECT_EQ(stats[0].channel, "B");
  EXPECT_EQ(stats[0].non_finite(), 0);
  EXPECT_EQ(stats[0].min, -1.0);
  EXPECT_EQ(stats[0].max, 7.0);
  EXPECT_DOUBLE_EQ(stats[0].mean, 1.0);
  EXPECT_EQ(stats[1].channel, "G");
  EXPECT_EQ(stats[1].inf_count, 1);
  EXPECT_EQ(stats[2].channel, "R");
  EXPECT_EQ(stats[2].nan_count, 1);
  EXPECT_EQ(stats[2].inf_count, 1);
}

TEST(Validate, NonFiniteIsAnErrorUnlessSanitized) {
  FrameBuffers frame = FrameWithBadValues();
  std::string report;
  Status s = CheckFinite("f.exr", {"R", "G", "B"}, false, &frame, &report);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("f.exr: 3 non-finite values (R 1 NaN 1 Inf, G 0 NaN 1 Inf)"),
            std::string::npos)
      << s.message();
  EXPECT_TRUE(std::isnan(frame.Channel("R")[0]));  // untouched without --sanitize

  s = CheckFinite("f.exr", {"R", "G", "B"}, true, &frame, &report);
  ASSERT_TRUE(s.ok());
  EXPECT_NE(report.find("set 3 non-finite values to 0"), std::string::npos);
  EXPECT_EQ(frame.Channel("R")[0], 0.0f);
  EXPECT_EQ(frame.Channel("R")[1], 0.0f);
  EXPECT_EQ(frame.Channel("G")[4], 0.0f);
  EXPECT_EQ(frame.Channel("B")[2], 7.0f);
  EXPECT_TRUE(CheckFinite("f.exr", {"R", "G", "B"}, false, &frame, &report).ok());
}

}  // namespace
}  // namespace tgpt
