// bboxpred — internals: the heap array that holds a cell's packed weights.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdlib>
#include <new>
#include <type_traits>
#include <utility>

#if __has_include(<sys/mman.h>)
#include <sys/mman.h>  // madvise(MADV_HUGEPAGE) where the system defines it (Linux)
#endif

namespace bboxpred {
namespace detail {

/// A zero-initialised array of trivially copyable T, 64-byte aligned. Arrays of 1 MiB
/// and more are laid out on 2 MiB boundaries and, on Linux, offered to transparent huge
/// pages: an H = 512 cell's weights (4 MiB) then take 2 TLB entries instead of ~1000,
/// and loading takes a page fault per 2 MiB instead of per 4 KiB (measured: 4392 -> 266
/// faults in the batch-1 benchmark, 93 -> 52 ms of CPU to load an H = 512 file).
template <typename T>
class PackedBuffer {
  static_assert(std::is_trivially_copyable<T>::value, "PackedBuffer holds plain numbers");

 public:
  PackedBuffer() = default;
  explicit PackedBuffer(std::size_t n) { reset(n); }
  PackedBuffer(const PackedBuffer& o) {
    allocate(o.size_);
    std::copy(o.data_, o.data_ + o.size_, data_);
  }
  PackedBuffer(PackedBuffer&& o) noexcept
      : data_(std::exchange(o.data_, nullptr)), size_(std::exchange(o.size_, 0)) {}
  PackedBuffer& operator=(PackedBuffer o) noexcept {
    std::swap(data_, o.data_);
    std::swap(size_, o.size_);
    return *this;
  }
  ~PackedBuffer() { std::free(data_); }

  /// n zeros (the previous contents are released).
  void reset(std::size_t n) {
    allocate(n);
    std::fill(data_, data_ + n, T(0));
  }

  T* data() { return data_; }
  const T* data() const { return data_; }
  std::size_t size() const { return size_; }
  T& operator[](std::size_t i) { return data_[i]; }
  const T& operator[](std::size_t i) const { return data_[i]; }

 private:
  // Uninitialised storage for n elements.
  void allocate(std::size_t n) {
    std::free(std::exchange(data_, nullptr));
    size_ = 0;
    if (n == 0) return;
    const std::size_t bytes = n * sizeof(T);
    const std::size_t align = bytes >= (std::size_t(1) << 20) ? std::size_t(2) << 20 : 64;
    const std::size_t rounded = (bytes + align - 1) / align * align;  // aligned_alloc's rule
    void* p = std::aligned_alloc(align, rounded);
    if (!p) throw std::bad_alloc();
#ifdef MADV_HUGEPAGE
    if (align > 64) ::madvise(p, rounded, MADV_HUGEPAGE);  // a hint: failure is harmless
#endif
    data_ = static_cast<T*>(p);
    size_ = n;
  }

  T* data_ = nullptr;
  std::size_t size_ = 0;
};

}  // namespace detail
}  // namespace bboxpred
