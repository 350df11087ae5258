#include "io/memory.h"

#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <string>

namespace tgpt {

int64_t AvailableMemoryBytes() {
  std::FILE* f = std::fopen("/proc/meminfo", "r");
  if (!f) return 0;
  char line[256];
  long long kb = 0;
  while (std::fgets(line, sizeof line, f)) {
    if (std::sscanf(line, "MemAvailable: %lld kB", &kb) == 1) break;
  }
  std::fclose(f);
  return int64_t(kb) * 1024;
}

namespace {

// The first number in `path`, or -1 when it cannot be read ("max", an
// absent file).
int64_t ReadNumber(const char* path) {
  std::FILE* f = std::fopen(path, "r");
  if (!f) return -1;
  long long value = -1;
  if (std::fscanf(f, "%lld", &value) != 1) value = -1;
  std::fclose(f);
  return int64_t(value);
}

// Field `index` (0: size, 1: resident) of /proc/self/statm, in bytes.
int64_t StatmBytes(int index) {
  std::FILE* f = std::fopen("/proc/self/statm", "r");
  if (!f) return 0;
  long long fields[2] = {0, 0};
  const int read = std::fscanf(f, "%lld %lld", &fields[0], &fields[1]);
  std::fclose(f);
  return read == 2 ? int64_t(fields[index]) * int64_t(sysconf(_SC_PAGESIZE)) : 0;
}

}  // namespace

int64_t CgroupAvailableBytes() {
  // v2 (one hierarchy; the process's own cgroup is mounted at the root in
  // a container or under Slurm's cgroup/v2 plugin), then v1.
  struct Files {
    const char* limit;
    const char* usage;
  };
  constexpr Files kFiles[] = {{"/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"},
                              {"/sys/fs/cgroup/memory/memory.limit_in_bytes",
                               "/sys/fs/cgroup/memory/memory.usage_in_bytes"}};
  for (const Files& f : kFiles) {
    const int64_t limit = ReadNumber(f.limit);
    const int64_t usage = ReadNumber(f.usage);
    // v1 writes "no limit" as a huge number (PAGE_COUNTER_MAX pages).
    if (limit <= 0 || usage < 0 || limit >= (int64_t(1) << 60)) continue;
    return std::max<int64_t>(limit - usage, 1);
  }
  return 0;
}

int64_t DefaultMemoryBudget() {
  int64_t free = AvailableMemoryBytes();
  const int64_t cgroup = CgroupAvailableBytes();
  if (cgroup > 0 && (free <= 0 || cgroup < free)) free = cgroup;
  return free > 0 ? ResidentBytes() + free : 0;
}

int64_t ResidentBytes() { return StatmBytes(1); }

int64_t VirtualBytes() { return StatmBytes(0); }

int64_t PeakResidentBytes() {
  struct rusage usage;
  return getrusage(RUSAGE_SELF, &usage) == 0 ? int64_t(usage.ru_maxrss) * 1024 : 0;
}

int64_t AddressSpaceLimitBytes() {
  struct rlimit limit;
  if (getrlimit(RLIMIT_AS, &limit) != 0 || limit.rlim_cur == RLIM_INFINITY) return 0;
  return int64_t(std::min<rlim_t>(limit.rlim_cur, rlim_t(INT64_MAX)));
}

Status ParseByteSize(std::string_view text, int64_t* bytes) {
  const std::string s(text);
  char* end = nullptr;
  const double value = std::strtod(s.c_str(), &end);
  double scale = 1;
  std::string unit = end ? std::string(end) : std::string();
  if (unit.size() == 2 && (unit[1] == 'B' || unit[1] == 'b')) unit.pop_back();  // "8GB"
  if (unit == "K" || unit == "k") {
    scale = 1024.0;
  } else if (unit == "M" || unit == "m") {
    scale = 1024.0 * 1024;
  } else if (unit == "G" || unit == "g") {
    scale = 1024.0 * 1024 * 1024;
  } else if (unit == "T" || unit == "t") {
    scale = 1024.0 * 1024 * 1024 * 1024;
  } else if (!unit.empty()) {
    return Errorf("'{}': not a size (a number with K, M, G or T)", text);
  }
  const double b = value * scale;
  if (end == s.c_str() || !std::isfinite(b) || !(b >= 1) || b > 9e18) {
    return Errorf("'{}': not a size (a number with K, M, G or T)", text);
  }
  *bytes = int64_t(b);
  return Status::Ok();
}

}  // namespace tgpt
