// Per-particle and per-pair arrays whose starts are staggered by distinct cache lines within a 4 KiB page.
// Large std::vector buffers come from mmap, so they all start at the same offset in a page; a loop that touches
// many of them at the same index then hits one L1 set and aliases in the store buffer (4 KiB aliasing). An
// array that owns stagger k starts its buffer k cache lines past a 4 KiB boundary, whatever its size.
#pragma once

#include <cstddef>
#include <cstdint>
#include <new>
#include <type_traits>
#include <vector>

namespace shearstudy {

inline constexpr std::size_t kCacheLine = 64;
inline constexpr std::size_t kPage = 4096;
inline constexpr unsigned kStaggerSlots = kPage / kCacheLine;  // distinct starts modulo 4 KiB

// A std::allocator that places every buffer `stagger` cache lines past a 4 KiB boundary. Every instance can free
// any buffer (the page start is found by rounding down), so all instances compare equal and vectors move, swap
// and copy as with std::allocator. The allocator travels with the buffer on a move or a swap, and a copy
// assignment keeps the target's: a vector's next buffer always gets the stagger of its current one.
template <class T>
class StaggeredAllocator {
 public:
  using value_type = T;
  using is_always_equal = std::true_type;
  using propagate_on_container_move_assignment = std::true_type;
  using propagate_on_container_swap = std::true_type;
  using propagate_on_container_copy_assignment = std::false_type;

  constexpr StaggeredAllocator() noexcept = default;
  constexpr explicit StaggeredAllocator(unsigned stagger) noexcept : stagger_(stagger % kStaggerSlots) {}
  template <class U>
  constexpr StaggeredAllocator(const StaggeredAllocator<U>& other) noexcept : stagger_(other.stagger()) {}

  T* allocate(std::size_t n) {
    static_assert(alignof(T) <= kCacheLine);
    if (n > (static_cast<std::size_t>(-1) - kPage) / sizeof(T)) throw std::bad_array_new_length();
    const std::size_t offset = stagger_ * kCacheLine;
    auto* page = static_cast<std::byte*>(::operator new(n * sizeof(T) + offset, std::align_val_t{kPage}));
    return reinterpret_cast<T*>(page + offset);
  }
  void deallocate(T* p, std::size_t) noexcept {
    const auto address = reinterpret_cast<std::uintptr_t>(p);
    ::operator delete(reinterpret_cast<void*>(address & ~static_cast<std::uintptr_t>(kPage - 1)),
                      std::align_val_t{kPage});
  }

  constexpr unsigned stagger() const noexcept { return stagger_; }
  template <class U>
  constexpr bool operator==(const StaggeredAllocator<U>&) const noexcept {
    return true;
  }

 private:
  unsigned stagger_ = 0;
};

template <class T>
using StaggeredVector = std::vector<T, StaggeredAllocator<T>>;

// An empty array whose buffers will start `stagger` cache lines into a page.
template <class T>
StaggeredVector<T> staggered(unsigned stagger) {
  return StaggeredVector<T>(StaggeredAllocator<T>(stagger));
}

// Where a buffer starts within its 4 KiB page, in cache lines (for tests and diagnostics).
template <class T>
unsigned stagger_of(const T* data) {
  return static_cast<unsigned>((reinterpret_cast<std::uintptr_t>(data) % kPage) / kCacheLine);
}

}  // namespace shearstudy
