// bboxpred — what a weights file says besides its tensors: the task, the decoder mode,
// the training's T_obs / T_pred, the clamp, and the self-test (an input and PyTorch's
// float64 output for it), read from the safetensors metadata (docs/weights-format.md).
#pragma once

#include <bboxpred/detail/mode.hpp>
#include <bboxpred/detail/warnings.hpp>
#include <bboxpred/error.hpp>
#include <bboxpred/limits.hpp>
#include <bboxpred/model_config.hpp>
#include <bboxpred/prediction.hpp>
#include <bboxpred/safetensors.hpp>
#include <bboxpred/uncertainty.hpp>
#include <bboxpred/velocity.hpp>

#include <Eigen/Core>

#include <cmath>
#include <optional>
#include <stdexcept>
#include <string>

BBOXPRED_WARNINGS_PUSH

namespace bboxpred {

/// The self-test a file may carry: an input and PyTorch's float64 output for it.
struct SelfTest {
  Eigen::Index observe = 0, horizon = 0, count = 0;
  TrackBatch<double> observed;    ///< D x (count * observe)
  TrackBatch<double> predicted;   ///< D x (count * horizon)
  TrackBatch<double> attributes;  ///< 3 x (count * horizon), or empty
  TrackBatch<double> crossing;    ///< 2 x (count * horizon) (2D task), or empty
  /// PyTorch float32 vs float64 max abs error of the boxes, attributes and crossing.
  double f32Error = 0, f32AttrError = 0, f32CrossingError = 0;
  Eigen::Index boxDim() const { return observed.rows(); }
};

namespace detail {
/// The self-test of a file's metadata ("selftest", JSON text; detail/weights_impl.hpp).
/// `path` prefixes messages; sizes are checked against `limits` before allocation.
/// `boxDim` is the box dimension of the tensors (4 or 6).
BBOXPRED_INLINE SelfTest parseSelfTest(const std::string& text, const std::string& path, Eigen::Index boxDim,
                                       const Limits& limits);
}  // namespace detail

/// The metadata of a weights file, validated; absent keys are 0 / empty.
struct WeightsMetadata {
  Eigen::Index observe = 0;  ///< "observe": T_obs of training
  Eigen::Index predict = 0;  ///< "predict": T_pred of training, the default horizon
  std::optional<Task> task;
  std::optional<DecoderMode> decoder;
  bool clamp = true;  ///< "clamp": "reference" (default) or "none"
  InputFrame inputFrame = InputFrame::Absolute;  ///< "input_frame", absolute when absent
  std::optional<double> hardtanhLimit;  ///< "hardtanh_limit" (2D task), > 0
  std::optional<ImageSize> imageSize;   ///< "image_size" (2D task)
  std::optional<double> fps;            ///< "fps": the training data's rate, Hz, > 0
  std::optional<double> crossingThreshold;  ///< "crossing_threshold" (2D task), in (0, 1)
  std::optional<SelfTest> selfTest;
  std::optional<Uncertainty> uncertainty;  ///< "uncertainty" (uncertainty.hpp)
};

namespace detail {
/// A finite positive decimal number, the whole text; throws Error naming `what`.
/// The first 40 characters of a value for a message, each control or non-ASCII byte
/// shown as '?' (a message stays one line).
inline std::string shownValue(const std::string& v) {
  std::string shown;
  for (const char c : v.substr(0, 40)) shown += c >= 0x20 && c < 0x7f ? c : '?';
  return shown;
}
inline double parsePositive(const std::string& v, const std::string& what) {
  try {
    std::size_t used = 0;
    const double x = std::stod(v, &used);
    if (used == v.size() && std::isfinite(x) && x > 0 && v.find_first_of("xXpP") == std::string::npos) return x;
  } catch (const std::logic_error&) {  // std::stod's invalid_argument, out_of_range
  }
  throw Error(what + " = '" + shownValue(v) + "' is not a finite positive number");
}
/// A decision threshold on a probability: a number strictly between 0 and 1.
inline double parseProbability(const std::string& v, const std::string& what) {
  const double x = parsePositive(v, what);
  if (x >= 1) throw Error(what + " = '" + shownValue(v) + "' is not a probability threshold in (0, 1)");
  return x;
}
/// "<width>x<height>", each a finite positive number.
inline ImageSize parseImageSize(const std::string& v, const std::string& what) {
  const std::size_t x = v.find('x');
  if (x == std::string::npos || x == 0 || x + 1 == v.size())
    throw Error(what + " = '" + shownValue(v) + "' is not <width>x<height> (e.g. 1920x1080)");
  return {parsePositive(v.substr(0, x), what + " (width)"), parsePositive(v.substr(x + 1), what + " (height)")};
}
}  // namespace detail

/// Reads and checks `file`'s metadata; every error names the file and the key.
/// `boxDim` is the box dimension of the file's tensors (4 or 6): a "task" or "box_dim"
/// of the other dimension contradicts it. A self-test needs "predict", and attribute or
/// crossing probabilities in it must be the task's.
inline WeightsMetadata readMetadata(const SafetensorsFile& file, Eigen::Index boxDim = 6, const Limits& limits = {}) {
  const std::string& p = file.path();
  WeightsMetadata m;
  const auto index = [&](const char* key) -> Eigen::Index {
    const std::string v = file.meta(key);
    if (v.empty()) return 0;
    try {
      std::size_t used = 0;
      const long long x = std::stoll(v, &used);
      if (used != v.size() || x <= 0) throw std::invalid_argument(key);
      detail::checkLimit(p + ": metadata '" + key + "'", x, limits.maxSteps, "maxSteps");
      return static_cast<Eigen::Index>(x);
    } catch (const std::logic_error&) {  // std::stoll's invalid_argument, out_of_range
      throw Error(p + ": metadata '" + std::string(key) + "' = '" + v + "' is not a positive integer");
    }
  };
  m.observe = index("observe");
  m.predict = index("predict");
  if (!file.meta("task").empty()) m.task = parseTask(file.meta("task"), p + ": metadata");
  if (m.task && boxDimension(*m.task) != boxDim)
    throw Error(p + ": metadata task '" + file.meta("task") + "' has " + std::to_string(boxDimension(*m.task)) +
                "-wide boxes, but the tensors take " + std::to_string(boxDim) + ": the file contradicts itself");
  const std::string dim = file.meta("box_dim");
  if (!dim.empty() && dim != std::to_string(boxDim))
    throw Error(p + ": metadata 'box_dim' = " + detail::shownValue(dim) + " but the tensors say " + std::to_string(boxDim));
  if (!file.meta("hardtanh_limit").empty())
    m.hardtanhLimit = detail::parsePositive(file.meta("hardtanh_limit"), p + ": metadata 'hardtanh_limit'");
  if (!file.meta("image_size").empty())
    m.imageSize = detail::parseImageSize(file.meta("image_size"), p + ": metadata 'image_size'");
  if (file.metadata().count("fps")) m.fps = detail::parsePositive(file.meta("fps"), p + ": metadata 'fps'");
  if (file.metadata().count("crossing_threshold"))
    m.crossingThreshold = detail::parseProbability(file.meta("crossing_threshold"), p + ": metadata 'crossing_threshold'");
  if (!file.meta("decoder").empty()) m.decoder = parseDecoder(file.meta("decoder"), p + ": metadata");
  const std::string clamp = file.meta("clamp", "reference");
  if (clamp != "reference" && clamp != "none") throw Error(p + ": metadata 'clamp' = '" + clamp + "' (reference, none)");
  m.clamp = clamp == "reference";
  // Present but empty is refused, not read as absent: an absolute reading of a
  // last_observed model would only show as a failed self-test, or not at all.
  if (file.metadata().count("input_frame")) m.inputFrame = parseInputFrame(file.meta("input_frame"), p + ": metadata");
  if (file.metadata().count("uncertainty"))
    m.uncertainty = detail::parseUncertainty(file.meta("uncertainty"), p, boxDim, limits);
  if (!file.meta("selftest").empty()) {
    if (m.predict == 0) throw Error(p + ": a self-test but no 'predict' in the metadata");
    m.selfTest = detail::parseSelfTest(file.meta("selftest"), p, boxDim, limits);
    if (m.selfTest->attributes.size() && m.task && *m.task != Task::Box3DAttribute)
      throw Error(p + ": metadata 'selftest' holds attribute probabilities, but the metadata task is '" +
                  file.meta("task") + "': the file contradicts itself");
    if (m.selfTest->crossing.size() && boxDim != 4)
      throw Error(p + ": metadata 'selftest' holds crossing probabilities, but the tensors are of a 3D task");
    if (m.selfTest->attributes.size() && boxDim != 6)
      throw Error(p + ": metadata 'selftest' holds attribute probabilities, but the tensors are of the 2D task");
  }
  return m;
}

}  // namespace bboxpred

BBOXPRED_WARNINGS_POP

#ifndef BBOXPRED_COMPILED
#include <bboxpred/detail/weights_impl.hpp>
#endif
