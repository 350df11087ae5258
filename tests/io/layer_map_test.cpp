// Layer maps: other tools' channel names and motion conventions, on
// synthetic pixels and on the committed Cycles fixture.
#include "io/layer_map.h"

#include <OpenEXR/ImfChannelList.h>
#include <OpenEXR/ImfFrameBuffer.h>
#include <OpenEXR/ImfHeader.h>
#include <OpenEXR/ImfOutputFile.h>
#include <OpenEXR/ImfStringAttribute.h>
#include <gtest/gtest.h>

#include <fstream>
#include <map>

#include "io/sequence.h"
#include "motion/warp.h"
#include "tests/test_util.h"

namespace tgpt {
namespace {

using testing::ScratchDir;

// Writes a 1 x 1 EXR with the given float channels and string attributes,
// as another tool would (no tgpt attributes).
void WriteForeignExr(const std::string& path,
                     const std::map<std::string, float>& channels,
                     const std::map<std::string, std::string>& attributes = {}) {
  Imf::Header header(1, 1);
  for (const auto& [name, value] : attributes) {
    header.insert(name, Imf::StringAttribute(value));
  }
  Imf::FrameBuffer fb;
  std::map<std::string, float> pixels = channels;
  for (auto& [name, value] : pixels) {
    header.channels().insert(name, Imf::Channel(Imf::FLOAT));
    fb.insert(name, Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(&value), 4, 4));
  }
  Imf::OutputFile file(path.c_str(), header);
  file.setFrameBuffer(fb);
  file.writePixels(1);
}

// One pixel moving 2 right and 1 down per frame (y down), as Blender's
// Vector pass stores it (y up): prev - cur = (-2, +1), cur - next = (-2, +1).
std::map<std::string, float> BlenderPixel(const std::string& view_layer) {
  const std::string v = view_layer + ".";
  return {{v + "Combined.R", 0.5f},
          {v + "Combined.G", 0.25f},
          {v + "Combined.B", 0.125f},
          {v + "Combined.A", 1.0f},
          {v + "Vector.X", -2.0f},
          {v + "Vector.Y", 1.0f},
          {v + "Vector.Z", -2.0f},
          {v + "Vector.W", 1.0f},
          {v + "Depth.Z", 3.0f},
          {v + "Normal.X", 0.0f},
          {v + "Normal.Y", 0.0f},
          {v + "Normal.Z", 1.0f},
          {v + "Denoising Albedo.R", 0.8f},
          {v + "Denoising Albedo.G", 0.7f},
          {v + "Denoising Albedo.B", 0.6f}};
}

Status DetectFile(const std::string& path, std::string_view convention, LayerMap* map) {
  FrameHeader header;
  TGPT_RETURN_IF_ERROR(ReadFrameHeader(path, &header));
  return LayerMap::Detect(path, header, convention, map);
}

TEST(LayerMap, BlenderVectorConvertsToOpenCvFlow) {
  ScratchDir dir;
  const std::string path = dir.File("b.exr");
  WriteForeignExr(path, BlenderPixel("My Layer"));
  LayerMap map;
  ASSERT_TRUE(DetectFile(path, "auto", &map).ok());
  EXPECT_EQ(map.description(), "Blender/Cycles multilayer (view layer 'My Layer')");
  FrameBuffers frame;
  ASSERT_TRUE(ReadMappedFrame(path, map, &frame).ok());
  EXPECT_EQ(frame.Channel("forward.u")[0], 2.0f);
  EXPECT_EQ(frame.Channel("forward.v")[0], 1.0f);
  EXPECT_EQ(frame.Channel("backward.u")[0], -2.0f);
  EXPECT_EQ(frame.Channel("backward.v")[0], -1.0f);
  EXPECT_EQ(frame.Channel("G")[0], 0.25f);
  EXPECT_EQ(frame.Channel("depth.Z")[0], 3.0f);
  EXPECT_EQ(frame.Channel("albedo.B")[0], 0.6f);
  EXPECT_EQ(frame.Channel("N.Z")[0], 1.0f);
  EXPECT_FALSE(frame.HasChannel("My Layer.Combined.A"));
  EXPECT_TRUE(frame.HasLayer(Layer::kForward) && frame.HasLayer(Layer::kBackward));
}

TEST(LayerMap, NukeMotionFlipsVAndReadsZAsDepth) {
  ScratchDir dir;
  const std::string path = dir.File("n.exr");
  // next - cur = (2, 1) in y-down pixels is (2, -1) with Nuke's y up.
  WriteForeignExr(path,
                  {{"R", 1},
                   {"G", 1},
                   {"B", 1},
                   {"forward.u", 2},
                   {"forward.v", -1},
                   {"backward.u", -2},
                   {"backward.v", 1},
                   {"Z", 4},
                   {"N.x", 1},
                   {"N.y", 0},
                   {"N.z", 0}},
                  {{"nuke/node_hash", "abc"}});
  LayerMap map;
  ASSERT_TRUE(DetectFile(path, "auto", &map).ok());
  FrameBuffers frame;
  ASSERT_TRUE(ReadMappedFrame(path, map, &frame).ok());
  EXPECT_EQ(frame.Channel("forward.u")[0], 2.0f);
  EXPECT_EQ(frame.Channel("forward.v")[0], 1.0f);
  EXPECT_EQ(frame.Channel("backward.v")[0], -1.0f);
  EXPECT_EQ(frame.Channel("depth.Z")[0], 4.0f);
  EXPECT_EQ(frame.Channel("N.X")[0], 1.0f);
  // Without the Nuke attribute the same names are tgpt's (y down) ...
  const std::string plain = dir.File("p.exr");
  WriteForeignExr(plain, {{"R", 1}, {"G", 1}, {"B", 1}, {"forward.u", 2}, {"forward.v", -1}});
  ASSERT_TRUE(DetectFile(plain, "auto", &map).ok());
  EXPECT_TRUE(map.is_identity());
  // ... unless the user says otherwise.
  ASSERT_TRUE(DetectFile(plain, "nuke", &map).ok());
  ASSERT_TRUE(ReadMappedFrame(plain, map, &frame).ok());
  EXPECT_EQ(frame.Channel("forward.v")[0], 1.0f);
}

TEST(LayerMap, TgptFilesAreReadUnchanged) {
  ScratchDir dir;
  const std::string path = dir.File("t.exr");
  FrameBuffers f = testing::RandomFrame(3, 2, 7);
  ASSERT_TRUE(WriteFrame(path, f).ok());
  LayerMap map;
  ASSERT_TRUE(DetectFile(path, "auto", &map).ok());
  EXPECT_TRUE(map.is_identity());
  EXPECT_EQ(map.description(), "tgpt");
}

TEST(LayerMap, PartialOrAmbiguousBlenderPassesAreErrors) {
  ScratchDir dir;
  LayerMap map;
  auto pixel = BlenderPixel("ViewLayer");
  pixel.erase("ViewLayer.Vector.W");
  WriteForeignExr(dir.File("v3.exr"), pixel);
  Status s = DetectFile(dir.File("v3.exr"), "auto", &map);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("v3.exr: the Vector pass has channels X Y Z; it needs X Y Z W"),
            std::string::npos)
      << s.message();

