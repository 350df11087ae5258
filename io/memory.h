// The machine's and the process's memory, for memory budgets
// (tgpt reconstruct --memory-limit), and byte sizes as users write them.
#pragma once

#include <cstdint>
#include <string_view>

#include "io/status.h"

namespace tgpt {

/// MemAvailable of /proc/meminfo: what can be allocated without swapping;
/// 0 when it cannot be read.
int64_t AvailableMemoryBytes();

/// This process's resident set size now (/proc/self/statm); 0 when it cannot
/// be read.
int64_t ResidentBytes();

/// Parses a size: a positive number with an optional binary unit, K, M, G or
/// T (1K = 1024 bytes; "8G", "1.5G", "512M", "4096"). An error names the text.
Status ParseByteSize(std::string_view text, int64_t* bytes);

}  // namespace tgpt
