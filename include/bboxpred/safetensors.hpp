// bboxpred — a validating reader of safetensors files.
#pragma once

#include <bboxpred/detail/float16.hpp>
#include <bboxpred/detail/mode.hpp>
#include <bboxpred/detail/warnings.hpp>
#include <bboxpred/error.hpp>
#include <bboxpred/limits.hpp>

#include <Eigen/Core>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <map>
#include <string>
#include <type_traits>
#include <vector>

#if defined(__unix__) || defined(__APPLE__)
#define BBOXPRED_HAVE_MMAP 1
#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>
#else
#define BBOXPRED_HAVE_MMAP 0
#endif

BBOXPRED_WARNINGS_PUSH

namespace bboxpred {

/// Element types of a safetensors file that convert to floating point.
enum class DType { F32, F64, F16, BF16 };

namespace detail {

inline bool littleEndianHost() {
  const std::uint32_t one = 1;
  unsigned char c;
  std::memcpy(&c, &one, 1);
  return c == 1;
}

/// Whether the n IEEE values at p are all finite, by their bits: an exponent of all
/// ones is infinite or NaN. The max of the magnitudes' bits is one vectorised pass,
/// where Eigen's allFinite() (x - x == 0, element by element) was most of a model's
/// load.
template <typename Scalar>
bool allFiniteBits(const Scalar* p, std::size_t n) {
  static_assert(sizeof(Scalar) == 4 || sizeof(Scalar) == 8, "float or double");
  using Bits = std::conditional_t<sizeof(Scalar) == 4, std::uint32_t, std::uint64_t>;
  constexpr Bits magnitude = ~Bits(0) >> 1;
  constexpr Bits infinity = sizeof(Scalar) == 4 ? Bits(0x7f800000u) : Bits(0x7ff0000000000000ull);
  Bits largest = 0;
  for (std::size_t i = 0; i < n; ++i) {
    Bits b;
    std::memcpy(&b, p + i, sizeof b);
    largest = std::max<Bits>(largest, b & magnitude);
  }
  return largest < infinity;
}

}  // namespace detail

/// A safetensors file read whole and validated: the 8-byte little-endian header
/// length, the JSON header (every entry's dtype, shape and data_offsets), offsets
/// inside the data area, no overlap and no gap between tensors. Every error names the
/// file, and the tensor when there is one.
///
/// The file stays mapped for the object's whole life, and its tensors are read from the
/// mapping (a PVLSTM copies what it needs while it is built). Truncating or rewriting the
/// file while a SafetensorsFile of it lives is undefined behaviour on Linux (SIGBUS on
/// the lost pages): keep one only as long as a load needs it, as PVLSTM::load does.
class SafetensorsFile {
 public:
  struct Entry {
    DType dtype;
    std::vector<std::int64_t> shape;
    std::size_t begin = 0, end = 0;  ///< byte range in the data area
  };

  /// Maps and validates `path`; the header may be at most limits.maxHeaderBytes.
  explicit SafetensorsFile(std::string path, const Limits& limits = {}) : path_(std::move(path)) {
    // A NUL would end the name the system sees: another, shorter file would be read.
    if (path_.find('\0') != std::string::npos) throw Error("a weights path with an embedded NUL byte");
    if (!detail::littleEndianHost()) throw Error(path_ + ": big-endian hosts are not supported");
    map(limits);
    try {
      detail::asError(path_, [&] { parse(limits); });
    } catch (...) {
      unmap();
      throw;
    }
  }
  ~SafetensorsFile() { unmap(); }
  SafetensorsFile(const SafetensorsFile&) = delete;
  SafetensorsFile& operator=(const SafetensorsFile&) = delete;

  const std::string& path() const { return path_; }
  const std::map<std::string, Entry>& entries() const { return entries_; }
  const std::map<std::string, std::string>& metadata() const { return metadata_; }
  bool contains(const std::string& name) const { return entries_.count(name) != 0; }

  /// Metadata value or `fallback` when the key is absent.
  std::string meta(const std::string& key, const std::string& fallback = "") const {
    const auto it = metadata_.find(key);
    return it == metadata_.end() ? fallback : it->second;
  }

