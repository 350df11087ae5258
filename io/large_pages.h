// Large blocks on transparent huge pages.
//
// tgpt's executables (tgpt, the tests, the benchmarks: the CMake object
// library tgpt_large_pages; not the Python module) replace the global
// `operator new(std::size_t)`: a block of at least kLargeBlockBytes is
// std::malloc's, and the pages inside it are advised MADV_HUGEPAGE before
// anything touches them, so that the kernel backs every 2 MiB-aligned
// stretch of it that is still unpopulated with one huge page. Smaller
// blocks are std::malloc's with no advice. The standard `operator delete`
// (std::free) frees both.
//
// Why: the solvers' planes are written for the first time right after they
// are allocated, and each first touch of a 4 KiB page is a page fault: a
// 720p irls reconstruction took 114 000 of them. On the 2-vCPU VM of
// docs/benchmarks.md, the faults this saves are worth about 6-9 us each
// (the table there: time saved over faults saved). A 2 MiB page is one
// fault for 512.
//
// Why not more: aligning the blocks to 2 MiB (std::aligned_alloc) put all
// of a block on huge pages and was faster on one frame, but glibc then
// stopped reusing freed blocks, and a sequence of frames in one process
// became slower than with no advice at all (docs/benchmarks.md).
//
// Memory: only pages inside the block are advised, but the advice outlives
// the block. glibc may later hand those pages to other blocks, small ones
// too, and a still unpopulated advised stretch then costs 2 MiB when first
// touched; khugepaged may also fill partly used advised stretches. Peak
// RSS moved by 0 to +2.5% in the measurements of docs/benchmarks.md.
//
// Linux gives huge pages to advised ranges when
// /sys/kernel/mm/transparent_hugepage/enabled is "madvise" (Debian's
// default) or "always"; with "never" the advice does nothing. Where a fault
// in an advised range makes the kernel compact memory (defrag "madvise",
// the default) on a fragmented machine, TGPT_HUGE_PAGES=0 in the
// environment turns the advice off. Arithmetic is unaffected: outputs are
// bit-identical either way.
//
// Not in sanitizer builds (TGPT_SANITIZE, which defines TGPT_SANITIZED):
// the sanitizers supply their own allocation functions.
#pragma once

#include <cstddef>
#include <cstdint>

namespace tgpt {

/// The size of a transparent huge page on x86-64.
inline constexpr std::size_t kHugePageBytes = std::size_t(2) << 20;

/// Blocks of at least this many bytes (one huge page) are advised.
inline constexpr std::size_t kLargeBlockBytes = kHugePageBytes;

/// Large blocks this process's operator new has advised so far (0 in a
/// sanitizer build, and with TGPT_HUGE_PAGES=0).
int64_t LargeBlocksAllocated();

}  // namespace tgpt