  pixel = BlenderPixel("ViewLayer");
  pixel.erase("ViewLayer.Denoising Albedo.G");
  WriteForeignExr(dir.File("a.exr"), pixel);
  s = DetectFile(dir.File("a.exr"), "auto", &map);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("lacks channel 'ViewLayer.Denoising Albedo.G'"), std::string::npos)
      << s.message();

  pixel = BlenderPixel("A");
  pixel.merge(BlenderPixel("B"));
  WriteForeignExr(dir.File("two.exr"), pixel);
  s = DetectFile(dir.File("two.exr"), "auto", &map);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("several view layers (A, B); choose one with --layers blender:A"),
            std::string::npos)
      << s.message();
  ASSERT_TRUE(DetectFile(dir.File("two.exr"), "blender:B", &map).ok());
  EXPECT_EQ(map.sources().at("R").channel, "B.Combined.R");
  EXPECT_FALSE(DetectFile(dir.File("two.exr"), "blender:C", &map).ok());
  EXPECT_FALSE(DetectFile(dir.File("two.exr"), "maya", &map).ok());
}

void WriteText(const std::string& path, const std::string& text) { std::ofstream(path) << text; }

TEST(LayerMap, JsonMapsRenameAndConvert) {
  ScratchDir dir;
  const std::string exr = dir.File("f.exr");
  WriteForeignExr(exr,
                  {{"beauty.r", 1},
                   {"beauty.g", 2},
                   {"beauty.b", 3},
                   {"mv.x", 2},
                   {"mv.y", -1},
                   {"vec.x", -2},
                   {"vec.y", 1},
                   {"vec.z", -2},
                   {"vec.w", 1}});
  const std::string json = dir.File("map.json");
  WriteText(json, R"({"color": ["beauty.r", "beauty.g", "beauty.b"],
                      "forward": ["mv.x", "mv.y"], "motion_y": "up"})");
  LayerMap map;
  ASSERT_TRUE(LayerMap::FromJsonFile(json, &map).ok());
  FrameBuffers frame;
  ASSERT_TRUE(ReadMappedFrame(exr, map, &frame).ok());
  EXPECT_EQ(frame.Channel("B")[0], 3.0f);
  EXPECT_EQ(frame.Channel("forward.v")[0], 1.0f);
  EXPECT_EQ(map.DescribeLayers(),
            (std::vector<std::string>{"color <- beauty.r, beauty.g, beauty.b",
                                      "forward <- mv.x, -mv.y"}));

  WriteText(json, R"({"color": ["beauty.r", "beauty.g", "beauty.b"],
                      "vector": ["vec.x", "vec.y", "vec.z", "vec.w"]})");
  ASSERT_TRUE(LayerMap::FromJsonFile(json, &map).ok());
  ASSERT_TRUE(ReadMappedFrame(exr, map, &frame).ok());
  EXPECT_EQ(frame.Channel("forward.u")[0], 2.0f);
  EXPECT_EQ(frame.Channel("backward.v")[0], -1.0f);
}

