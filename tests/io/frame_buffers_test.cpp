#include "io/frame_buffers.h"

#include <gtest/gtest.h>

namespace tgpt {
namespace {

TEST(FrameBuffers, LayerNamesRoundTrip) {
  for (Layer layer : AllLayers()) {
    std::optional<Layer> parsed = LayerFromName(LayerName(layer));
    ASSERT_TRUE(parsed.has_value()) << LayerName(layer);
    EXPECT_EQ(*parsed, layer);
  }
  EXPECT_FALSE(LayerFromName("nope").has_value());
}

TEST(FrameBuffers, LayerChannelsAreTheFormatNames) {
  EXPECT_EQ(LayerChannels(Layer::kColor)[0], "R");
  EXPECT_EQ(LayerChannels(Layer::kDx)[2], "dx.B");
  EXPECT_EQ(LayerChannels(Layer::kDtValid).size(), 1u);
  EXPECT_EQ(LayerChannels(Layer::kForward)[1], "forward.v");
  EXPECT_EQ(LayerChannels(Layer::kNormal)[0], "N.X");
  EXPECT_EQ(LayerChannels(Layer::kDepth)[0], "depth.Z");
  EXPECT_EQ(LayerChannels(Layer::kDtVariance)[1], "dtVariance.G");
}

TEST(FrameBuffers, LayerAccessByName) {
  FrameBuffers frame(4, 3);
  EXPECT_FALSE(frame.HasLayer(Layer::kDx));
  frame.AddChannel("dx.R");
  frame.AddChannel("dx.G");
  EXPECT_FALSE(frame.HasLayer(Layer::kDx));
  frame.AddChannel("dx.B");
  EXPECT_TRUE(frame.HasLayer(Layer::kDx));
  auto planes = frame.LayerPlanes(Layer::kDx);
  ASSERT_EQ(planes.size(), 3u);
  EXPECT_EQ(planes[1].size(), 12u);
  planes[1][5] = 3.5f;
  EXPECT_EQ(frame.Channel("dx.G")[5], 3.5f);
  EXPECT_TRUE(frame.Channel("dx.X").empty());
  EXPECT_EQ(frame.Layers(), std::vector<Layer>{Layer::kDx});
  frame.RemoveChannel("dx.G");
  EXPECT_FALSE(frame.HasLayer(Layer::kDx));
}

}  // namespace
}  // namespace tgpt
