// Large blocks on transparent huge pages.
//
// tgpt replaces the global `operator new(std::size_t)` (io/large_pages.cpp,
// part of tgpt_io, so every binary that links tgpt_io has it): a block of
// at least kLargeBlockBytes is std::malloc's, and the pages inside it are
// advised MADV_HUGEPAGE before anything touches them, so the kernel backs
// every 2 MiB-aligned stretch of it that is still unpopulated with one
// huge page. Smaller blocks are std::malloc's as before. The standard
// `operator delete` (std::free) frees both.
//
// Why: the solvers' planes are written for the first time right after they
// are allocated, and each first touch of a 4 KiB page is a page fault. On
// the 2-vCPU VM of docs/benchmarks.md a fault costs about 10 us (most of it
// the hypervisor's): a 720p irls reconstruction took 114 000 of them, and
// the set-up of a 720p admm solve took 415 ms, 36 ms once glibc put its
// blocks on huge pages. A 2 MiB page is one fault for 512.
//
// Why not more: aligning the blocks to 2 MiB (std::aligned_alloc) put all
// of a block on huge pages and was faster still on one frame, but glibc
// then stopped reusing freed blocks, and a sequence of frames in one
// process became slower than with no advice at all (docs/benchmarks.md has
// the three variants side by side). This one keeps glibc's reuse and adds
// no memory: it only advises pages the block owns.
//
// Linux gives huge pages to advised ranges when
// /sys/kernel/mm/transparent_hugepage/enabled is "madvise" (Debian's
// default) or "always"; with "never" the advice does nothing. Arithmetic is
// unaffected: outputs are bit-identical either way.
//
// Not under AddressSanitizer (TGPT_SANITIZE=address), which supplies its own
// operator new.
#pragma once

#include <cstddef>
#include <cstdint>

namespace tgpt {

/// The size of a transparent huge page on x86-64.
inline constexpr std::size_t kHugePageBytes = std::size_t(2) << 20;

/// Blocks of at least this many bytes (one huge page) go on huge pages.
inline constexpr std::size_t kLargeBlockBytes = kHugePageBytes;

/// Large blocks this process has allocated so far (for tests: 0 means the
/// replacement is not linked in, or the sanitizer's is).
int64_t LargeBlocksAllocated();

}  // namespace tgpt
