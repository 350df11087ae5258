// Counter-based random numbers keyed by (seed, frame, pixel, sample).
//
// Every path draws its numbers by dimension: Get(d) hashes the path's key
// with d. No state is shared between paths, so the same command writes the
// same images whatever the thread count, and a path can be replayed exactly
// (a temporal offset path replays its base path's numbers in frame k+1, and
// with --dt replay a frame's bucket A the previous frame's bucket B;
// render/path_tracer.h).
#pragma once

#include <cstdint>

namespace tgpt {

/// A 64-bit finaliser (splitmix64's).
inline uint64_t Mix64(uint64_t z) {
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

class PathSampler {
 public:
  PathSampler(uint64_t seed, uint64_t frame, uint64_t pixel, uint64_t sample)
      : key_(Mix64(Mix64(Mix64(Mix64(seed) ^ frame) ^ pixel) ^ sample)) {}
  /// A uniform number in [0, 1) for dimension `d`.
  double Get(uint64_t d) const {
    return double(Mix64(key_ ^ Mix64(d + 0x9e3779b97f4a7c15ULL)) >> 11) * 0x1.0p-53;
  }

 private:
  uint64_t key_;
};

// Dimensions: 0 and 1 are the film position; each bounce then uses
// kDimensionsPerBounce numbers at a fixed offset, whether it needs them or not.
inline constexpr uint64_t kFilmDimensions = 2;
inline constexpr uint64_t kDimensionsPerBounce = 8;
inline constexpr uint64_t BounceDimension(int bounce, int slot) {
  return kFilmDimensions + uint64_t(bounce) * kDimensionsPerBounce + uint64_t(slot);
}

}  // namespace tgpt
