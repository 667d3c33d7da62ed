// bboxpred — what a model is configured with: its task, decoder and input frame, the
// configuration of a loaded model, the options of a load, and the self-test bounds.
#pragma once

#include <bboxpred/detail/warnings.hpp>
#include <bboxpred/error.hpp>
#include <bboxpred/kernel.hpp>
#include <bboxpred/limits.hpp>
#include <bboxpred/velocity.hpp>

#include <Eigen/Core>

#include <optional>
#include <string>

BBOXPRED_WARNINGS_PUSH

namespace bboxpred {

/// What the network predicts. Between the two 3D tasks the tensors cannot decide
/// (every head is in a checkpoint), so the task comes from the file's metadata or the
/// caller; the 2D task is the only one with 4-wide boxes.
enum class Task {
  Box3D,           ///< 3D_bounding_box: (x, y, z, w, h, d) boxes, metres
  Box3DAttribute,  ///< 3D_bounding_box-attribute: plus standing / moving / sitting_lying_down
  Box2DIntention,  ///< 2D_bounding_box-intention: (x, y, w, h) boxes, pixels, plus crossing
};

/// Components of a box of `task`: 6 in 3D, 4 in 2D.
inline int boxDimension(Task t) { return t == Task::Box2DIntention ? 4 : 6; }

/// How the speed decoder is fed. LastVelocity is the public code's 3D branch (the last
/// observed velocity at every step) and the default, since trained checkpoints expect
/// it; Feedback is the paper's text (each predicted velocity is fed back).
enum class DecoderMode { LastVelocity, Feedback };

inline const char* taskName(Task t) {
  switch (t) {
    case Task::Box3D: return "3D_bounding_box";
    case Task::Box3DAttribute: return "3D_bounding_box-attribute";
    case Task::Box2DIntention: return "2D_bounding_box-intention";
  }
  return "?";
}
inline Task parseTask(const std::string& s, const std::string& where) {
  for (Task t : {Task::Box3D, Task::Box3DAttribute, Task::Box2DIntention})
    if (s == taskName(t)) return t;
  std::string shown;  // echoed printable and short: it may come from a hostile file
  for (const char c : s.substr(0, 40)) shown += c >= 0x20 && c < 0x7f ? c : '?';
  if (s.size() > 40) shown += "...";
  throw Error(where + ": unknown task '" + shown +
              "' (3D_bounding_box, 3D_bounding_box-attribute, 2D_bounding_box-intention)");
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

/// The configuration of a loaded model.
struct ModelConfig {
  Task task = Task::Box3D;  ///< also fixes the box dimension: boxDim()
  Eigen::Index hiddenSize = 0;
  Eigen::Index observe = 0;  ///< T_obs of training, 0 when the file does not say; any T_obs >= 2 runs
  Eigen::Index horizon = 0;  ///< default T_pred
  /// The speed decoder's input; absent from a file's metadata: LastVelocity in 3D,
  /// Feedback in 2D (each task's branch of the public code).
  DecoderMode decoder = DecoderMode::LastVelocity;
  /// Clamp predicted centres as the public code: 3D x, y to [-100, 100] m; 2D x to
  /// [0, imageSize.width], y to [0, imageSize.height] px.
  bool clamp = true;
  /// 2D task: predicted velocities pass hardtanh(-limit, limit), px per frame.
  double hardtanhLimit = 100;
  ImageSize imageSize;  ///< 2D task: the frame of the clamp
  /// The frame the network sees (weights.hpp); the clamp applies in it.
  InputFrame inputFrame = InputFrame::Absolute;
  bool positionEncoder = true;  ///< false: P-LSTM, the velocity encoder alone
  /// The rate of the training data, Hz (metadata "fps"; LoadOptions::fps): the time
  /// base of a Tracker. 0 when neither says.
  double fps = 0;
  /// 2D task: the intention (and each step's crossing state) is "crossing" when
  /// P(crossing) exceeds it (metadata "crossing_threshold", chosen on validation data;
  /// LoadOptions::crossingThreshold). 0.5 is the public code's argmax.
  double crossingThreshold = 0.5;
  WeightsForm weights = WeightsForm::Float;  ///< how the LSTM weights are held (LoadOptions::weights)
  /// The LSTM kernel: as asked (LoadOptions::kernel, or random()'s config), then as
  /// resolved by kernelInfo() once the model is built. kernel() has its details.
  Kernel kernel = Kernel::automatic;
  bool attribute() const { return task == Task::Box3DAttribute; }
  bool crossing() const { return task == Task::Box2DIntention; }
  /// A second decoder (attributes or crossing) beside the speed decoder.
  bool classHead() const { return attribute() || crossing(); }
  Eigen::Index boxDim() const { return boxDimension(task); }
};

/// Overrides of the file's metadata; needed for a plain save_file(state_dict) file.
struct LoadOptions {
  std::optional<Task> task;
  std::optional<Eigen::Index> horizon;
  std::optional<DecoderMode> decoder;
  std::optional<bool> clamp;
  std::optional<InputFrame> inputFrame;
  std::optional<double> hardtanhLimit;  ///< 2D task, > 0
  std::optional<ImageSize> imageSize;   ///< 2D task
  std::optional<double> fps;            ///< Hz, > 0: overrides the file's "fps"
  std::optional<double> crossingThreshold;  ///< 2D task, in (0, 1): overrides "crossing_threshold"
  /// Run the file's self-test at load and throw on mismatch: on the float model, then on
  /// its BF16 or int8 form within that form's sanity bounds.
  bool verifySelfTest = true;
  /// How to hold the LSTM weights (float models only; kernel.hpp's WeightsForm). Bf16:
  /// about half the memory traffic per step. Int8: the recurrent weights a quarter of
  /// the float bytes, and int8 products on CPUs with AVX512-VNNI
  /// (LSTMCell::quantizeWeightsToInt8()). The accuracy cost of each is in
  /// docs/bf16-accuracy.md. The self-test is checked before the conversion and after
  /// it (verifySelfTest), within the form's bounds (kBf16BoxTolerance, kInt8BoxTolerance).
  WeightsForm weights = WeightsForm::Float;
  /// The LSTM kernel (kernel.hpp's Kernel): automatic takes BBOXPRED_KERNEL or the fastest
  /// this CPU runs; another one throws Error when the CPU lacks it. Double models run
  /// the baseline.
  Kernel kernel = Kernel::automatic;
  /// Bounds on the file's sizes (hidden size, horizon, header) and on later
  /// makeWorkspace() / predict() calls of the loaded model.
  Limits limits;
};

/// Max abs differences of this build's output against a file's self-test.
/// attribute* compares the attribute task's probabilities, or the 2D task's crossing
/// probabilities.
struct SelfTestResult {
  double boxError = 0, attributeError = 0;
  double boxTolerance = 0, attributeTolerance = 0;
  bool passed() const { return boxError <= boxTolerance && attributeError <= attributeTolerance; }
};

/// Self-test bounds with BF16 weights: metres, and probability; in 2D the box bound is
/// kBf16BoxTolerance2D px. A sanity bound (a broken kernel is off by metres or tens of
/// pixels), not a guarantee: the error grows with the weights' scale
/// (docs/bf16-accuracy.md measures it on the shipped files). Loading with
/// LoadOptions::verifySelfTest checks the float model against the file's self-test,
/// then the BF16 or int8 one within its bounds.
constexpr double kBf16BoxTolerance = 5e-2, kBf16AttributeTolerance = 5e-2, kBf16BoxTolerance2D = 2.0;
/// The sanity bounds with int8 weights, looser: 8 bits of the recurrent weights and of
/// every hidden state move a 60-step horizon by up to 0.1 m on the shipped files'
/// self-tests, and a single probability near its decision boundary by up to 0.32 on
/// their test sets (docs/bf16-accuracy.md): loading refuses a file past these, so they
/// stay clear of that.
constexpr double kInt8BoxTolerance = 0.25, kInt8AttributeTolerance = 0.5, kInt8BoxTolerance2D = 5.0;

}  // namespace bboxpred

BBOXPRED_WARNINGS_POP
