#include "io/sequence.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "tests/test_util.h"

namespace tgpt {
namespace {

using testing::RandomFrame;
using testing::ScratchDir;

std::vector<int> Frames(const std::string& spec) {
  std::vector<int> frames;
  Status s = ParseFrameList(spec, &frames);
  EXPECT_TRUE(s.ok()) << spec << ": " << s.message();
  return frames;
}

TEST(FrameList, Ranges) {
  EXPECT_EQ(Frames("1-5"), (std::vector<int>{1, 2, 3, 4, 5}));
  EXPECT_EQ(Frames("1-10x2"), (std::vector<int>{1, 3, 5, 7, 9}));
  EXPECT_EQ(Frames("3,5,7"), (std::vector<int>{3, 5, 7}));
  EXPECT_EQ(Frames("0"), (std::vector<int>{0}));
  EXPECT_EQ(Frames("8,1-3"), (std::vector<int>{8, 1, 2, 3}));
  EXPECT_EQ(Frames("4-4"), (std::vector<int>{4}));
  EXPECT_EQ(Frames("0-9x20"), (std::vector<int>{0}));
}

TEST(FrameList, MalformedListsAreErrors) {
  for (const char* bad : {"",
                          ",",
                          "1,",
                          ",1",
                          "a",
                          "1-",
                          "-3",
                          "5-1",
                          "1-10x0",
                          "1-10x",
                          "1-10xa",
                          "1--3",
                          "1-3-5",
                          "1.5",
                          "1 2",
                          "3,3",
                          "1-3,2",
                          "99999999999",
                          "0-2000000000"}) {
    std::vector<int> frames;
    Status s = ParseFrameList(bad, &frames);
    EXPECT_FALSE(s.ok()) << "'" << bad << "' parsed";
    EXPECT_NE(s.message().find("frame list"), std::string::npos) << s.message();
  }
}

TEST(SequencePattern, PrintfAndHashPlaceholders) {
  SequencePattern p;
  ASSERT_TRUE(SequencePattern::Parse("out/name.%04d.exr", &p).ok());
  EXPECT_EQ(p.Path(7), "out/name.0007.exr");
  EXPECT_EQ(p.Path(12345), "out/name.12345.exr");
  ASSERT_TRUE(SequencePattern::Parse("out/name.####.exr", &p).ok());
  EXPECT_EQ(p.Path(42), "out/name.0042.exr");
  ASSERT_TRUE(SequencePattern::Parse("f%d.exr", &p).ok());
  EXPECT_EQ(p.Path(3), "f3.exr");
  ASSERT_TRUE(SequencePattern::Parse("single.exr", &p).ok());
  EXPECT_TRUE(p.is_single_file());
  EXPECT_EQ(p.Path(9), "single.exr");
}

TEST(SequencePattern, MalformedPatternsAreErrors) {
  for (const char* bad : {"",
                          "a.%s.exr",
                          "a.%4d.exr",
                          "a.%0d.exr",
                          "a.%04.exr",
                          "a.%04d.%04d.exr",
                          "a.##.##.exr",
                          "a.%04d.#.exr",
                          "a.%010d.exr",
                          "a.%"}) {
    SequencePattern p;
    EXPECT_FALSE(SequencePattern::Parse(bad, &p).ok()) << bad;
  }
}

TEST(SequencePattern, ListsFramesOnDisk) {
  ScratchDir dir;
  for (int f : {3, 1, 10}) {
    ASSERT_TRUE(WriteFrame(dir.File(fmt::format("seq.{:04d}.exr", f)), RandomFrame(2, 2, f)).ok());
  }
  // Not frames of the pattern: another padding, another prefix, another suffix.
  ASSERT_TRUE(WriteFrame(dir.File("seq.05.exr"), RandomFrame(2, 2, 0)).ok());
  ASSERT_TRUE(WriteFrame(dir.File("other.0002.exr"), RandomFrame(2, 2, 0)).ok());
  // (A frame is written only under an .exr name, so the backup is a copy.)
  std::filesystem::copy_file(dir.File("seq.0001.exr"), dir.File("seq.0004.exr.bak"));
  SequencePattern p;
  ASSERT_TRUE(SequencePattern::Parse(dir.File("seq.####.exr"), &p).ok());
  std::vector<int> frames;
  ASSERT_TRUE(p.ListFrames(&frames).ok());
  EXPECT_EQ(frames, (std::vector<int>{1, 3, 10}));
  ASSERT_TRUE(ResolveFrames(p, "", &frames).ok());
  EXPECT_EQ(frames.size(), 3u);
  ASSERT_TRUE(ResolveFrames(p, "1-3x2", &frames).ok());
  EXPECT_EQ(frames, (std::vector<int>{1, 3}));
  SequencePattern none;
  ASSERT_TRUE(SequencePattern::Parse(dir.File("nothing.%04d.exr"), &none).ok());
  Status s = ResolveFrames(none, "", &frames);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("no matching files"), std::string::npos);
}

TEST(FrameSequence, MissingFileIsNamed) {
  ScratchDir dir;
  for (int f : {1, 2, 4}) {
    ASSERT_TRUE(WriteFrame(dir.File(fmt::format("s.{:04d}.exr", f)), RandomFrame(4, 3, f)).ok());
  }
  SequencePattern p;
  ASSERT_TRUE(SequencePattern::Parse(dir.File("s.%04d.exr"), &p).ok());
  FrameSequence seq;
  Status s = FrameSequence::Open(p, {1, 2, 3, 4}, {Layer::kColor}, &seq);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("s.0003.exr: no such file"), std::string::npos) << s.message();
  ASSERT_TRUE(FrameSequence::Open(p, {1, 2, 4}, {Layer::kColor, Layer::kDx}, &seq).ok());
  EXPECT_EQ(seq.size(), 3);
  EXPECT_EQ(seq.width(), 4);
  FrameBuffers frame;
  ASSERT_TRUE(seq.Read(2, &frame).ok());
  EXPECT_EQ(frame.metadata().seed, 4);
}

