// bboxpred — accumulators as bytes and back (MetricsAccumulator, MultimodalAccumulator,
// UncertaintyAccumulator): what a distributed evaluation ships from its workers
// (Python pickles them) to be merged elsewhere.
//
// The bytes are a versioned little-endian record of the accumulator's options and
// sums (docs/distributed.md, "Accumulator state"). Loading checks every count against the
// bytes left and Limits before allocating, and every value against what add() could
// have produced, so that bytes from anywhere give an accumulator or a bboxpred::Error.
#pragma once

#include <bboxpred/detail/metrics_codec.hpp>
#include <bboxpred/metrics.hpp>

#include <string>
#include <string_view>

namespace bboxpred {

/// The state of `acc`: load it with loadAccumulator<Scalar> (the same Scalar).
template <typename Scalar>
std::string saveAccumulator(const MetricsAccumulator<Scalar>& acc) {
  return detail::asError("saveAccumulator", [&] { return detail::AccumulatorCodec::save(acc); });
}

/// The accumulator of bytes saveAccumulator wrote; `what` names them in messages.
template <typename Scalar>
MetricsAccumulator<Scalar> loadAccumulator(std::string_view bytes, const std::string& what = "accumulator state") {
  return detail::asError("loadAccumulator", [&] { return detail::AccumulatorCodec::load<Scalar>(bytes, what); });
}

/// The same for the multimodal and uncertainty accumulators.
template <typename Scalar>
std::string saveAccumulator(const MultimodalAccumulator<Scalar>& acc) {
  return detail::asError("saveAccumulator", [&] { return detail::AccumulatorCodec::save(acc); });
}
inline std::string saveAccumulator(const UncertaintyAccumulator& acc) {
  return detail::asError("saveAccumulator", [&] { return detail::AccumulatorCodec::save(acc); });
}
template <typename Scalar>
MultimodalAccumulator<Scalar> loadMultimodalAccumulator(std::string_view bytes,
                                                        const std::string& what = "multimodal accumulator state") {
  return detail::asError("loadAccumulator", [&] { return detail::AccumulatorCodec::loadMultimodal<Scalar>(bytes, what); });
}
inline UncertaintyAccumulator loadUncertaintyAccumulator(std::string_view bytes,
                                                         const std::string& what = "uncertainty accumulator state") {
  return detail::asError("loadAccumulator", [&] { return detail::AccumulatorCodec::loadUncertainty(bytes, what); });
}

}  // namespace bboxpred
