#include "io/exr_io.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "tests/test_util.h"

namespace tgpt {
namespace {

namespace fs = std::filesystem;
using testing::RandomFrame;
using testing::ScratchDir;

void ExpectSameChannels(const FrameBuffers& a, const FrameBuffers& b) {
  ASSERT_EQ(a.width(), b.width());
  ASSERT_EQ(a.height(), b.height());
  ASSERT_EQ(a.ChannelNames(), b.ChannelNames());
  for (const std::string& name : a.ChannelNames()) {
    auto pa = a.Channel(name);
    auto pb = b.Channel(name);
    ASSERT_EQ(pa.size(), pb.size());
    // Bit-exact: FLOAT channels with lossless ZIP.
    EXPECT_EQ(0, std::memcmp(pa.data(), pb.data(), pa.size() * sizeof(float))) << name;
  }
}

TEST(ExrIo, EveryLayerRoundTripsBitExactly) {
  ScratchDir dir;
  const FrameBuffers frame = RandomFrame(17, 9, 42);
  const std::string path = dir.File("frame.0007.exr");
  ASSERT_TRUE(WriteFrame(path, frame).ok());
  FrameBuffers back;
  Status s = ReadFrame(path, &back);
  ASSERT_TRUE(s.ok()) << s.message();
  ExpectSameChannels(frame, back);
  EXPECT_EQ(back.Layers().size(), size_t(kLayerCount));
  const FrameMetadata& m = back.metadata();
  EXPECT_EQ(m.format_version, FrameMetadata::kCurrentFormatVersion);
  EXPECT_EQ(m.frame, 7);
  EXPECT_EQ(m.spp, 16);
  EXPECT_EQ(m.seed, 42);
  EXPECT_EQ(m.scene, "test.json");
  EXPECT_EQ(m.mode, "gpt");
  EXPECT_EQ(m.world_to_camera, frame.metadata().world_to_camera);
  EXPECT_EQ(m.world_to_ndc, frame.metadata().world_to_ndc);
  EXPECT_EQ(m.motion_convention, std::string(kMotionConvention));
  EXPECT_FALSE(m.dt_motion);
  // tgpt:dtMotion (the renderer's whole-pixel dt pairs) round-trips too.
  FrameBuffers whole = RandomFrame(4, 3, 1);
  whole.metadata().dt_motion = std::string(kDtMotionWholePixels);
  ASSERT_TRUE(WriteFrame(path, whole).ok());
  ASSERT_TRUE(ReadFrame(path, &back).ok());
  EXPECT_EQ(back.metadata().dt_motion, std::string(kDtMotionWholePixels));
}

TEST(ExrIo, HeaderReportsLayersAndZip) {
  ScratchDir dir;
  FrameBuffers frame(5, 4);
  frame.AddLayer(Layer::kColor);
  frame.AddLayer(Layer::kAlbedo);
  const std::string path = dir.File("pt.exr");
  ASSERT_TRUE(WriteFrame(path, frame).ok());
  FrameHeader header;
  ASSERT_TRUE(ReadFrameHeader(path, &header).ok());
  EXPECT_EQ(header.width, 5);
  EXPECT_EQ(header.height, 4);
  EXPECT_EQ(header.compression, "zip");
  EXPECT_EQ(header.Layers(), (std::vector<Layer>{Layer::kColor, Layer::kAlbedo}));
}

TEST(ExrIo, ReadsOnlyRequestedChannels) {
  ScratchDir dir;
  const FrameBuffers frame = RandomFrame(6, 6, 1);
  const std::string path = dir.File("f.exr");
  ASSERT_TRUE(WriteFrame(path, frame).ok());
  FrameBuffers back;
  ASSERT_TRUE(ReadFrame(path, &back, {"R", "dx.G"}).ok());
  EXPECT_EQ(back.ChannelNames(), (std::vector<std::string>{"R", "dx.G"}));
  EXPECT_EQ(back.Channel("dx.G")[3], frame.Channel("dx.G")[3]);
  Status missing = ReadFrame(path, &back, {"R", "nope.X"});
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.message().find("nope.X"), std::string::npos);
  EXPECT_NE(missing.message().find(path), std::string::npos);
}

TEST(ExrIo, WriteIsAtomicAndLeavesNoTemporaryFiles) {
  ScratchDir dir;
  const std::string path = dir.File("a.exr");
  ASSERT_TRUE(WriteFrame(path, RandomFrame(4, 4, 3)).ok());
  ASSERT_TRUE(WriteFrame(path, RandomFrame(4, 4, 4)).ok());
  int files = 0;
  for (const auto& e : fs::directory_iterator(dir.path())) {
    ++files;
    EXPECT_EQ(e.path().filename(), "a.exr");
  }
  EXPECT_EQ(files, 1);
  // A folder that does not exist: an error, and nothing is created.
  Status s = WriteFrame(dir.File("missing/b.exr"), RandomFrame(4, 4, 4));
  EXPECT_FALSE(s.ok());
  EXPECT_FALSE(fs::exists(dir.File("missing")));
}

TEST(ExrIo, TruncatedFileIsAnError) {
  ScratchDir dir;
  const std::string path = dir.File("t.exr");
  ASSERT_TRUE(WriteFrame(path, RandomFrame(64, 64, 5)).ok());
  const auto size = fs::file_size(path);
  fs::resize_file(path, size / 2);
  FrameBuffers back;
  Status s = ReadFrame(path, &back);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find(path), std::string::npos);
  EXPECT_EQ(s.message().find('\n'), std::string::npos);
  // Cut inside the header too.
  fs::resize_file(path, 40);
  s = ReadFrame(path, &back);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("damaged"), std::string::npos) << s.message();
}

