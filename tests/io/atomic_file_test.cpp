// AtomicFile: a file appears whole at Commit() or not at all.
#include "io/atomic_file.h"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <iterator>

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

TEST(AtomicFile, AFifoTargetReceivesTheBytesAndStaysAFifo) {
  // A device or FIFO (`--json /dev/null`, `--out /dev/stdout`, a pipe) is
  // written into, not replaced: a rename would put a regular file in its
  // place, and for root that means /dev/null for every process. A FIFO
  // stands in for the devices, which a test must not risk replacing. Its
  // reader is opened first and does not block, so the writer's open does
  // not either, and a rename in place of the write fails the test instead
  // of hanging it.
  testing::ScratchDir dir;
  const std::string fifo = dir.File("pipe");
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  const int reader = ::open(fifo.c_str(), O_RDONLY | O_NONBLOCK);
  ASSERT_GE(reader, 0);
  Status s;
  {
    AtomicFile file(fifo);
    std::ofstream(file.temp_path()) << "through the pipe";
    s = file.Commit();
  }
  std::string received;
  char buffer[64];
  for (ssize_t n; (n = ::read(reader, buffer, sizeof buffer)) > 0;)
    received.append(buffer, size_t(n));
  ::close(reader);
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_EQ(received, "through the pipe");
  EXPECT_TRUE(fs::is_fifo(fifo));
  EXPECT_EQ(FilesIn(dir.path()), 1);  // the FIFO; no temporary file left
}

TEST(AtomicFile, ALinkToAFileIsFollowedAndStaysALink) {
  // /dev/stdout with stdout redirected to a file is such a link: replacing
  // the link would leave the file empty (and, for root, break /dev/stdout).
  testing::ScratchDir dir;
  fs::create_directory(dir.path() / "real");
  const std::string file = (dir.path() / "real" / "out.txt").string();
  const std::string link = dir.File("link.txt");
  std::ofstream(file) << "old";
  fs::create_symlink(file, link);
  {
    AtomicFile atomic(link);
    EXPECT_EQ(fs::path(atomic.temp_path()).parent_path(), dir.path() / "real");
    std::ofstream(atomic.temp_path()) << "new";
    ASSERT_TRUE(atomic.Commit().ok());
  }
  EXPECT_TRUE(fs::is_symlink(link));
  std::ifstream after(file);
  EXPECT_EQ(std::string(std::istreambuf_iterator<char>(after), {}), "new");
  EXPECT_EQ(FilesIn(dir.path() / "real"), 1);
}

TEST(CheckOutputExtension, GoesByTheNameInAnyCaseAndPassesDevices) {
  testing::ScratchDir dir;
  for (const std::string& name : {"a.exr", "a.0001.EXR", "b.Exr"})
    EXPECT_TRUE(CheckOutputExtension(dir.File(name), {".exr"}, "OpenEXR").ok()) << name;
  EXPECT_TRUE(CheckOutputExtension(dir.File("v.m4v"), {".mp4", ".m4v"}, "MP4").ok());
  for (const std::string& name : {"a.jpg", "a.exr.bak", "exr", ".exr", "a.exr/"}) {
    const Status s = CheckOutputExtension(dir.File(name), {".exr"}, "OpenEXR");
    ASSERT_FALSE(s.ok()) << name;
    EXPECT_EQ(s.message(), dir.File(name) + ": written as OpenEXR, so the name must end in .exr");
  }
  const Status s = CheckOutputExtension(dir.File("v.txt"), {".mp4", ".m4v"}, "H.264 MP4");
  EXPECT_NE(s.message().find("must end in .mp4 or .m4v"), std::string::npos) << s.message();
  // A FIFO (and so /dev/null, /dev/stdout) has no format in its name.
  const std::string fifo = dir.File("pipe");
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  EXPECT_TRUE(CheckOutputExtension(fifo, {".exr"}, "OpenEXR").ok());
  EXPECT_TRUE(CheckOutputExtension("/dev/null", {".exr"}, "OpenEXR").ok());
  // A folder is not a device.
  fs::create_directories(dir.File("d.exr.d"));
  EXPECT_FALSE(CheckOutputExtension(dir.File("d.exr.d"), {".exr"}, "OpenEXR").ok());
}

}  // namespace
}  // namespace tgpt