TEST(LayerMap, WrongJsonMapsAreOneLineErrors) {
  ScratchDir dir;
  const std::string json = dir.File("bad.json");
  const std::pair<std::string, std::string> cases[] = {
      {R"({"color": ["r", "g", "r"]})", "bad.json: channel 'r' is mapped twice"},
      {R"({"color": ["r", "g"]})", "bad.json: layer 'color' needs an array of 3 channel names"},
      {R"({"color": ["r", "g", "b"], "vector": ["x", "y", "z"]})",
       "layer 'vector' needs an array of 4 channel names"},
      {R"({"colour": ["r", "g", "b"]})", "bad.json: unknown layer 'colour'"},
      {R"({"albedo": ["r", "g", "b"]})", "bad.json: the map has no \"color\" layer"},
      {R"({"color": ["r", "g", "b"], "motion_y": "left"})", "\"motion_y\" is \"up\" or \"down\""},
      {R"({"color": )", "bad.json: not valid JSON"},
      {R"([1, 2])", "bad.json: a layer map is a JSON object"},
  };
  for (const auto& [text, expected] : cases) {
    WriteText(json, text);
    LayerMap map;
    Status s = LayerMap::FromJsonFile(json, &map);
    ASSERT_FALSE(s.ok()) << text;
    EXPECT_NE(s.message().find(expected), std::string::npos) << s.message();
    EXPECT_EQ(s.message().find('\n'), std::string::npos);
  }
  LayerMap map;
  EXPECT_FALSE(LayerMap::FromJsonFile(dir.File("missing.json"), &map).ok());
  // A folder named like a map: one line naming it, not the stream
  // buffer's exception.
  std::filesystem::create_directory(dir.File("folder.json"));
  EXPECT_EQ(LayerMap::FromJsonFile(dir.File("folder.json"), &map).message(),
            dir.File("folder.json") + ": not a regular file");
}

TEST(LayerMap, SequenceNamesTheFileThatLacksAMappedChannel) {
  ScratchDir dir;
  WriteForeignExr(dir.File("s.0001.exr"), BlenderPixel("ViewLayer"));
  auto pixel = BlenderPixel("ViewLayer");
  pixel.erase("ViewLayer.Depth.Z");
  WriteForeignExr(dir.File("s.0002.exr"), pixel);
  SequencePattern pattern;
  ASSERT_TRUE(SequencePattern::Parse(dir.File("s.####.exr"), &pattern).ok());
  FrameSequence seq;
  Status s = FrameSequence::Open(pattern, {1, 2}, {Layer::kColor}, &seq);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("s.0002.exr: missing channel 'ViewLayer.Depth.Z' (tgpt depth.Z"),
            std::string::npos)
      << s.message();
  ASSERT_TRUE(FrameSequence::Open(pattern, {1}, {Layer::kColor, Layer::kForward}, &seq).ok());
  EXPECT_TRUE(seq.header(0).HasLayer(Layer::kBackward));
  FrameBuffers frame;
  ASSERT_TRUE(seq.Read(0, &frame, {"forward.u"}).ok());
  EXPECT_EQ(frame.Channel("forward.u")[0], 2.0f);
  // The tgpt convention forced on a Blender file: the usual missing-layer error.
  s = FrameSequence::Open(pattern, {1}, {Layer::kColor}, &seq, "tgpt");
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("missing layer 'color'"), std::string::npos) << s.message();
}

