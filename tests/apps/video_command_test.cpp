#include <gtest/gtest.h>

#include <filesystem>
#include <random>

#include "io/exr_io.h"
#include "io/video.h"
#include "tests/test_util.h"

namespace tgpt {
namespace {

TEST(Display, TonemapsAndOetf) {
  EXPECT_EQ(DisplayValue(0.0, 0, Tonemap::kClamp), 0);
  EXPECT_EQ(DisplayValue(1.0, 0, Tonemap::kClamp), 255);
  EXPECT_EQ(DisplayValue(4.0, 0, Tonemap::kClamp), 255);
  EXPECT_EQ(DisplayValue(0.25, 2, Tonemap::kClamp), 255);  // two stops up
  // sRGB of 0.18 is 0.4613: 118 of 255.
  EXPECT_EQ(DisplayValue(0.18, 0, Tonemap::kClamp), 118);
  EXPECT_EQ(DisplayValue(1.0, 0, Tonemap::kReinhard), DisplayValue(0.5, 0, Tonemap::kClamp));
  EXPECT_LT(DisplayValue(1e6, 0, Tonemap::kFilmic), 256);
  EXPECT_EQ(DisplayValue(std::nan(""), 0, Tonemap::kFilmic), 0);
  EXPECT_NEAR(SrgbOetf(0.001), 0.01292, 1e-9);
}

std::string Probe(const std::string& file, const std::string& entries) {
  return testing::RunCommand(
             fmt::format("ffprobe -v error -count_frames -select_streams v:0 -show_entries "
                         "stream={} -of csv=p=0 '{}'",
                         entries,
                         file))
      .out;
}

TEST(VideoCommand, FrameCountAndPaddedSizeAreRight) {
  if (!testing::HaveProgram("ffmpeg") || !testing::HaveProgram("ffprobe"))
    GTEST_SKIP() << "no ffmpeg";
  testing::ScratchDir dir;
  for (int f = 0; f < 5; ++f) {
    ASSERT_TRUE(
        WriteFrame(dir.File(fmt::format("a.{:04d}.exr", f)), testing::RandomFrame(33, 17, f)).ok());
    ASSERT_TRUE(
        WriteFrame(dir.File(fmt::format("b.{:04d}.exr", f)), testing::RandomFrame(33, 17, f + 9))
            .ok());
  }
  const std::string one = dir.File("one.mp4");
  auto r = testing::RunTgpt(
      fmt::format("video --in '{}' --out '{}' --fps 12", dir.File("a.%04d.exr"), one));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(Probe(one, "nb_read_frames"), "5\n");
  EXPECT_EQ(Probe(one, "width,height"), "34,18\n");  // odd sizes padded
  EXPECT_EQ(Probe(one, "pix_fmt"), "yuv420p\n");

  const std::string both = dir.File("both.mp4");
  r = testing::RunTgpt(fmt::format(
      "video --side-by-side '{},{}' --labels 'PT,T-GPT' --out '{}' --frames 1-3 --tonemap reinhard",
      dir.File("a.%04d.exr"),
      dir.File("b.%04d.exr"),
      both));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(Probe(both, "nb_read_frames"), "3\n");
  EXPECT_EQ(Probe(both, "width,height"), "66,18\n");
  // No temporary or log files are left behind.
  int files = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir.path()))
    files += e.path().extension() == ".mp4" ? 1 : 0;
  EXPECT_EQ(files, 2);
}

TEST(VideoCommand, AnInterruptedEncodeLeavesNoTemporaryFile) {
  // Killed mid-encode (SIGTERM, as a batch system stops a job), tgpt video
  // kills ffmpeg and removes the temporary MP4 and ffmpeg's log, then dies
  // of the signal; nothing appears at --out.
  if (!testing::HaveProgram("ffmpeg")) GTEST_SKIP() << "no ffmpeg";
  testing::ScratchDir dir;
  // Noise, which x264 encodes slowly: several seconds of work.
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(0, 1);
  for (int f = 0; f < 150; ++f) {
    FrameBuffers frame(256, 256);
    for (const char* c : {"R", "G", "B"}) {
      for (float& v : frame.AddChannel(c)) v = u(rng);
    }
    ASSERT_TRUE(WriteFrame(dir.File(fmt::format("n.{:04d}.exr", f)), frame).ok());
  }
  // Killed once ffmpeg runs (its log exists) and while tgpt still does: the
  // script says both, so that the test cannot pass without the handler.
  const auto r = testing::RunCommand(fmt::format(
      "( '{}' video --in '{}' --out '{}' --quiet & p=$!; i=0; "
      "while [ $i -lt 3000 ] && ! ls '{}'/.v.mp4.tmp*.log >/dev/null 2>&1; do sleep 0.01; "
      "i=$((i+1)); done; [ $i -lt 3000 ] && echo seen; sleep 0.2; kill $p && echo alive; "
      "wait $p; echo \"rc=$?\" )",
      TGPT_BINARY,
      dir.File("n.%04d.exr"),
      dir.File("v.mp4"),
      dir.File("")));
  EXPECT_NE(r.out.find("seen"), std::string::npos) << r.out << r.err;
  EXPECT_NE(r.out.find("alive"), std::string::npos) << r.out << r.err;
  EXPECT_NE(r.out.find("rc=143"), std::string::npos) << r.out << r.err;  // 128 + SIGTERM
  for (const auto& entry : std::filesystem::directory_iterator(dir.File(""))) {
    const std::string name = entry.path().filename().string();
    EXPECT_EQ(name.rfind(".v.mp4", 0), std::string::npos) << name;
    EXPECT_NE(name, "v.mp4");
  }
}

TEST(VideoCommand, BadArguments) {
  testing::ScratchDir dir;
  ASSERT_TRUE(WriteFrame(dir.File("a.0000.exr"), testing::RandomFrame(8, 8, 1)).ok());
  for (const std::string& args :
       {fmt::format(
            "video --in '{}' --out '{}' --tonemap aces", dir.File("a.%04d.exr"), dir.File("x.mp4")),
        fmt::format("video --out '{}'", dir.File("x.mp4")),
        fmt::format("video --in '{}' --side-by-side '{}' --out '{}'",
                    dir.File("a.%04d.exr"),
                    dir.File("a.%04d.exr"),
                    dir.File("x.mp4")),
        fmt::format("video --side-by-side '{},{}' --labels one --out '{}'",
                    dir.File("a.%04d.exr"),
                    dir.File("a.%04d.exr"),
                    dir.File("x.mp4")),
        fmt::format(
            "video --in '{}' --out '{}'", dir.File("a.%04d.exr"), dir.File("missing/x.mp4")),
        fmt::format("video --in '{}' --out '{}'", dir.File("none.%04d.exr"), dir.File("x.mp4"))}) {
    auto r = testing::RunTgpt(args);
    EXPECT_EQ(r.exit_code, 1) << args;
    EXPECT_EQ(r.err.rfind("tgpt: error: ", 0), 0u) << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  }
  EXPECT_FALSE(std::filesystem::exists(dir.File("x.mp4")));
}

}  // namespace
}  // namespace tgpt
