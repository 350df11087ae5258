#include "io/memory.h"

#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <fstream>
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

int64_t CgroupAvailableBytes(const std::string& self_cgroup, const std::string& mount) {
  // The process's cgroup: v2's "0::/path" line, or v1's memory controller
  // ("N:...memory...:/path"), whose files live under mount/memory.
  std::ifstream in(self_cgroup);
  std::string line, v2_path, v1_path;
  while (std::getline(in, line)) {
    const size_t first = line.find(':'), second = line.find(':', first + 1);
    if (first == std::string::npos || second == std::string::npos) continue;
    const std::string controllers = line.substr(first + 1, second - first - 1);
    const std::string path = line.substr(second + 1);
    if (line.compare(0, first, "0") == 0 && controllers.empty()) v2_path = path;
    if (("," + controllers + ",").find(",memory,") != std::string::npos) v1_path = path;
  }
  struct Layout {
    std::string base, path, limit, usage;
  };
  const Layout layouts[] = {
      {mount, v2_path, "memory.max", "memory.current"},
      {mount + "/memory", v1_path, "memory.limit_in_bytes", "memory.usage_in_bytes"}};
  for (const Layout& l : layouts) {
    if (l.path.empty() || l.path[0] != '/') continue;
    // The tightest room of the cgroup and its parents (a parent's limit
    // binds its children too).
    int64_t room = 0;
    for (std::string path = l.path;;) {
      const std::string dir = l.base + (path == "/" ? "" : path);
      const int64_t limit = ReadNumber((dir + "/" + l.limit).c_str());
      const int64_t usage = ReadNumber((dir + "/" + l.usage).c_str());
      // "max" reads as -1; v1 writes "no limit" as a huge number.
      if (limit > 0 && usage >= 0 && limit < (int64_t(1) << 60)) {
        const int64_t here = std::max<int64_t>(limit - usage, 1);
        room = room > 0 ? std::min(room, here) : here;
      }
      if (path == "/") break;
      const size_t slash = path.find_last_of('/');
      path = slash == 0 ? "/" : path.substr(0, slash);
    }
    if (room > 0) return room;
  }
  return 0;
}

int64_t CgroupAvailableBytes() {
  return CgroupAvailableBytes("/proc/self/cgroup", "/sys/fs/cgroup");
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