// The committed Cycles fixture (tests/data/blender, scripts/blender_fixture.py).
TEST(LayerMap, ReadsTheCyclesFixture) {
  const std::string path =
      std::string(TGPT_SOURCE_DIR) + "/tests/data/blender/noisy/frame_0001.exr";
  LayerMap map;
  ASSERT_TRUE(DetectFile(path, "auto", &map).ok());
  EXPECT_EQ(map.description(), "Blender/Cycles multilayer (view layer 'ViewLayer')");
  EXPECT_EQ(map.sources().at("N.X").channel, "ViewLayer.Normal.X");
  EXPECT_EQ(map.sources().at("depth.Z").channel, "ViewLayer.Depth.Z");
  FrameBuffers frame;
  ASSERT_TRUE(ReadMappedFrame(path, map, &frame).ok());
  EXPECT_EQ(frame.width(), 96);
  EXPECT_EQ(frame.height(), 72);
  for (Layer layer : {Layer::kColor,
                      Layer::kForward,
                      Layer::kBackward,
                      Layer::kAlbedo,
                      Layer::kNormal,
                      Layer::kDepth}) {
    EXPECT_TRUE(frame.HasLayer(layer)) << LayerName(layer);
  }
  // Frame 1 is the first of the animation: nothing moved before it.
  double backward = 0, forward = 0;
  for (float v : frame.Channel("backward.u")) backward = std::max(backward, double(std::abs(v)));
  for (float v : frame.Channel("forward.u")) forward = std::max(forward, double(std::abs(v)));
  EXPECT_LT(backward, 1e-3);
  EXPECT_GT(forward, 1.0);
}

// The conventions of io/layer_map.h on real data: in the committed Cycles
// fixture, warping frame k+1 by frame k's forward motion reproduces frame k,
// and it does so better than with either component's sign flipped.
TEST(MotionConventions, CyclesVectorPassAlignsTheFixtureFrames) {
  SequencePattern pattern;
  ASSERT_TRUE(
      SequencePattern::Parse(
          std::string(TGPT_SOURCE_DIR) + "/tests/data/blender/noisy/frame_####.exr", &pattern)
          .ok());
  FrameSequence seq;
  ASSERT_TRUE(
      FrameSequence::Open(pattern, {4, 5, 6}, {Layer::kAlbedo, Layer::kForward}, &seq).ok());
  for (int k = 0; k < 2; ++k) {
    FrameBuffers cur, next;
    ASSERT_TRUE(seq.Read(k, &cur).ok());
    ASSERT_TRUE(seq.Read(k + 1, &next).ok());
    const int w = cur.width(), h = cur.height();
    auto error = [&](float su, float sv) {
      MotionField flow{w, h, {}, {}};
      for (float u : cur.Channel("forward.u")) flow.u.push_back(su * u);
      for (float v : cur.Channel("forward.v")) flow.v.push_back(sv * v);
      double sum = 0;
      int64_t count = 0;
      for (int c = 0; c < 3; ++c) {
        std::vector<float> warped(size_t(w) * h);
        std::vector<uint8_t> inside(warped.size());
        EXPECT_TRUE(WarpByFlow(next.LayerPlanes(Layer::kAlbedo)[c], flow, warped, inside).ok());
        std::span<const float> a = cur.LayerPlanes(Layer::kAlbedo)[c];
        for (size_t i = 0; i < warped.size(); ++i) {
          if (!inside[i]) continue;
          sum += (warped[i] - a[i]) * (warped[i] - a[i]);
          ++count;
        }
      }
      return sum / double(count);
    };
    const double right = error(1, 1);
    EXPECT_LT(right, 0.5 * error(0, 0)) << "frame " << k;
    EXPECT_LT(right, 0.5 * error(-1, 1)) << "frame " << k;
    EXPECT_LT(right, error(1, -1)) << "frame " << k;
  }
}

}  // namespace
}  // namespace tgpt
