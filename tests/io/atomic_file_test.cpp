// AtomicFile: a file appears whole at Commit() or not at all.
#include "io/atomic_file.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "tests/test_util.h"

namespace tgpt {
namespace {

namespace fs = std::filesystem;

int FilesIn(const fs::path& dir) {
  int n = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(dir)) ++n;
  return n;
}

TEST(AtomicFile, CommitRenamesAndLeavesNothingElse) {
  testing::ScratchDir dir;
  const std::string path = dir.File("out.txt");
  {
    std::ofstream(path) << "old";
    AtomicFile file(path);
    EXPECT_EQ(fs::path(file.temp_path()).parent_path(), dir.path());
    EXPECT_NE(file.temp_path(), path);
    std::ofstream(file.temp_path()) << "new";
    // Until Commit the old content is what a reader sees.
    std::ifstream before(path);
    EXPECT_EQ(std::string(std::istreambuf_iterator<char>(before), {}), "old");
    ASSERT_TRUE(file.Commit().ok());
  }
  std::ifstream after(path);
  EXPECT_EQ(std::string(std::istreambuf_iterator<char>(after), {}), "new");
  EXPECT_EQ(FilesIn(dir.path()), 1);
}

TEST(AtomicFile, AnUncommittedFileIsRemoved) {
  testing::ScratchDir dir;
  {
    AtomicFile file(dir.File("out.txt"));
    std::ofstream(file.temp_path()) << "partial";
    EXPECT_EQ(FilesIn(dir.path()), 1);
  }
  EXPECT_EQ(FilesIn(dir.path()), 0);  // no partial file, no target
}

TEST(AtomicFile, TwoWritersOfOnePathDoNotShareATemporaryFile) {
  testing::ScratchDir dir;
  AtomicFile a(dir.File("x.exr")), b(dir.File("x.exr"));
  EXPECT_NE(a.temp_path(), b.temp_path());
}

TEST(AtomicFile, ACommitThatCannotRenameNamesThePath) {
  testing::ScratchDir dir;
  AtomicFile file(dir.File("missing/out.txt"));
  const Status s = file.Commit();  // nothing was written
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("missing/out.txt"), std::string::npos) << s.message();
}

}  // namespace
}  // namespace tgpt
