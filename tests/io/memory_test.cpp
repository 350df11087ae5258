// Byte sizes as users write them, and the memory readings of /proc.
#include "io/memory.h"

#include <gtest/gtest.h>

#include <vector>

namespace tgpt {
namespace {

TEST(Memory, SizesParseWithBinaryUnits) {
  int64_t b = 0;
  ASSERT_TRUE(ParseByteSize("4096", &b).ok());
  EXPECT_EQ(b, 4096);
  ASSERT_TRUE(ParseByteSize("8G", &b).ok());
  EXPECT_EQ(b, int64_t(8) << 30);
  ASSERT_TRUE(ParseByteSize("1.5g", &b).ok());
  EXPECT_EQ(b, int64_t(3) << 29);
  ASSERT_TRUE(ParseByteSize("512MB", &b).ok());
  EXPECT_EQ(b, int64_t(512) << 20);
  ASSERT_TRUE(ParseByteSize("2T", &b).ok());
  EXPECT_EQ(b, int64_t(2) << 40);
  for (const char* bad : {"", "G", "-1G", "0", "8X", "8GiB", "nan", "inf", "1e30"}) {
    const Status s = ParseByteSize(bad, &b);
    EXPECT_FALSE(s.ok()) << bad;
    EXPECT_NE(s.message().find("not a size"), std::string::npos) << s.message();
  }
}

TEST(Memory, ResidentBytesGrowWithTouchedMemory) {
  const int64_t before = ResidentBytes();
  ASSERT_GT(before, 0);
  std::vector<char> block(size_t(64) << 20, 1);  // 64 MB, touched
  EXPECT_GE(ResidentBytes(), before + (int64_t(48) << 20));
  EXPECT_GT(AvailableMemoryBytes(), 0);
  EXPECT_EQ(block[12345], 1);
}

}  // namespace
}  // namespace tgpt
