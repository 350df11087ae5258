// The machine's and the process's memory, for memory budgets
// (tgpt reconstruct --memory-limit), and byte sizes as users write them.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

#include "io/status.h"

namespace tgpt {

/// MemAvailable of /proc/meminfo: what can be allocated without swapping;
/// 0 when it cannot be read.
int64_t AvailableMemoryBytes();

/// What this process may still allocate under its memory cgroup and its
/// parents (v2 memory.max - memory.current, or v1 memory.limit_in_bytes -
/// memory.usage_in_bytes, as a Slurm job's cgroup or a container sets
/// them; the cgroup from /proc/self/cgroup); 0 when there is no limit or it
/// cannot be read.
int64_t CgroupAvailableBytes();
/// The same from a /proc/self/cgroup file and the cgroup mount point (for
/// tests): the process's cgroup and its parents, the tightest room left.
int64_t CgroupAvailableBytes(const std::string& self_cgroup, const std::string& mount);

/// The default memory budget: what this process holds now plus what it may
/// still allocate, the smaller of the machine's available memory and the
/// cgroup's (0 when neither can be read).
int64_t DefaultMemoryBudget();

/// This process's resident set size now (/proc/self/statm); 0 when it cannot
/// be read.
int64_t ResidentBytes();

/// This process's peak resident set size so far (getrusage).
int64_t PeakResidentBytes();

/// This process's virtual size now (/proc/self/statm); 0 when it cannot be read.
int64_t VirtualBytes();

/// The address-space limit (RLIMIT_AS, ulimit -v); 0 when there is none.
int64_t AddressSpaceLimitBytes();

/// Parses a size: a positive number with an optional binary unit, K, M, G or
/// T (1K = 1024 bytes; "8G", "1.5G", "512M", "4096"). An error names the text.
Status ParseByteSize(std::string_view text, int64_t* bytes);

}  // namespace tgpt
