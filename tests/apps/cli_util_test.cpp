// apps/cli_util.h's progress bar as a terminal shows it: drawn and
// cleared on a TTY, silent with --quiet, and never sharing its line with a
// message or an error printed while it is drawn.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <string>

#include "io/exr_io.h"
#include "tests/test_util.h"

namespace tgpt {
namespace {

constexpr char kClear[] = "\r\033[K";

// Whether every "tgpt:" in `out` starts a line of the terminal: at the
// start, after a newline, or after the bar's clear sequence.
::testing::AssertionResult MessagesStartLines(const std::string& out) {
  for (size_t at = out.find("tgpt:"); at != std::string::npos; at = out.find("tgpt:", at + 1)) {
    const bool after_newline = at == 0 || out[at - 1] == '\n';
    const bool after_clear = at >= 4 && out.compare(at - 4, 4, kClear) == 0;
    if (!after_newline && !after_clear) {
      return ::testing::AssertionFailure()
             << "message at byte " << at << " shares a line: " << ::testing::PrintToString(out);
    }
  }
  return ::testing::AssertionSuccess();
}

// RunTgptOnTerminal, skipping the test where there is no pseudo-terminal.
#define RUN_ON_TERMINAL(result, arguments)                  \
  do {                                                      \
    result = testing::RunTgptOnTerminal(arguments);         \
    if (result.exit_code == -1) GTEST_SKIP() << result.err; \
  } while (0)

std::string Scene() { return fmt::format("{}/data/scenes/cornell.json", TGPT_SOURCE_DIR); }

TEST(ProgressBar, DrawnAndClearedOnATerminalSilentWhenQuiet) {
  testing::ScratchDir dir;
  const std::string args = fmt::format(
      "render '{}' --width 8 --height 8 --spp 1 --frames 0-1 "
      "--out '{}'",
      Scene(),
      dir.File("f.%04d.exr"));
  testing::CommandResult r;
  RUN_ON_TERMINAL(r, args);
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  EXPECT_NE(r.out.find("render [###############...............] 1/2"), std::string::npos)
      << r.out << r.err;
  EXPECT_NE(r.out.find("] 2/2"), std::string::npos) << r.out << r.err;
  // Cleared at the end: nothing of the bar is left on the line.
  EXPECT_EQ(r.out.rfind(kClear), r.out.size() - 4) << ::testing::PrintToString(r.out);

  RUN_ON_TERMINAL(r, args + " --quiet");
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  EXPECT_EQ(r.out, "");
  // Not a terminal: silent too.
  r = testing::RunTgpt(args);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.err, "");
}

TEST(ProgressBar, AnErrorWhileRenderingIsALineOfItsOwn) {
  testing::ScratchDir dir;
  // The folder is missing: the first frame's write fails, after the bar is drawn.
  testing::CommandResult r;
  RUN_ON_TERMINAL(r,
                  fmt::format("render '{}' --width 8 --height 8 --spp 1 --frames 0-1 --out '{}'",
                              Scene(),
                              dir.File("missing/f.%04d.exr")));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.out.find("render ["), std::string::npos) << r.out << r.err;
  EXPECT_NE(r.out.find("tgpt: error: "), std::string::npos) << r.out << r.err;
  EXPECT_TRUE(MessagesStartLines(r.out));
}

// Frames 0 and 1 of a random sequence, frame 1 cut short after its header,
// so that opening the sequence succeeds and reading frame 1 fails.
std::string WriteSequenceWithDamagedSecondFrame(const testing::ScratchDir& dir) {
  for (int f = 0; f < 2; ++f) {
    EXPECT_TRUE(WriteFrame(dir.File(fmt::format("s.{:04d}.exr", f)),
                           testing::RandomFrame(16, 12, uint32_t(10 + f)))
                    .ok());
  }
  const std::string second = dir.File("s.0001.exr");
  std::filesystem::resize_file(second, std::filesystem::file_size(second) / 2);
  return dir.File("s.%04d.exr");
}

TEST(ProgressBar, AnErrorWhileScoringIsALineOfItsOwn) {
  testing::ScratchDir dir;
  const std::string damaged = WriteSequenceWithDamagedSecondFrame(dir);
  for (int f = 0; f < 2; ++f) {
    ASSERT_TRUE(WriteFrame(dir.File(fmt::format("r.{:04d}.exr", f)),
                           testing::RandomFrame(16, 12, uint32_t(20 + f)))
                    .ok());
  }
  testing::CommandResult r;
  RUN_ON_TERMINAL(r,
                  fmt::format("metrics --ref '{}' --test '{}'", dir.File("r.%04d.exr"), damaged));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.out.find("metrics ["), std::string::npos) << r.out << r.err;
  EXPECT_NE(r.out.find("tgpt: error: " + dir.File("s.0001.exr")), std::string::npos)
      << r.out << r.err;
  EXPECT_TRUE(MessagesStartLines(r.out));
}

TEST(ProgressBar, AnErrorWhileEncodingIsALineOfItsOwn) {
  if (!testing::HaveProgram("ffmpeg")) GTEST_SKIP() << "ffmpeg is not on the PATH";
  testing::ScratchDir dir;
  const std::string damaged = WriteSequenceWithDamagedSecondFrame(dir);
  testing::CommandResult r;
  RUN_ON_TERMINAL(r, fmt::format("video --in '{}' --out '{}'", damaged, dir.File("v.mp4")));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.out.find("video ["), std::string::npos) << r.out << r.err;
  EXPECT_NE(r.out.find("tgpt: error: " + dir.File("s.0001.exr")), std::string::npos)
      << r.out << r.err;
  EXPECT_TRUE(MessagesStartLines(r.out));
  EXPECT_FALSE(std::filesystem::exists(dir.File("v.mp4")));
}

TEST(ProgressBar, AMessageWhileReconstructingIsALineOfItsOwnAndTheBarReturns) {
  testing::ScratchDir dir;
  for (int f = 0; f < 2; ++f) {
    FrameBuffers frame = testing::RandomFrame(6, 5, uint32_t(30 + f));
    frame.Channel("G")[3] = std::nanf("");
    ASSERT_TRUE(WriteFrame(dir.File(fmt::format("n.{:04d}.exr", f)), frame).ok());
  }
  testing::CommandResult r;
  RUN_ON_TERMINAL(r,
                  fmt::format("reconstruct --in '{}' --out '{}' --solver cg --temporal --sanitize",
                              dir.File("n.%04d.exr"),
                              dir.File("o.%04d.exr")));
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  // One window of both frames, whose note has a line for each.
  const size_t message = r.out.find("tgpt: " + dir.File("n.0000.exr") + ": set 1 non-finite");
  ASSERT_NE(message, std::string::npos) << r.out << r.err;
  EXPECT_NE(r.out.find("tgpt: " + dir.File("n.0001.exr") + ": set 1 non-finite", message),
            std::string::npos)
      << r.out << r.err;
  EXPECT_TRUE(MessagesStartLines(r.out));
  // The message ends its line, and the bar is drawn again after it.
  const size_t redrawn = r.out.find("reconstruct [", message);
  ASSERT_NE(redrawn, std::string::npos) << r.out << r.err;
  EXPECT_NE(r.out.substr(message, redrawn - message).find('\n'), std::string::npos)
      << r.out << r.err;
}

}  // namespace
}  // namespace tgpt
