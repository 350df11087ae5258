// UninitialisedVector: a std::vector whose resize leaves new elements
// uninitialised, for large buffers that a parallel pass writes in full
// before anything reads them.
//
// Why: a std::vector<float>(n) is zeroed by one thread, which also takes
// every page fault of its first touch. Left alone, the buffer's pages are
// first touched by the threads of the pass that fills it, in parallel. The
// film's accumulators (render/path_tracer.cpp, zeroed by Film::Zero) and
// admm's planes (reconstruct/admm_solver.cpp, filled by its passes) use it.
//
// Contract: only for implicit-lifetime types (trivially copyable and
// destructible); resize(n) and the size constructor leave the new elements
// indeterminate, so every element must be written before it is read.
// Construction from a value (resize(n, v), push_back) is as in std::vector.
#pragma once

#include <memory>
#include <new>
#include <type_traits>
#include <utility>
#include <vector>

namespace tgpt {

/// std::allocator, except that value-initialisation constructs nothing.
template <typename T>
struct UninitialisedAllocator : std::allocator<T> {
  static_assert(std::is_trivially_copyable_v<T> && std::is_trivially_destructible_v<T>);
  template <typename U>
  struct rebind {
    using other = UninitialisedAllocator<U>;
  };
  UninitialisedAllocator() = default;
  template <typename U>
  UninitialisedAllocator(const UninitialisedAllocator<U>&) {}
  template <typename U>
  void construct(U*) noexcept {}  // resize(n): left for the filling pass
  template <typename U, typename... Args>
  void construct(U* p, Args&&... args) {
    ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
  }
};

/// A std::vector whose resize(n) leaves the new elements indeterminate.
template <typename T>
using UninitialisedVector = std::vector<T, UninitialisedAllocator<T>>;

}  // namespace tgpt
