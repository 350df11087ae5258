// Byte sizes as users write them, and the memory readings of /proc.
#include "io/memory.h"

#include <gtest/gtest.h>

#include <fstream>
#include <string>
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

// A "Key:   N kB" line of a /proc file, in bytes; 0 when absent.
int64_t ProcKilobytes(const char* file, const std::string& key) {
  std::ifstream in(file);
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind(key + ":", 0) == 0) return std::stoll(line.substr(key.size() + 1)) * 1024;
  }
  return 0;
}

TEST(Memory, ResidentBytesGrowWithTouchedMemory) {
  const int64_t before = ResidentBytes();
  ASSERT_GT(before, 0);
  std::vector<char> reserved;
  reserved.reserve(size_t(256) << 20);           // address space, not resident
  std::vector<char> block(size_t(64) << 20, 1);  // 64 MB, touched
  const int64_t after = ResidentBytes();
  EXPECT_GE(after, before + (int64_t(48) << 20));
  // Resident, not virtual: the untouched reservation is not counted.
  EXPECT_LT(after, ProcKilobytes("/proc/self/status", "VmSize"));
  EXPECT_NEAR(double(after), double(ProcKilobytes("/proc/self/status", "VmRSS")), 16e6);
  EXPECT_EQ(block[12345], 1);
  EXPECT_EQ(reserved.capacity() >= (size_t(256) << 20), true);
}

TEST(Memory, AvailableMemoryIsMemAvailable) {
  const int64_t available = AvailableMemoryBytes();
  EXPECT_GT(available, 0);
  EXPECT_LT(available, ProcKilobytes("/proc/meminfo", "MemTotal"));
  EXPECT_NEAR(double(available), double(ProcKilobytes("/proc/meminfo", "MemAvailable")), 256e6);
}

}  // namespace
}  // namespace tgpt