TEST(ExrIo, PngRenamedToExrIsAnError) {
  ScratchDir dir;
  const std::string path = dir.File("image.exr");
  // A complete 1x1 PNG.
  const unsigned char png[] = {
      0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a, 0x00, 0x00, 0x00, 0x0d, 0x49, 0x48,
      0x44, 0x52, 0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00, 0x01, 0x08, 0x06, 0x00, 0x00,
      0x00, 0x1f, 0x15, 0xc4, 0x89, 0x00, 0x00, 0x00, 0x0d, 0x49, 0x44, 0x41, 0x54, 0x78,
      0x9c, 0x63, 0xf8, 0xcf, 0xc0, 0xf0, 0x1f, 0x00, 0x05, 0x00, 0x01, 0xff, 0x89, 0x99,
      0x3d, 0x1d, 0x00, 0x00, 0x00, 0x00, 0x49, 0x45, 0x4e, 0x44, 0xae, 0x42, 0x60, 0x82};
  std::ofstream(path, std::ios::binary).write(reinterpret_cast<const char*>(png), sizeof(png));
  FrameBuffers back;
  Status s = ReadFrame(path, &back);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("not an OpenEXR file"), std::string::npos) << s.message();
}

TEST(ExrIo, MissingAndEmptyFiles) {
  ScratchDir dir;
  FrameBuffers back;
  Status s = ReadFrame(dir.File("none.exr"), &back);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("no such file"), std::string::npos);
  std::ofstream(dir.File("empty.exr")).close();
  s = ReadFrame(dir.File("empty.exr"), &back);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("not an OpenEXR file"), std::string::npos);
  s = ReadFrame(dir.path().string(), &back);
  EXPECT_FALSE(s.ok());
}

TEST(ExrIo, HeaderClaimingMorePixelsThanTheFileHoldsIsRejected) {
  ScratchDir dir;
  const std::string path = dir.File("big.exr");
  ASSERT_TRUE(WriteFrame(path, RandomFrame(8, 8, 6)).ok());
  FrameHeader header;
  ReadLimits limits;
  limits.max_compression_ratio = 1e-6;  // any claim is now "too many pixels"
  limits.ratio_slack_bytes = 0;
  Status s = ReadFrameHeader(path, &header, limits);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("claims"), std::string::npos) << s.message();
  limits = ReadLimits();
  limits.max_dimension = 4;
  EXPECT_FALSE(ReadFrameHeader(path, &header, limits).ok());
}

TEST(ExrIo, ChannelOrderWrittenByOiiotoolDoesNotMatter) {
  if (!testing::HaveProgram("oiiotool")) GTEST_SKIP() << "oiiotool is not installed";
  ScratchDir dir;
  const FrameBuffers frame = RandomFrame(8, 5, 9);
  const std::string path = dir.File("f.exr");
  ASSERT_TRUE(WriteFrame(path, frame).ok());
  // Reorder and drop channels with oiiotool, which writes them in the order given.
  const std::string reordered = dir.File("reordered.exr");
  auto r = testing::RunCommand(fmt::format(
      "oiiotool '{}' --ch 'dx.B,B,dy.R,R,dx.G,G,dx.R,dy.G,dy.B' -d float --compression zip -o '{}'",
      path,
      reordered));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  FrameBuffers back;
  Status s = ReadFrame(reordered, &back);
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_TRUE(back.HasLayer(Layer::kColor));
  EXPECT_TRUE(back.HasLayer(Layer::kDx));
  EXPECT_TRUE(back.HasLayer(Layer::kDy));
  EXPECT_FALSE(back.HasLayer(Layer::kDt));
  for (const std::string& name : back.ChannelNames()) {
    auto a = frame.Channel(name);
    auto b = back.Channel(name);
    ASSERT_EQ(a.size(), b.size()) << name;
    EXPECT_EQ(0, std::memcmp(a.data(), b.data(), a.size() * sizeof(float))) << name;
  }
}

TEST(ExrIo, HalfChannelsFromOiiotoolAreReadAsFloat) {
  if (!testing::HaveProgram("oiiotool")) GTEST_SKIP() << "oiiotool is not installed";
  ScratchDir dir;
  const std::string path = dir.File("half.exr");
  auto r = testing::RunCommand(
      fmt::format("oiiotool --pattern constant:color=0.5,0.25,2 16x8 3 -d half -o '{}'", path));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  FrameBuffers back;
  Status s = ReadFrame(path, &back);
  ASSERT_TRUE(s.ok()) << s.message();
  ASSERT_TRUE(back.HasLayer(Layer::kColor));
  EXPECT_EQ(back.Channel("R")[0], 0.5f);
  EXPECT_EQ(back.Channel("G")[100], 0.25f);
  EXPECT_EQ(back.Channel("B")[127], 2.0f);
}

}  // namespace
}  // namespace tgpt
