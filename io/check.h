// TGPT_CHECK: programmer errors abort with file:line (Ceres, pbrt-v4).
//
// Use it only for broken invariants inside the library, never for bad input:
// input errors are returned as a Status (io/status.h).
#pragma once

#include <cstdlib>
#include <iostream>
#include <sstream>

namespace tgpt::internal {

/// Collects a message and aborts when destroyed.
class CheckFailure {
 public:
  CheckFailure(const char* file, int line, const char* condition) {
    stream_ << file << ":" << line << ": check failed: " << condition << " ";
  }
  [[noreturn]] ~CheckFailure() {
    std::cerr << stream_.str() << std::endl;
    std::abort();
  }
  std::ostream& stream() { return stream_; }

 private:
  std::ostringstream stream_;
};

}  // namespace tgpt::internal

#define TGPT_CHECK(condition) \
  if (condition) {            \
  } else                      \
    ::tgpt::internal::CheckFailure(__FILE__, __LINE__, #condition).stream()
