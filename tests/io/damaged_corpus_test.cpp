// OpenEXR's corpus of damaged files (../shared/data/openexr-damaged): every
// file gets a one-line error, quickly, with bounded memory; never a crash or
// a hang. The corpus sits beside the project, not in it; without it the test
// skips.
#include <gtest/gtest.h>

#include <filesystem>

#include "io/exr_io.h"
#include "io/stopwatch.h"
#include "tests/test_util.h"

namespace tgpt {
namespace {

namespace fs = std::filesystem;

std::vector<fs::path> CorpusFiles() {
  std::vector<fs::path> files;
  const fs::path data = testing::SharedDataDir();
  if (data.empty() || !fs::is_directory(data / "openexr-damaged")) return files;
  for (const auto& e : fs::directory_iterator(data / "openexr-damaged")) {
    if (e.is_regular_file()) files.push_back(e.path());
  }
  std::sort(files.begin(), files.end());
  return files;
}

TEST(DamagedCorpus, EveryFileIsAnErrorInProcess) {
  const std::vector<fs::path> files = CorpusFiles();
  if (files.empty()) GTEST_SKIP() << "../shared/data/openexr-damaged is absent";
  EXPECT_GE(files.size(), 185u);
  for (const fs::path& file : files) {
    const Stopwatch start;
    FrameBuffers frame;
    Status s = ReadFrame(file.string(), &frame);
    const double seconds = start.Seconds();
    EXPECT_FALSE(s.ok()) << file << " was read";
    EXPECT_NE(s.message().find(file.string()), std::string::npos) << s.message();
    // Not a timing assertion: a hang guard, two orders above what any file takes.
    EXPECT_LT(seconds, 30.0) << file;
  }
}

TEST(DamagedCorpus, TgptInfoGivesOneLineErrorsWithBoundedMemory) {
  const std::vector<fs::path> files = CorpusFiles();
  if (files.empty()) GTEST_SKIP() << "../shared/data/openexr-damaged is absent";
#if defined(TGPT_SANITIZED)
  const std::string limit;  // sanitizers reserve huge virtual ranges
#else
  const std::string limit = "ulimit -v 4194304; ";  // 4 GiB of address space
#endif
  for (const fs::path& file : files) {
    testing::CommandResult r = testing::RunCommand(
        fmt::format("{}timeout 60 '{}' info '{}'", limit, TGPT_BINARY, file.string()));
    EXPECT_EQ(r.exit_code, 1) << file << ": " << r.err;
    EXPECT_EQ(r.err.rfind("tgpt: error: ", 0), 0u) << file << ": " << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << file << ": " << r.err;
    EXPECT_TRUE(r.out.empty()) << file;
  }
}

}  // namespace
}  // namespace tgpt
