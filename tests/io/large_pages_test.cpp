// The global operator new's large blocks: counted, their own pages advised
// before the first touch and no page outside them; its failure path.
#include "io/large_pages.h"

#include <gtest/gtest.h>
#include <malloc.h>

#include <cstddef>
#include <cstdint>
#include <fstream>
#include <new>
#include <sstream>
#include <string>
#include <vector>

#include "tests/test_util.h"

namespace tgpt {
namespace {

#if defined(TGPT_SANITIZED) || defined(__SANITIZE_ADDRESS__)
#define TGPT_SKIP_IF_SANITIZED() GTEST_SKIP() << "the sanitizer supplies operator new"
#else
#define TGPT_SKIP_IF_SANITIZED() (void)0
#endif

TEST(LargePages, ABigBlockIsCountedASmallOneIsNot) {
  TGPT_SKIP_IF_SANITIZED();
  if (const char* v = std::getenv("TGPT_HUGE_PAGES"); v && std::string(v) == "0") {
    GTEST_SKIP() << "TGPT_HUGE_PAGES=0 turns the advice off";
  }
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

// The first address at or after `p` that is a multiple of `alignment`.
const char* AlignUp(const char* p, size_t alignment) {
  const auto a = reinterpret_cast<uintptr_t>(p);
  return reinterpret_cast<const char*>((a + alignment - 1) / alignment * alignment);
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

// The advice is visible only where the kernel honours it and nothing else
// advises every mapping: THP in "madvise" mode, not disabled for this
// process (prctl PR_SET_THP_DISABLE), smaps with THPeligible (Linux 5.0+).
#define TGPT_REQUIRE_MADVISE_THP()                                                         \
  do {                                                                                     \
    TGPT_SKIP_IF_SANITIZED();                                                              \
    const std::string mode = ThpMode();                                                    \
    if (mode != "madvise") {                                                               \
      GTEST_SKIP() << "transparent huge pages are '" << mode                               \
                   << "' here (/sys/kernel/mm/transparent_hugepage/enabled), not madvise"; \
    }                                                                                      \
    if (testing::ProcField("/proc/self/status", "THP_enabled") == 0) {                     \
      GTEST_SKIP() << "THP is disabled for this process (/proc/self/status)";              \
    }                                                                                      \
    if (const char* v = std::getenv("TGPT_HUGE_PAGES"); v && std::string(v) == "0") {      \
      GTEST_SKIP() << "TGPT_HUGE_PAGES=0 turns the advice off";                            \
    }                                                                                      \
    std::vector<char> probe(size_t(1) << 21);                                              \
    if (SmapsField(AlignUp(probe.data(), 4096), "THPeligible") < 0) {                      \
      GTEST_SKIP() << "/proc/self/smaps has no THPeligible";                               \
    }                                                                                      \
  } while (0)

// THPeligible says whether the kernel may back a mapping with huge pages,
// whether or not it finds free ones. The block is mapped on its own (a
// mmap threshold below its size), so the page holding malloc's header is
// the block's alone to leave unadvised.
TEST(LargePages, ABigBlocksPagesAreAdvisedAndNoPageOutsideIt) {
  TGPT_REQUIRE_MADVISE_THP();
  ASSERT_EQ(mallopt(M_MMAP_THRESHOLD, 1 << 20), 1);
  std::vector<char> big(size_t(8) << 20);
  EXPECT_EQ(SmapsField(AlignUp(big.data(), kHugePageBytes), "THPeligible"), 1);
  EXPECT_EQ(SmapsField(AlignUp(big.data(), 4096), "THPeligible"), 1);
  EXPECT_EQ(SmapsField(&big.back() - 4096, "THPeligible"), 1);
  // The page that holds malloc's header, before the block's first byte.
  EXPECT_EQ(SmapsField(big.data() - 1, "THPeligible"), 0);
}

// The kernel backs an advised block with huge pages when it has free ones;
// where it had none (thp_fault_fallback rose), the test cannot tell.
TEST(LargePages, ABigBlockIsOnHugePagesWhereTheKernelHasThem) {
  TGPT_REQUIRE_MADVISE_THP();
  const int64_t fallbacks = testing::ProcField("/proc/vmstat", "thp_fault_fallback");
  // 32 MiB, written by the value-initialisation: at least fifteen whole
  // huge pages inside it.
  std::vector<char> big(size_t(32) << 20);
  const int64_t huge_kb = SmapsField(AlignUp(big.data(), kHugePageBytes), "AnonHugePages");
  if (testing::ProcField("/proc/vmstat", "thp_fault_fallback") > fallbacks) {
    GTEST_SKIP() << "the kernel had no free huge pages (thp_fault_fallback rose)";
  }
  ASSERT_GE(huge_kb, 0) << "no mapping holds the block";
  EXPECT_GT(huge_kb, 0) << "the block is on 4 KiB pages";
}

// Run by ctest a second time with TGPT_HUGE_PAGES=0 (tests/CMakeLists.txt,
// large_pages_off); skipped otherwise.
TEST(LargePages, TgptHugePagesZeroTurnsTheAdviceOff) {
  TGPT_SKIP_IF_SANITIZED();
  if (const char* v = std::getenv("TGPT_HUGE_PAGES"); !(v && std::string(v) == "0")) {
    GTEST_SKIP() << "runs with TGPT_HUGE_PAGES=0 only";
  }
  const int64_t before = LargeBlocksAllocated();
  ASSERT_EQ(mallopt(M_MMAP_THRESHOLD, 1 << 20), 1);
  std::vector<char> big(size_t(8) << 20);
  EXPECT_EQ(LargeBlocksAllocated(), before);
  if (ThpMode() == "madvise" && SmapsField(AlignUp(big.data(), 4096), "THPeligible") >= 0) {
    EXPECT_EQ(SmapsField(AlignUp(big.data(), kHugePageBytes), "THPeligible"), 0);
  }
}

TEST(LargePages, AFailedAllocationCallsTheNewHandlerThenThrows) {
  TGPT_SKIP_IF_SANITIZED();
  static int calls = 0;
  calls = 0;
  std::set_new_handler([] {
    ++calls;
    std::set_new_handler(nullptr);  // the next failure throws
  });
  // More than any address space: malloc fails at once.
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
