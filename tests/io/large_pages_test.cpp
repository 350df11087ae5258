// The global operator new's large blocks: advised before their first
// touch, counted; its failure path.
#include "io/large_pages.h"

#include <gtest/gtest.h>

#include <cstddef>
#include <cstdint>
#include <fstream>
#include <new>
#include <sstream>
#include <string>
#include <vector>

namespace tgpt {
namespace {

#if defined(__SANITIZE_ADDRESS__)
#define TGPT_SKIP_UNDER_ASAN() GTEST_SKIP() << "AddressSanitizer supplies operator new"
#else
#define TGPT_SKIP_UNDER_ASAN() (void)0
#endif

TEST(LargePages, ABigBlockIsCountedASmallOneIsNot) {
  TGPT_SKIP_UNDER_ASAN();
  const int64_t before = LargeBlocksAllocated();
  std::vector<float> small((kLargeBlockBytes - 64) / sizeof(float));
  EXPECT_EQ(LargeBlocksAllocated(), before);
  std::vector<float> big(kLargeBlockBytes / sizeof(float));
  EXPECT_EQ(LargeBlocksAllocated(), before + 1);
  // new[] goes through the replaced operator new too.
  auto* array = new float[kLargeBlockBytes];
  asm volatile("" : : "g"(array) : "memory");  // the allocation may not be elided
  EXPECT_EQ(LargeBlocksAllocated(), before + 2);
  delete[] array;
}

// The kernel's THP mode: the bracketed word of the sysfs file, "" when absent.
std::string ThpMode() {
  std::ifstream in("/sys/kernel/mm/transparent_hugepage/enabled");
  std::string text;
  std::getline(in, text);
  const size_t open = text.find('['), close = text.find(']');
  if (open == std::string::npos || close == std::string::npos) return "";
  return text.substr(open + 1, close - open - 1);
}

// The first address at or after `p` that is a multiple of `alignment`.
const char* AlignUp(const char* p, size_t alignment) {
  const auto a = reinterpret_cast<uintptr_t>(p);
  return reinterpret_cast<const char*>((a + alignment - 1) / alignment * alignment);
}

// Field `key` ("AnonHugePages", "THPeligible") of the /proc/self/smaps
// mapping that holds `address`: the number before any unit (kB for sizes);
// -1 when no mapping holds it or it has no such field.
int64_t SmapsField(const void* address, const std::string& key) {
  const auto a = reinterpret_cast<uintptr_t>(address);
  std::ifstream in("/proc/self/smaps");
  std::string line;
  bool inside = false;
  while (std::getline(in, line)) {
    uintptr_t begin = 0, end = 0;
    char dash = 0;
    std::istringstream header(line);
    if (header >> std::hex >> begin >> dash >> end && dash == '-') {
      inside = begin <= a && a < end;
      continue;
    }
    if (inside && line.rfind(key + ":", 0) == 0) return std::stoll(line.substr(key.size() + 1));
  }
  return -1;
}

// The THP mode, or a skip where huge pages are off.
#define TGPT_REQUIRE_THP(mode)                                              \
  const std::string mode = ThpMode();                                       \
  if (mode != "madvise" && mode != "always") {                              \
    GTEST_SKIP() << "transparent huge pages are '" << mode                  \
                 << "' here (/sys/kernel/mm/transparent_hugepage/enabled)"; \
  }

TEST(LargePages, ABigBlockIsOnHugePagesWhereTheKernelGivesThem) {
  TGPT_SKIP_UNDER_ASAN();
  TGPT_REQUIRE_THP(mode);
  // 32 MiB, written by the value-initialisation: sixteen huge pages.
  std::vector<char> big(size_t(32) << 20);
  const int64_t huge_kb = SmapsField(AlignUp(big.data(), kHugePageBytes), "AnonHugePages");
  ASSERT_GE(huge_kb, 0) << "no mapping holds the block";
  EXPECT_GT(huge_kb, 0) << "the block is on 4 KiB pages (mode " << mode << ")";
}

// THPeligible says whether the kernel may back a mapping with huge pages,
// whether or not it finds free ones. (Whether a small block's pages are
// advised depends on what glibc did with the memory before, so only the
// count test above speaks for small blocks.)
TEST(LargePages, ThePagesInsideABigBlockAreAdvised) {
  TGPT_SKIP_UNDER_ASAN();
  TGPT_REQUIRE_THP(mode);
  std::vector<char> big(size_t(8) << 20);
  EXPECT_EQ(SmapsField(AlignUp(big.data(), kHugePageBytes), "THPeligible"), 1) << mode;
  EXPECT_EQ(SmapsField(&big.back() - 4096, "THPeligible"), 1) << mode;
}

TEST(LargePages, AFailedAllocationCallsTheNewHandlerThenThrows) {
  TGPT_SKIP_UNDER_ASAN();
  static int calls = 0;
  calls = 0;
  std::set_new_handler([] {
    ++calls;
    std::set_new_handler(nullptr);  // the next failure throws
  });
  // More than any address space: aligned_alloc fails at once.
  EXPECT_THROW(static_cast<void>(::operator new(size_t(1) << 62)), std::bad_alloc);
  EXPECT_EQ(calls, 1);
  EXPECT_THROW(static_cast<void>(::operator new(size_t(1) << 62)), std::bad_alloc);
  EXPECT_EQ(calls, 1);
  // Sizes near the end of the address space.
  for (size_t bytes : {SIZE_MAX, SIZE_MAX - 4096, SIZE_MAX - kHugePageBytes + 1}) {
    EXPECT_THROW(static_cast<void>(::operator new(bytes)), std::bad_alloc) << bytes;
  }
}

}  // namespace
}  // namespace tgpt
