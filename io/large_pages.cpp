#include "io/large_pages.h"

#include <sys/mman.h>

#include <atomic>
#include <cstdint>
#include <cstdlib>
#include <new>

namespace tgpt {
namespace {

std::atomic<int64_t> large_blocks{0};

// A large block: std::malloc's, so that glibc reuses freed blocks as it
// always has, with the 4 KiB pages inside it advised before the first
// touch. The kernel backs each 2 MiB-aligned stretch of an advised range
// that it has not populated yet with one huge page; the block's partial
// stretches at either end, and memory glibc hands out again, keep their
// 4 KiB pages. The advice can fail (a kernel without THP): the block is
// then ordinary memory, which is still correct.
void* AllocateLarge(std::size_t bytes) {
  void* p = std::malloc(bytes);
  if (p) {
    constexpr uintptr_t kPage = 4096;
    const uintptr_t begin = (reinterpret_cast<uintptr_t>(p) + kPage - 1) & ~(kPage - 1);
    const uintptr_t end = (reinterpret_cast<uintptr_t>(p) + bytes) & ~(kPage - 1);
    if (end > begin) madvise(reinterpret_cast<void*>(begin), end - begin, MADV_HUGEPAGE);
    large_blocks.fetch_add(1, std::memory_order_relaxed);
  }
  return p;
}

}  // namespace

int64_t LargeBlocksAllocated() { return large_blocks.load(std::memory_order_relaxed); }

}  // namespace tgpt

#if !defined(__SANITIZE_ADDRESS__)
// The replaceable global allocation function ([new.delete.single]): on
// failure it calls the new-handler until one is not installed, then throws.
// operator new[], the nothrow forms and every operator delete are the
// standard library's, which call this one and std::free.
void* operator new(std::size_t bytes) {
  for (;;) {
    void* p = bytes >= tgpt::kLargeBlockBytes ? tgpt::AllocateLarge(bytes)
                                              : std::malloc(bytes > 0 ? bytes : 1);
    if (p) return p;
    std::new_handler handler = std::get_new_handler();
    if (!handler) throw std::bad_alloc();
    handler();
  }
}
#endif
