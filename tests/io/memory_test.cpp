// Byte sizes as users write them, and the memory readings of /proc.
#include "io/memory.h"

#include <gtest/gtest.h>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "tests/test_util.h"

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
  return std::max<int64_t>(testing::ProcField(file, key), 0) * 1024;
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

TEST(Memory, VirtualSizeCountsAReservationAndPeakResidentATouchedBlock) {
  const int64_t before = VirtualBytes();
  EXPECT_NEAR(double(before), double(ProcKilobytes("/proc/self/status", "VmSize")), 16e6);
  std::vector<char> reserved;
  reserved.reserve(size_t(256) << 20);  // mapped, not touched
  EXPECT_GE(VirtualBytes(), before + (int64_t(240) << 20));
  {
    std::vector<char> block(size_t(64) << 20, 1);
    EXPECT_EQ(block[777], 1);
  }
  // The block is gone, its peak is not.
  EXPECT_GE(PeakResidentBytes(), ResidentBytes());
  EXPECT_GE(PeakResidentBytes(), int64_t(64) << 20);
  EXPECT_NEAR(
      double(PeakResidentBytes()), double(ProcKilobytes("/proc/self/status", "VmHWM")), 16e6);
}

TEST(Memory, TheAddressSpaceLimitIsRlimitAs) {
  struct rlimit limit;
  ASSERT_EQ(getrlimit(RLIMIT_AS, &limit), 0);
  if (limit.rlim_cur == RLIM_INFINITY) {
    EXPECT_EQ(AddressSpaceLimitBytes(), 0);
  } else {
    EXPECT_EQ(AddressSpaceLimitBytes(), int64_t(limit.rlim_cur));
  }
}

TEST(Memory, TheCgroupRoomIsTheTightestOfTheProcessCgroupAndItsParents) {
  // A cgroup v2 tree under a temporary mount: the job's own limit leaves
  // 3000 bytes, its parent's 1000 ("max" and missing files set none); a v1
  // memory controller line is read when there is no v2 line.
  const std::filesystem::path root =
      std::filesystem::temp_directory_path() / ("tgpt-cgroup-" + std::to_string(getpid()));
  std::filesystem::remove_all(root);
  auto write = [&](const std::filesystem::path& file, const std::string& text) {
    std::filesystem::create_directories(file.parent_path());
    std::ofstream(file) << text << "\n";
  };
  write(root / "self", "0::/slurm/job7/step0");
  write(root / "fs/memory.max", "max");
  write(root / "fs/memory.current", "123");
  write(root / "fs/slurm/memory.max", "5000");
  write(root / "fs/slurm/memory.current", "4000");
  write(root / "fs/slurm/job7/memory.max", "8000");
  write(root / "fs/slurm/job7/memory.current", "5000");
  write(root / "fs/slurm/job7/step0/memory.max", "max");
  EXPECT_EQ(CgroupAvailableBytes((root / "self").string(), (root / "fs").string()), 1000);
  write(root / "fs/slurm/memory.max", "max");
  EXPECT_EQ(CgroupAvailableBytes((root / "self").string(), (root / "fs").string()), 3000);
  write(root / "self", "12:cpu,cpuacct:/x\n4:memory:/job9");
  write(root / "fs/memory/job9/memory.limit_in_bytes", "9223372036854771712");  // v1's none
  write(root / "fs/memory/job9/memory.usage_in_bytes", "10");
  EXPECT_EQ(CgroupAvailableBytes((root / "self").string(), (root / "fs").string()), 0);
  write(root / "fs/memory/job9/memory.limit_in_bytes", "2000");
  EXPECT_EQ(CgroupAvailableBytes((root / "self").string(), (root / "fs").string()), 1990);
  EXPECT_EQ(CgroupAvailableBytes((root / "missing").string(), (root / "fs").string()), 0);
  std::filesystem::remove_all(root);
}

TEST(Memory, TheDefaultBudgetIsWhatIsHeldPlusTheSmallerOfTheAvailableMemories) {
  const int64_t budget = DefaultMemoryBudget();
  const int64_t cgroup = CgroupAvailableBytes();
  int64_t free = AvailableMemoryBytes();
  if (cgroup > 0) free = std::min(free, cgroup);
  EXPECT_GT(budget, ResidentBytes());
  EXPECT_NEAR(double(budget), double(ResidentBytes() + free), 256e6);
}

}  // namespace
}  // namespace tgpt
