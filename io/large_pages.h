// Large blocks on transparent huge pages.
//
// tgpt replaces the global `operator new(std::size_t)` (io/large_pages.cpp,
// part of tgpt_io, so every binary that links tgpt_io has it): a block of
// at least kLargeBlockBytes is allocated aligned to kHugePageBytes
// (std::aligned_alloc), and its whole huge pages are advised MADV_HUGEPAGE
// before anything touches it. Its last, partial huge page is advised too,
// the block padded up to it, when the padding is at most an eighth of the
// block, so no block's resident size grows by more than an eighth (a
// 1080p plane of floats, 7.9 MiB, is padded to 8; a 720p one, 3.5 MiB, is
// not, and its last 1.5 MiB stay on 4 KiB pages). Smaller blocks are
// std::malloc's, as before. Every block is freed by the standard
// `operator delete`, which calls std::free, so blocks from either path, and
// other libraries' allocations, mix freely.
//
// Why: the solvers' planes are written for the first time right after they
// are allocated, and each first touch of a 4 KiB page is a page fault. On
// the 2-vCPU VM of docs/benchmarks.md a fault costs about 10 us (most of it
// the hypervisor's), so a 720p admm solve spent 415 of its 700 ms of
// set-up in faults and zeroing; a 2 MiB page takes one fault for 512.
// Linux gives huge pages to advised regions when
// /sys/kernel/mm/transparent_hugepage/enabled is "madvise" (Debian's
// default) or "always"; with "never" the advice does nothing and the
// blocks are ordinary pages. Arithmetic is unaffected: outputs are
// bit-identical either way.
//
// Not under AddressSanitizer (TGPT_SANITIZE=address), which supplies its own
// operator new.
#pragma once

#include <cstddef>
#include <cstdint>

namespace tgpt {

/// The size of a transparent huge page on x86-64 (and the alignment of a
/// large block).
inline constexpr std::size_t kHugePageBytes = std::size_t(2) << 20;

/// Blocks of at least this many bytes (one huge page) go on huge pages.
inline constexpr std::size_t kLargeBlockBytes = kHugePageBytes;

/// Large blocks this process has allocated so far (for tests: 0 means the
/// replacement is not linked in, or the sanitizer's is).
int64_t LargeBlocksAllocated();

}  // namespace tgpt
