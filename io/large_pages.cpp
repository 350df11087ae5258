#include "io/large_pages.h"

#include <sys/mman.h>

#include <atomic>
#include <cstdint>
#include <cstdlib>
#include <new>

namespace tgpt {
namespace {

std::atomic<int64_t> large_blocks{0};

// A large block: huge-page aligned, with its whole huge pages advised
// before their first touch. The last, partial page is advised too (and the
// block padded to it) when that costs at most an eighth of the block;
// otherwise it stays on 4 KiB pages, so no block's resident size grows by
// more than an eighth. The advice can fail (a kernel without THP): the
// block is then ordinary memory, which is still correct.
void* AllocateLarge(std::size_t bytes) {
  if (bytes > SIZE_MAX - kHugePageBytes) return nullptr;  // no rounding up past the end
  const std::size_t whole = (bytes + kHugePageBytes - 1) / kHugePageBytes * kHugePageBytes;
  const bool pad = whole - bytes <= bytes / 8;
  void* p = std::aligned_alloc(kHugePageBytes, pad ? whole : bytes);
  if (p) {
    madvise(p, pad ? whole : bytes / kHugePageBytes * kHugePageBytes, MADV_HUGEPAGE);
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
