// Stopwatch: wall-clock seconds since construction (the one timing idiom).
//
// Every summary's `seconds` and every benchmark time comes from here, so
// that they all measure the same clock (steady, monotonic, never adjusted).
#pragma once

#include <chrono>

namespace tgpt {

/// Measures elapsed wall-clock time from construction.
class Stopwatch {
 public:
  Stopwatch() : start_(std::chrono::steady_clock::now()) {}
  /// Seconds since construction.
  double Seconds() const {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  }

 private:
  const std::chrono::steady_clock::time_point start_;
};

}  // namespace tgpt
