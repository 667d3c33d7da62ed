// bboxpred — what a weights file says besides its tensors: the task, the decoder mode,
// the training's T_obs / T_pred, the clamp, and the self-test (an input and PyTorch's
// float64 output for it), read from the safetensors metadata (docs/weights-format.md).
#pragma once

#include <bboxpred/detail/mode.hpp>
#include <bboxpred/detail/warnings.hpp>
#include <bboxpred/error.hpp>
#include <bboxpred/limits.hpp>
#include <bboxpred/prediction.hpp>
#include <bboxpred/safetensors.hpp>

#include <Eigen/Core>

#include <optional>
#include <stdexcept>
#include <string>

BBOXPRED_WARNINGS_PUSH

namespace bboxpred {

/// What the network predicts. The task cannot be read from the tensors (every head
/// is in a checkpoint), so it comes from the file's metadata or the caller.
enum class Task { Box3D, Box3DAttribute };

/// How the speed decoder is fed. LastVelocity is the public code's 3D branch (the last
/// observed velocity at every step) and the default, since trained checkpoints expect
/// it; Feedback is the paper's text (each predicted velocity is fed back).
enum class DecoderMode { LastVelocity, Feedback };

inline const char* taskName(Task t) {
  return t == Task::Box3D ? "3D_bounding_box" : "3D_bounding_box-attribute";
}
inline Task parseTask(const std::string& s, const std::string& where) {
  if (s == "3D_bounding_box") return Task::Box3D;
  if (s == "3D_bounding_box-attribute") return Task::Box3DAttribute;
  if (s.rfind("2D_bounding_box", 0) == 0)
    throw Error(where + ": task '" + s + "': the 2D task is not supported yet (3D_bounding_box, 3D_bounding_box-attribute are)");
  throw Error(where + ": unknown task '" + s + "' (3D_bounding_box, 3D_bounding_box-attribute)");
}
/// The frame a model sees its input boxes in (metadata "input_frame"): Absolute, the
/// public code's, as given; LastObserved, each track translated so that its last
/// observed centre is the origin, the predictions translated back (a model trained so
/// transfers between scenes whose world frames differ).
enum class InputFrame { Absolute, LastObserved };
inline const char* inputFrameName(InputFrame f) { return f == InputFrame::Absolute ? "absolute" : "last_observed"; }
inline InputFrame parseInputFrame(const std::string& s, const std::string& where) {
  if (s == "absolute") return InputFrame::Absolute;
  if (s == "last_observed") return InputFrame::LastObserved;
  throw Error(where + ": unknown input frame '" + s + "' (absolute, last_observed)");
}

inline const char* decoderName(DecoderMode d) { return d == DecoderMode::LastVelocity ? "last_velocity" : "feedback"; }
inline DecoderMode parseDecoder(const std::string& s, const std::string& where) {
  if (s == "last_velocity") return DecoderMode::LastVelocity;
  if (s == "feedback") return DecoderMode::Feedback;
  throw Error(where + ": unknown decoder mode '" + s + "' (last_velocity, feedback)");
}

/// The self-test a file may carry: an input and PyTorch's float64 output for it.
struct SelfTest {
  Eigen::Index observe = 0, horizon = 0, count = 0;
  TrackBatch<double> observed;    ///< 6 x (count * observe)
  TrackBatch<double> predicted;   ///< 6 x (count * horizon)
  TrackBatch<double> attributes;  ///< 3 x (count * horizon), or empty
  double f32Error = 0, f32AttrError = 0;  ///< PyTorch float32 vs float64 max abs error
};

namespace detail {
/// The self-test of a file's metadata ("selftest", JSON text; detail/weights_impl.hpp).
/// `path` prefixes messages; sizes are checked against `limits` before allocation.
BBOXPRED_INLINE SelfTest parseSelfTest(const std::string& text, const std::string& path, const Limits& limits);
}  // namespace detail

/// The metadata of a weights file, validated; absent keys are 0 / empty.
struct WeightsMetadata {
  Eigen::Index observe = 0;  ///< "observe": T_obs of training
  Eigen::Index predict = 0;  ///< "predict": T_pred of training, the default horizon
  std::optional<Task> task;
  std::optional<DecoderMode> decoder;
  bool clamp = true;  ///< "clamp": "reference" (default) or "none"
  InputFrame inputFrame = InputFrame::Absolute;  ///< "input_frame", absolute when absent
  std::optional<SelfTest> selfTest;
};

/// Reads and checks `file`'s metadata; every error names the file and the key. A
/// self-test needs "predict", and attribute probabilities in it contradict a box-only
/// "task".
inline WeightsMetadata readMetadata(const SafetensorsFile& file, const Limits& limits = {}) {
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
  if (!file.meta("decoder").empty()) m.decoder = parseDecoder(file.meta("decoder"), p + ": metadata");
  const std::string clamp = file.meta("clamp", "reference");
  if (clamp != "reference" && clamp != "none") throw Error(p + ": metadata 'clamp' = '" + clamp + "' (reference, none)");
  m.clamp = clamp == "reference";
  if (!file.meta("input_frame").empty()) m.inputFrame = parseInputFrame(file.meta("input_frame"), p + ": metadata");
  if (!file.meta("selftest").empty()) {
    if (m.predict == 0) throw Error(p + ": a self-test but no 'predict' in the metadata");
    m.selfTest = detail::parseSelfTest(file.meta("selftest"), p, limits);
    if (m.selfTest->attributes.size() && m.task && *m.task != Task::Box3DAttribute)
      throw Error(p + ": metadata 'selftest' holds attribute probabilities, but the metadata task is '" +
                  file.meta("task") + "': the file contradicts itself");
  }
  return m;
}

}  // namespace bboxpred

BBOXPRED_WARNINGS_POP

#ifndef BBOXPRED_COMPILED
#include <bboxpred/detail/weights_impl.hpp>
#endif
