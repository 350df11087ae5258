#include "io/large_pages.h"

#include <sys/mman.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <new>

namespace tgpt {
namespace {

std::atomic<int64_t> large_blocks{0};

// Whether to advise: not with TGPT_HUGE_PAGES=0 (read once, on the first
// large block).
bool AdviceWanted() {
  static const bool wanted = [] {
    const char* v = std::getenv("TGPT_HUGE_PAGES");
    return !(v && std::strcmp(v, "0") == 0);
  }();
  return wanted;
}

// A large block: std::malloc's, so that glibc reuses freed blocks as it
// always has, with the whole pages inside it advised before the first
// touch (not the page holding malloc's header, nor a partial last page,
// which other blocks may share). The advice can fail (a kernel without
// THP): the block is then ordinary memory, which is still correct; errno is
// left as malloc left it.
void* AllocateLarge(std::size_t bytes) {
  void* p = std::malloc(bytes);
  if (p && AdviceWanted()) {
    static const auto page = uintptr_t(sysconf(_SC_PAGESIZE) > 0 ? sysconf(_SC_PAGESIZE) : 4096);
    const uintptr_t begin = (reinterpret_cast<uintptr_t>(p) + page - 1) / page * page;
    const uintptr_t end = (reinterpret_cast<uintptr_t>(p) + bytes) / page * page;
    if (end > begin) {
      const int saved = errno;
      madvise(reinterpret_cast<void*>(begin), end - begin, MADV_HUGEPAGE);
      errno = saved;
    }
    large_blocks.fetch_add(1, std::memory_order_relaxed);
  }
  return p;
}

}  // namespace

int64_t LargeBlocksAllocated() { return large_blocks.load(std::memory_order_relaxed); }

}  // namespace tgpt

#if !defined(TGPT_SANITIZED) && !defined(__SANITIZE_ADDRESS__)
// The replaceable global allocation function ([new.delete.single]): on
// failure it calls the new-handler until one is not installed, then throws.
// operator new[] and the nothrow forms are the standard library's, which
// call this one; every operator delete is the standard library's, which
// calls std::free. The align_val_t forms stay the standard library's own.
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