  /// Tensor `name` converted to Scalar, checked for the given shape (a 1-D tensor is a
  /// column vector, 2-D is rows x cols) and for finite values.
  template <typename Scalar>
  Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> matrix(const std::string& name,
                                                                                std::int64_t rows,
                                                                                std::int64_t cols = -1) const {
    const Entry& e = entry(name);
    const std::vector<std::int64_t> want =
        cols < 0 ? std::vector<std::int64_t>{rows} : std::vector<std::int64_t>{rows, cols};
    if (e.shape != want)
      throw Error(path_ + ": tensor '" + name + "' has shape " + shapeString(e.shape) + ", expected " +
                  shapeString(want));
    Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> m;
    detail::asError(path_ + ": tensor '" + name + "'", [&] { m.resize(rows, cols < 0 ? 1 : cols); });
    const char* src = data_ + dataStart_ + e.begin;
    const Eigen::Index count = m.size();
    if (count == 0) return m;  // no data to copy, and m.data() may be null
    if (e.dtype == DType::F32 && std::is_same<Scalar, float>::value) {
      std::memcpy(m.data(), src, std::size_t(count) * 4);  // the common case, one pass
    } else {
      for (Eigen::Index i = 0; i < count; ++i) {
        double v = 0;
        switch (e.dtype) {
          case DType::F32: {
            float f;
            std::memcpy(&f, src + 4 * i, 4);
            v = f;
            break;
          }
          case DType::F64: std::memcpy(&v, src + 8 * i, 8); break;
          case DType::F16: {
            std::uint16_t h;
            std::memcpy(&h, src + 2 * i, 2);
            v = detail::halfToFloat(h);
            break;
          }
          case DType::BF16: {
            std::uint16_t h;
            std::memcpy(&h, src + 2 * i, 2);
            v = detail::bf16ToFloat(h);
            break;
          }
        }
        // Values beyond Scalar's range become infinite: caught below.
        m.data()[i] = static_cast<Scalar>(v);
      }
    }
    if (!detail::allFiniteBits(m.data(), std::size_t(count))) {
      Eigen::Index i = 0;
      while (std::isfinite(m.data()[i])) ++i;
      throw Error(path_ + ": tensor '" + name + "' holds a non-finite value at flat index " + std::to_string(i));
    }
    return m;
  }

  /// Calls use(m) with tensor `name` as a rows x cols row-major matrix, checked like
  /// matrix(): a view of the mapped file when it already holds aligned Scalars (no
  /// copy: the big recurrent weights are packed straight from the file), else a
  /// converted copy. Returns what use returns.
  template <typename Scalar, typename Use>
  decltype(auto) withMatrix(const std::string& name, std::int64_t rows, std::int64_t cols, Use&& use) const {
    const Entry& e = entry(name);
    const char* src = data_ + dataStart_ + e.begin;
    if (rows == 0 || cols == 0) return use(matrix<Scalar>(name, rows, cols));  // empty: nothing to map or scan
    const bool same = (std::is_same<Scalar, float>::value && e.dtype == DType::F32) ||
                      (std::is_same<Scalar, double>::value && e.dtype == DType::F64);
    if (same && e.shape == std::vector<std::int64_t>{rows, cols} &&
        reinterpret_cast<std::uintptr_t>(src) % alignof(Scalar) == 0) {
      const Eigen::Map<const Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> m(
          reinterpret_cast<const Scalar*>(src), rows, cols);
      if (detail::allFiniteBits(m.data(), std::size_t(rows * cols))) return use(m);
    }
    return use(matrix<Scalar>(name, rows, cols));  // converts, or names the problem
  }

  const Entry& entry(const std::string& name) const {
    const auto it = entries_.find(name);
    if (it == entries_.end()) throw Error(path_ + ": missing tensor '" + name + "'");
    return it->second;
  }

  static std::string shapeString(const std::vector<std::int64_t>& s) {
    std::string out = "[";
    for (std::size_t i = 0; i < s.size(); ++i) out += (i ? ", " : "") + std::to_string(s[i]);
    return out + "]";
  }

 private:
  static std::size_t dtypeSize(DType d) {
    return d == DType::F64 ? 8 : d == DType::F32 ? 4 : 2;
  }

