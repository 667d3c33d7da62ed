// bboxpred — the sizes the library accepts from files and callers.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

#include <bboxpred/error.hpp>

namespace bboxpred {

/// Upper bounds on what a file or a caller may ask the library to allocate. Every
/// limit refuses (bboxpred::Error naming the file, tensor or option) before anything
/// of that size is allocated, so a small hostile file cannot exhaust the host. The
/// defaults are far above the paper's settings (H 512, horizons up to 60 steps);
/// raise them for larger models. See docs/errors.md.
struct Limits {
  std::int64_t maxHiddenSize = 4096;       ///< H of a weights file
  std::int64_t maxSteps = 1000;            ///< observed or predicted boxes per track (horizon, observe)
  std::int64_t maxBatch = 65536;           ///< pedestrians per workspace (capacity, --batch)
  int maxThreads = 256;                    ///< threads a caller asks for (CLI --threads)
  std::int64_t maxTracks = 65536;          ///< live tracks of a Tracker (TrackerOptions::capacity)
  /// A weights file's self-test, in the gate products' floating-point operations
  /// (tracks x PVLSTM::flopsPerPedestrian), checked before it runs at load: the shipped
  /// files' take up to 1.3e9; 2e10 is a second or two on one core.
  double maxSelfTestFlops = 2e10;
  std::uint64_t maxHeaderBytes = 16u << 20;  ///< JSON header of a safetensors file
  std::size_t maxRecordBytes = 16u << 20;  ///< one CSV record (all its fields)
  std::size_t maxColumns = 1024;           ///< columns of a CSV header (a row has as many)
  std::uint64_t maxWorkspaceBytes = 1ull << 30;  ///< one model workspace (the CLI: all its threads')
};

namespace detail {

/// Throws unless 1 <= value <= limit; `what` (a std::string or a literal, which the
/// hot path uses so as not to allocate) names the option or field.
template <typename What>
void checkLimit(const What& what, std::int64_t value, std::int64_t limit, const char* limitName) {
  if (value < 1) throw Error(std::string(what) + " = " + std::to_string(value) + ": must be positive");
  if (value > limit)
    throw Error(std::string(what) + " = " + std::to_string(value) + " exceeds the limit of " + std::to_string(limit) +
                " (Limits::" + limitName + ")");
}

}  // namespace detail
}  // namespace bboxpred