TEST(FrameSequence, DroppedLayerIsNamed) {
  ScratchDir dir;
  FrameBuffers frame = RandomFrame(4, 3, 1);
  ASSERT_TRUE(WriteFrame(dir.File("s.0001.exr"), frame).ok());
  frame.RemoveChannel("dy.G");
  ASSERT_TRUE(WriteFrame(dir.File("s.0002.exr"), frame).ok());
  SequencePattern p;
  ASSERT_TRUE(SequencePattern::Parse(dir.File("s.%04d.exr"), &p).ok());
  FrameSequence seq;
  Status s = FrameSequence::Open(p, {1, 2}, {Layer::kColor, Layer::kDx, Layer::kDy}, &seq);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("s.0002.exr: missing layer 'dy' (channels dy.G)"), std::string::npos)
      << s.message();
}

TEST(FrameSequence, SizeMismatchIsNamed) {
  ScratchDir dir;
  ASSERT_TRUE(WriteFrame(dir.File("s.0001.exr"), RandomFrame(4, 3, 1)).ok());
  ASSERT_TRUE(WriteFrame(dir.File("s.0002.exr"), RandomFrame(5, 3, 2)).ok());
  SequencePattern p;
  ASSERT_TRUE(SequencePattern::Parse(dir.File("s.%04d.exr"), &p).ok());
  FrameSequence seq;
  Status s = FrameSequence::Open(p, {1, 2}, {}, &seq);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("s.0002.exr: size 5x3 differs from 4x3"), std::string::npos)
      << s.message();
}

TEST(CheckOutputsAreNotInputs, RefusesOverwritingAnInput) {
  ScratchDir dir;
  const std::string in = dir.File("in.exr");
  EXPECT_TRUE(CheckOutputsAreNotInputs({in}, {dir.File("out.exr")}).ok());
  Status s = CheckOutputsAreNotInputs({in}, {(dir.path() / "." / "in.exr").string()});
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("refusing to overwrite an input"), std::string::npos);
}

}  // namespace
}  // namespace tgpt