  // The header length is checked before the file is mapped, so that a huge file with
  // a bogus length costs nothing.
  void checkHeaderLength(std::uint64_t n, const Limits& limits) const {
    if (size_ < 8) throw Error(path_ + ": " + std::to_string(size_) + " bytes, too short for a safetensors header");
    if (n > limits.maxHeaderBytes)
      throw Error(path_ + ": header length " + std::to_string(n) + " exceeds the limit of " +
                  std::to_string(limits.maxHeaderBytes) + " bytes (Limits::maxHeaderBytes)" +
                  (n > size_ - 8 ? " and the file's " + std::to_string(size_) + " bytes: not a safetensors file" : ""));
    if (n > size_ - 8)
      throw Error(path_ + ": header length " + std::to_string(n) + " runs past the end of the file (" +
                  std::to_string(size_) + " bytes): truncated or not a safetensors file");
  }

  // Reads and validates the JSON header (detail/safetensors_impl.hpp).
  BBOXPRED_INLINE void parse(const Limits& limits);

  // The file is mapped, not read: copying it into fresh memory costs a page fault per
  // 4 KiB (on this project's VMs about as much as the rest of loading together).
  void map(const Limits& limits) {
#if BBOXPRED_HAVE_MMAP
    // O_NONBLOCK: a FIFO given as the weights must not block the caller; it is refused below.
    const int fd = ::open(path_.c_str(), O_RDONLY | O_CLOEXEC | O_NONBLOCK);
    if (fd < 0) throw Error(path_ + ": cannot open for reading: " + std::strerror(errno));
    struct stat st;
    if (::fstat(fd, &st) != 0) {
      const int err = errno;
      ::close(fd);
      throw Error(path_ + ": cannot stat: " + std::strerror(err));
    }
    if (!S_ISREG(st.st_mode)) {
      ::close(fd);
      throw Error(path_ + (S_ISDIR(st.st_mode) ? ": is a directory" : ": not a regular file"));
    }
    size_ = static_cast<std::size_t>(st.st_size);
    std::uint64_t n = 0;
    if (size_ >= 8 && ::pread(fd, &n, 8, 0) != 8) {
      const int err = errno;
      ::close(fd);
      throw Error(path_ + ": read error: " + std::strerror(err));
    }
    try {
      checkHeaderLength(n, limits);
    } catch (...) {
      ::close(fd);
      throw;
    }
    if (size_ > 0) {
      int flags = MAP_PRIVATE;
#ifdef MAP_POPULATE
      if (size_ <= (std::size_t(1) << 30)) flags |= MAP_POPULATE;  // a model's size: fewer faults
#endif
      void* p = ::mmap(nullptr, size_, PROT_READ, flags, fd, 0);
      const int err = errno;
      ::close(fd);
      if (p == MAP_FAILED) throw Error(path_ + ": cannot map the file: " + std::strerror(err));
      data_ = static_cast<const char*>(p);
      mapped_ = true;
    } else {
      ::close(fd);
    }
#else
    (void)limits;  // parse() checks the header length
    std::ifstream in(path_, std::ios::binary | std::ios::ate);
    if (!in) throw Error(path_ + ": cannot open for reading");
    size_ = static_cast<std::size_t>(in.tellg());
    in.seekg(0);
    bytes_.resize(size_);
    if (size_ && !in.read(bytes_.data(), static_cast<std::streamsize>(size_))) throw Error(path_ + ": read error");
    data_ = bytes_.data();
#endif
  }
  void unmap() {
#if BBOXPRED_HAVE_MMAP
    if (mapped_) ::munmap(const_cast<char*>(data_), size_);
    mapped_ = false;
#endif
  }

  std::string path_;
  const char* data_ = "";
  std::size_t size_ = 0;
  bool mapped_ = false;
  std::vector<char> bytes_;  // without mmap
  std::size_t dataStart_ = 0;
  std::map<std::string, Entry> entries_;
  std::map<std::string, std::string> metadata_;
};

}  // namespace bboxpred

BBOXPRED_WARNINGS_POP

#ifndef BBOXPRED_COMPILED
#include <bboxpred/detail/safetensors_impl.hpp>
#endif
