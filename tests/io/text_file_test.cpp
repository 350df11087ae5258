#include "io/text_file.h"

#include <gtest/gtest.h>
#include <sys/stat.h>

#include <filesystem>
#include <fstream>

#include "tests/test_util.h"

namespace tgpt {
namespace {

TEST(TextFile, ReadsAFileWhole) {
  testing::ScratchDir dir;
  const std::string path = dir.File("a.json");
  std::ofstream(path, std::ios::binary) << "{\"a\": 1}\n";
  std::string text = "old";
  ASSERT_TRUE(ReadTextFile(path, "the map", &text).ok());
  EXPECT_EQ(text, "{\"a\": 1}\n");
  std::ofstream(dir.File("empty.json"));
  ASSERT_TRUE(ReadTextFile(dir.File("empty.json"), "the map", &text).ok());
  EXPECT_EQ(text, "");
}

TEST(TextFile, WhatIsNotARegularFileIsRefusedByName) {
  testing::ScratchDir dir;
  std::string text;
  EXPECT_EQ(ReadTextFile(dir.File("missing.json"), "the scene file", &text).message(),
            dir.File("missing.json") + ": cannot open the scene file");
  // A folder: reading it threw from the stream buffer, without the name.
  std::filesystem::create_directory(dir.File("d.json"));
  EXPECT_EQ(ReadTextFile(dir.File("d.json"), "the scene file", &text).message(),
            dir.File("d.json") + ": not a regular file");
  // A FIFO would block the reader until something wrote to it.
  ASSERT_EQ(::mkfifo(dir.File("f.json").c_str(), 0600), 0);
  EXPECT_EQ(ReadTextFile(dir.File("f.json"), "the scene file", &text).message(),
            dir.File("f.json") + ": not a regular file");
  // A link to a regular file is that file.
  std::ofstream(dir.File("real.json")) << "{}";
  std::filesystem::create_symlink(dir.File("real.json"), dir.File("link.json"));
  ASSERT_TRUE(ReadTextFile(dir.File("link.json"), "the scene file", &text).ok());
  EXPECT_EQ(text, "{}");
}

}  // namespace
}  // namespace tgpt
