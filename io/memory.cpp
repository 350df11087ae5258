#include "io/memory.h"

#include <unistd.h>

#include <cmath>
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

int64_t ResidentBytes() {
  std::FILE* f = std::fopen("/proc/self/statm", "r");
  if (!f) return 0;
  long long pages = 0, resident = 0;
  const int read = std::fscanf(f, "%lld %lld", &pages, &resident);
  std::fclose(f);
  return read == 2 ? int64_t(resident) * int64_t(sysconf(_SC_PAGESIZE)) : 0;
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
