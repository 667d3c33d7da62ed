// bboxpred — the PV-LSTM network (3D and 2D tasks), loaded from exported PyTorch weights.
#pragma once

#include <bboxpred/detail/mode.hpp>
#include <bboxpred/detail/warnings.hpp>
#include <bboxpred/detail/worker.hpp>
#include <bboxpred/error.hpp>
#include <bboxpred/limits.hpp>
#include <bboxpred/lstm.hpp>
#include <bboxpred/prediction.hpp>
#include <bboxpred/safetensors.hpp>
#include <bboxpred/uncertainty.hpp>
#include <bboxpred/velocity.hpp>
#include <bboxpred/weights.hpp>

#include <Eigen/Core>

#include <algorithm>
#include <memory>
#include <cmath>
#include <cstdio>
#include <optional>
#include <random>
#include <string>
#include <type_traits>

BBOXPRED_WARNINGS_PUSH

namespace bboxpred {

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
  bool bf16Weights = false;     ///< LSTM weights held in BF16 (LoadOptions::bf16Weights)
  bool int8Weights = false;     ///< recurrent LSTM weights held in int8 (LoadOptions::int8Weights)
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
  /// Keep the LSTM weights in BF16 (float models only): about half the memory traffic
  /// per step, at an accuracy cost documented in docs/benchmarks.md. The self-test is
  /// checked before the conversion and after it (verifySelfTest).
  bool bf16Weights = false;
  /// Keep the LSTM cells' recurrent weights (weight_hh) in int8 with a scale per gate
  /// row, and quantize each hidden state per step and pedestrian
  /// (LSTMCell::quantizeWeightsToInt8()): a quarter of the float bytes, and int8
  /// products on CPUs with AVX512-VNNI. Float models only; excludes bf16Weights. The
  /// accuracy cost is in docs/bf16-accuracy.md. The self-test is checked before the
  /// conversion and after it (verifySelfTest).
  bool int8Weights = false;
  /// The LSTM kernel (lstm.hpp's Kernel): automatic takes BBOXPRED_KERNEL or the fastest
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

/// PV-LSTM: a speed encoder over the T_obs - 1 velocities and a position encoder over
/// the T_obs boxes (both from zero state), their states summed into a speed decoder (a
/// linear head gives velocities, integrated from the last observed box) and, for the
/// attribute or intention task, a second decoder giving softmax(relu(.))
/// probabilities: of standing / moving / sitting_lying_down (3D), or of not crossing /
/// crossing (2D, where the velocities also pass a hardtanh and are fed back).
/// Boxes are (x, y, z, w, h, d), camera frame, metres, in 3D and (x, y, w, h), image
/// pixels, in 2D; the box dimension is the loaded file's (config().boxDim()). The batch
/// layout is prediction.hpp's. Hidden is a compile-time hidden size or Eigen::Dynamic.
///
/// A loaded model is immutable: predict() is const and keeps all scratch memory in
/// the caller's Workspace, so threads may share one model, each with its workspace.
template <typename Scalar_, int Hidden = Eigen::Dynamic>
class PVLSTM {
  static_assert(std::is_same<Scalar_, float>::value || std::is_same<Scalar_, double>::value,
                "PVLSTM runs in float or double");

 public:
  using Scalar = Scalar_;
  using Cell = LSTMCell<Scalar, Eigen::Dynamic, Hidden>;  // input: the box dimension
  using MatrixX = Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic>;
  using RowMatrixX = Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  using VectorX = Eigen::Matrix<Scalar, Eigen::Dynamic, 1>;

  /// Scratch memory for up to capacity() pedestrians at a time; larger batches are
  /// processed in chunks. Sized once by makeWorkspace(); predict() never allocates.
  /// A workspace made for 2 threads owns a helper thread: batches are split between
  /// the two, and a small batch runs its two encoders, then its two decoders, at once.
  class Workspace {
   public:
    Workspace() = default;
    Eigen::Index capacity() const { return speed_.capacity(); }
    int threads() const { return worker_ ? 2 : 1; }

   private:
    friend class PVLSTM;
    // What the model's kernels read from a workspace: another model of that layout may
    // use it, any other is refused (its int8 or BF16 buffers are absent or smaller).
    struct Layout {
      Eigen::Index rows = 0, hidden = 0, boxDim = 0;
      bool bf16 = false, int8 = false, int8Products = false;
      bool operator!=(const Layout& o) const {
        return rows != o.rows || hidden != o.hidden || boxDim != o.boxDim || bf16 != o.bf16 || int8 != o.int8 ||
               int8Products != o.int8Products;
      }
    } layout_;
    typename Cell::State speed_, pos_;
    MatrixX pre_;
    MatrixX velocity_, position_, origin_;  // box dimension x capacity
    MatrixX logits_;                        // classes x capacity
    std::unique_ptr<Workspace> second_;  // the helper thread's half of a batch
    std::unique_ptr<detail::Worker> worker_;
  };

  /// Loads a weights file (docs/weights-format.md): validates every tensor it needs,
  /// applies `options` over the metadata, and checks the self-test if there is one.
  static PVLSTM load(const std::string& path, const LoadOptions& options = {}) {
    return PVLSTM(SafetensorsFile(path, options.limits), options);
  }

  PVLSTM(const SafetensorsFile& file, const LoadOptions& options = {});

  /// A model with PyTorch's default initialisation, U(-1/sqrt(H), 1/sqrt(H)) for every
  /// weight, seeded: for benchmarks and tests that need no trained weights.
  static PVLSTM random(const ModelConfig& config, unsigned seed = 0, const Limits& limits = {});

  const ModelConfig& config() const { return config_; }
  const Limits& limits() const { return limits_; }
  /// The kernel every LSTM cell of the model runs.
  const KernelInfo& kernel() const { return speedEncoder_.kernel(); }

  /// Floating-point operations of the LSTM gate products for one pedestrian, the
  /// bulk of the work: 2 x 4H x (D + H) per LSTM step, D the box dimension, as the
  /// paper's network counts them (the zero-state and constant-input shortcuts are not
  /// subtracted).
  double flopsPerPedestrian(Eigen::Index observe, Eigen::Index horizon = -1) const {
    if (horizon < 0) horizon = config_.horizon;
    const double h = double(config_.hiddenSize);
    const double steps = double(observe - 1) + (config_.positionEncoder ? double(observe) : 0.0) +
                         double(horizon) * (config_.classHead() ? 2.0 : 1.0);
    return steps * 2 * 4 * h * (double(config_.boxDim()) + h);
  }
  const std::optional<SelfTest>& selfTest() const { return selfTest_; }
  /// The file's calibrated uncertainty ("uncertainty"), which predict() turns into
  /// Prediction::std; empty when the file has none.
  const std::optional<Uncertainty>& uncertainty() const { return uncertainty_; }

  /// A workspace for `capacity` pedestrians at a time (allocates). ONE PER CALLING
  /// THREAD: two threads predicting with the same workspace at once get wrong boxes,
  /// silently (it is the scratch memory of a call). threads = 2 adds a helper thread
  /// (see Workspace). A workspace serves the model that made it and any model of the
  /// same layout (hidden size, box width, weights form); predict() refuses another.
  /// Throws Error when capacity exceeds limits().maxBatch, when the model is empty
  /// (moved from), or when memory or the thread is refused.
  Workspace makeWorkspace(Eigen::Index capacity = 64, int threads = 1) const;

  /// Bytes that makeWorkspace(capacity, threads) allocates.
  double workspaceBytes(Eigen::Index capacity, int threads = 1) const {
    const double rows = double(speedEncoder_.stateRows()), hp = double(speedEncoder_.paddedHiddenSize());
    // int8: the quads and scale, and for the widening kernels the same as floats.
    const double quads = double(detail::roundUp(Eigen::Index(hp), 4));
    const double int8State = config_.int8Weights ? quads + 4 + (kernel().int8Products ? 0 : 4 * quads) : 0;
    const double perPedestrian = 2 * (2 * rows * sizeof(Scalar) + rows / 2 * 4 + hp * sizeof(Scalar) + int8State) +
                                 (4 * hp + 21) * sizeof(Scalar);
    return double(threads) * double(capacity) * perPedestrian;
  }

  /// Predicts `horizon` future boxes (-1: config().horizon) for N pedestrians.
  /// `observed` is D x (N * observe), D = config().boxDim(), pedestrian-major,
  /// 2 <= observe <= limits().maxSteps. A column-major matrix or block of one is read in
  /// place; another layout (row-major, strided) is copied by Eigen::Ref, which allocates. The attribute task fills out.attributes, the 2D task out.crossing. `out` is resized
  /// only when its shape differs, so a reused Prediction makes the call
  /// allocation-free. Throws Error on a non-finite input, naming pedestrian and step,
  /// and on a horizon beyond limits().maxSteps.
  void predict(const Eigen::Ref<const TrackBatch<Scalar>>& observed, Eigen::Index observe,
               Eigen::Index horizon, Workspace& ws, Prediction<Scalar>& out) const;

  /// The same into the caller's blocks, which must already have the output's shape
  /// (PredictionRef); throws Error otherwise. Never allocates, whatever N.
  void predict(const Eigen::Ref<const TrackBatch<Scalar>>& observed, Eigen::Index observe,
               Eigen::Index horizon, Workspace& ws, PredictionRef<Scalar> out) const;

  /// Convenience form: allocates its workspace and result.
  Prediction<Scalar> predict(const TrackBatch<Scalar>& observed, Eigen::Index observe,
                             Eigen::Index horizon = -1) const {
    Workspace ws = makeWorkspace(std::max<Eigen::Index>(1, std::min<Eigen::Index>(64, observed.cols() / std::max<Eigen::Index>(observe, 1))));
    Prediction<Scalar> out;
    predict(observed, observe, horizon, ws, out);
    return out;
  }

  /// Self-test bounds with BF16 weights: metres, and probability; in 2D the box bound
  /// is kBf16BoxTolerance2D px. A sanity bound (a broken kernel is off by metres or
  /// tens of pixels), not a guarantee: the error grows with the weights' scale
  /// (docs/bf16-accuracy.md measures it on the shipped files). Loading with
  /// LoadOptions::verifySelfTest checks the float model against the file's self-test,
  /// then the BF16 or int8 one within its bounds.
  static constexpr double kBf16BoxTolerance = 5e-2, kBf16AttributeTolerance = 5e-2, kBf16BoxTolerance2D = 2.0;
  /// The sanity bounds with int8 weights, looser: 8 bits of the recurrent weights and
  /// of every hidden state move a 60-step horizon by up to 0.1 m on the shipped files'
  /// self-tests, and a single probability near its decision boundary by up to 0.32 on
  /// their test sets (docs/bf16-accuracy.md): loading refuses a file past these, so they
  /// stay clear of that.
  static constexpr double kInt8BoxTolerance = 0.25, kInt8AttributeTolerance = 0.5, kInt8BoxTolerance2D = 5.0;

  /// Runs the file's self-test in Scalar. Tolerances: 1e-9 x max(1, max |predicted|)
  /// in double; twice PyTorch's own float32 error, floored at 1e-5, in float; the
  /// kBf16 bounds with BF16 weights, the kInt8 ones with int8 weights.
  SelfTestResult checkSelfTest() const;

 private:
  // An enum cast from an integer out of its range (Task(42)) is refused, not read as
  // some default by a switch.
  static void checkEnums(const std::optional<Task>& task, const std::optional<DecoderMode>& decoder,
                         const std::optional<InputFrame>& frame, const std::string& where) {
    const auto out = [](auto v, auto last) { return int(v) < 0 || int(v) > int(last); };
    if (task && out(*task, Task::Box2DIntention)) throw Error(where + ": task = Task(" + std::to_string(int(*task)) + "): not a Task value");
    if (decoder && out(*decoder, DecoderMode::Feedback))
      throw Error(where + ": decoder = DecoderMode(" + std::to_string(int(*decoder)) + "): not a DecoderMode value");
    if (frame && out(*frame, InputFrame::LastObserved))
      throw Error(where + ": input frame = InputFrame(" + std::to_string(int(*frame)) + "): not an InputFrame value");
  }

  // Loading: the tensors' shapes, the file's configuration (its metadata), the cells,
  // then the options over the file's configuration, each step in that order (the
  // self-test runs on the file's configuration, fileConfig_).
  void init(const SafetensorsFile& file, const LoadOptions& options) {
    const std::string& p = file.path();
    limits_ = options.limits;
    checkEnums(options.task, options.decoder, options.inputFrame, p);
    const Eigen::Index dim = readShape(file);
    readConfig(file, options, dim);
    readCells(file, options, dim);
    config_.kernel = speedEncoder_.kernel().kernel;
    fileConfig_ = config_;
    const bool verify = selfTest_ && options.verifySelfTest;
    if (verify) requireSelfTest(p);
    applyOptions(file, options, dim == 4);
    if (options.bf16Weights && options.int8Weights)
      throw Error(p + ": BF16 and int8 weights were both asked: they exclude each other");
    if (options.bf16Weights) reducePrecision(Reduced::bf16, p);
    if (options.int8Weights) reducePrecision(Reduced::int8, p);
    // Again on the reduced model, within its sanity bounds: the float check above does
    // not reach the BF16 and int8 kernels.
    if (verify && (options.bf16Weights || options.int8Weights)) requireSelfTest(p);
  }

  // The hidden size (into config_) and the box dimension of the tensors.
  Eigen::Index readShape(const SafetensorsFile& file) {
    const std::string& p = file.path();
    const auto& hh = file.entry("speed_encoder.weight_hh_l0");
    if (hh.shape.size() != 2 || hh.shape[0] != 4 * hh.shape[1] || hh.shape[1] <= 0)
      throw Error(p + ": tensor 'speed_encoder.weight_hh_l0' has shape " +
                  SafetensorsFile::shapeString(hh.shape) + ", expected [4H, H]");
    const Eigen::Index h = hh.shape[1];
    detail::checkLimit(p + ": hidden size", h, limits_.maxHiddenSize, "maxHiddenSize");
    // The box dimension is the encoders' input width: 6 in 3D, 4 in 2D.
    const auto& ih = file.entry("speed_encoder.weight_ih_l0");
    if (ih.shape.size() != 2 || (ih.shape[1] != 4 && ih.shape[1] != 6))
      throw Error(p + ": tensor 'speed_encoder.weight_ih_l0' has shape " + SafetensorsFile::shapeString(ih.shape) +
                  ", expected [4H, 6] (3D task) or [4H, 4] (2D task)");
    if (Hidden != Eigen::Dynamic && h != Hidden)
      throw Error(p + ": hidden size " + std::to_string(h) + ", this PVLSTM is compiled for " +
                  std::to_string(Hidden) + " (use Eigen::Dynamic for any size)");
    config_.hiddenSize = h;
    checkMeta(file, "hidden_size", h);
    return ih.shape[1];
  }

  // The file's configuration, self-test and uncertainty from its metadata (and, for a
  // file that does not name its task, options.task).
  void readConfig(const SafetensorsFile& file, const LoadOptions& options, Eigen::Index dim) {
    const std::string& p = file.path();
    const WeightsMetadata meta = readMetadata(file, dim, limits_);
    if (options.task && boxDimension(*options.task) != dim)
      throw Error(p + ": task " + taskName(*options.task) + " asked, but the tensors take " + std::to_string(dim) +
                  "-wide boxes (" + (dim == 4 ? "the 2D task" : "a 3D task") + ")");
    config_.observe = meta.observe;
    config_.horizon = meta.predict;
    // 4-wide boxes have one task; a 3D file must say which of its two it was trained for.
    if (meta.task) config_.task = *meta.task;
    else if (dim == 4) config_.task = Task::Box2DIntention;
    else if (!options.task) throw Error(p + ": no 'task' in the metadata: give the task (--task)");
    if (options.task && !meta.task) config_.task = *options.task;
    const bool is2D = dim == 4;
    config_.decoder = meta.decoder ? *meta.decoder : is2D ? DecoderMode::Feedback : DecoderMode::LastVelocity;
    config_.clamp = meta.clamp;
    config_.inputFrame = meta.inputFrame;
    if (is2D && config_.inputFrame != InputFrame::Absolute)
      throw Error(p + ": metadata 'input_frame' = " + inputFrameName(config_.inputFrame) +
                  ": the 2D task takes absolute image coordinates only");
    if (!is2D && (meta.hardtanhLimit || meta.imageSize))
      throw Error(p + ": metadata '" + (meta.hardtanhLimit ? "hardtanh_limit" : "image_size") +
                  "' belongs to the 2D task, but the tensors are of a 3D task");
    if (meta.hardtanhLimit) config_.hardtanhLimit = checkedHardtanh(*meta.hardtanhLimit, p + ": metadata 'hardtanh_limit'");
    if (meta.imageSize) config_.imageSize = checkedImage(*meta.imageSize, p + ": metadata 'image_size'");
    if (meta.fps) config_.fps = *meta.fps;
    if (meta.crossingThreshold && !is2D)
      throw Error(p + ": metadata 'crossing_threshold' belongs to the 2D task, but the tensors are of a 3D task");
    if (meta.crossingThreshold) config_.crossingThreshold = *meta.crossingThreshold;
    selfTest_ = meta.selfTest;
    uncertainty_ = meta.uncertainty;
    // Attribute probabilities in the self-test mean it was made by the attribute task.
    if (selfTest_ && selfTest_->attributes.size()) config_.task = Task::Box3DAttribute;
  }

  // The LSTM cells and linear heads, on one kernel.
  void readCells(const SafetensorsFile& file, const LoadOptions& options, Eigen::Index dim) {
    const bool hasPos = file.contains("pos_encoder.weight_ih_l0") || file.contains("pos_encoder.weight_hh_l0");
    config_.positionEncoder = hasPos;
    // Resolved once, so that every cell runs the same kernel (BBOXPRED_KERNEL is read once).
    config_.kernel = kernelInfo(options.kernel).kernel;
    speedEncoder_ = lstm(file, "speed_encoder.", "_l0");
    if (hasPos) posEncoder_ = lstm(file, "pos_encoder.", "_l0");
    speedDecoder_ = lstm(file, "speed_decoder.", "");
    fcSpeedW_ = linear(file, "fc_speed.", dim);
    fcSpeedB_ = file.matrix<Scalar>("fc_speed.bias", dim);
    if (dim == 4) {
      classDecoder_ = lstm(file, "crossing_decoder.", "");
      fcClassW_ = linear(file, "fc_crossing.0.", 2);
      fcClassB_ = file.matrix<Scalar>("fc_crossing.0.bias", 2);
    } else if (config_.attribute() || (options.task && *options.task == Task::Box3DAttribute)) {
      classDecoder_ = lstm(file, "attrib_decoder.", "");
      fcClassW_ = linear(file, "fc_attrib.0.", 3);
      fcClassB_ = file.matrix<Scalar>("fc_attrib.0.bias", 3);
    }
    if (!classDecoder_.empty()) {
      posEmbW_ = linear(file, "pos_embedding.0.", dim);
      posEmbB_ = file.matrix<Scalar>("pos_embedding.0.bias", dim);
    }
  }

  // The options over the file's configuration.
  void applyOptions(const SafetensorsFile& file, const LoadOptions& options, bool is2D) {
    const std::string& p = file.path();
    if (options.task) {
      if (*options.task == Task::Box3DAttribute && !file.meta("task").empty() && !config_.attribute())
        throw Error(p + ": task 3D_bounding_box-attribute asked, but the file says '" + file.meta("task") +
                    "': its attribute head is untrained");
      config_.task = *options.task;
    }
    if (options.horizon) {
      detail::checkLimit(p + ": horizon", *options.horizon, limits_.maxSteps, "maxSteps");
      config_.horizon = *options.horizon;
    }
    if (config_.horizon == 0) throw Error(p + ": no 'predict' in the metadata: give the horizon (--horizon)");
    if (options.decoder) config_.decoder = *options.decoder;
    if (options.clamp) config_.clamp = *options.clamp;
    if (options.inputFrame) {
      if (is2D && *options.inputFrame != InputFrame::Absolute)
        throw Error(p + ": input frame " + inputFrameName(*options.inputFrame) +
                    " asked: the 2D task takes absolute image coordinates only");
      config_.inputFrame = *options.inputFrame;
    }
    if (!is2D && (options.hardtanhLimit || options.imageSize))
      throw Error(p + ": a hardtanh limit or image size was given, but these belong to the 2D task and the file is 3D");
    if (options.hardtanhLimit) config_.hardtanhLimit = checkedHardtanh(*options.hardtanhLimit, p);
    if (options.imageSize) config_.imageSize = checkedImage(*options.imageSize, p);
    if (options.fps) config_.fps = checkedFps(*options.fps, p);
    if (options.crossingThreshold) {
      if (!is2D) throw Error(p + ": a crossing threshold was given, but it belongs to the 2D task and the file is 3D");
      if (!(*options.crossingThreshold > 0 && *options.crossingThreshold < 1))
        throw Error(p + ": the crossing threshold must be in (0, 1): " + shortNumber(*options.crossingThreshold));
      config_.crossingThreshold = *options.crossingThreshold;
    }
  }

  // Throws Error naming the file `p` when this model (float, or its BF16 or int8 form)
  // does not pass the file's self-test.
  void requireSelfTest(const std::string& p) const {
    SelfTestResult r;
    try {
      r = checkSelfTest();
    } catch (const Error& e) {
      throw Error(p + ": metadata 'selftest': " + e.what());
    }
    if (r.passed()) return;
    const char* reduced = config_.int8Weights ? "int8" : config_.bf16Weights ? "BF16" : nullptr;
    const std::string errors = shortNumber(r.boxError) + " (" + (reduced ? "sanity bound " : "tolerance ") +
                               shortNumber(r.boxTolerance) + "), " + (fileConfig_.crossing() ? "crossing" : "attributes") +
                               " by " + shortNumber(r.attributeError) + " (" + (reduced ? "bound " : "tolerance ") +
                               shortNumber(r.attributeTolerance) + ")";
    if (!reduced) throw Error(p + ": self-test FAILED: this build's boxes differ from PyTorch's by " + errors);
    throw Error(p + ": self-test FAILED with " + reduced + " weights: the boxes differ from PyTorch's by " + errors +
                ": this build's reduced-precision kernel is broken, or the file's weights do not survive " +
                (config_.int8Weights ? "8 bits" : "BF16") + " (docs/bf16-accuracy.md)");
  }

  // Checked in the model's scalar, where they are used: 1e-46 is a positive double but
  // 0 in float, 1e39 a finite double but an infinite float.
  static double checkedHardtanh(double v, const std::string& where) {
    if (!(std::isfinite(Scalar(v)) && Scalar(v) >= Scalar(1e-3)))
      throw Error(where + ": the hardtanh limit must be a finite number > 0, at least 1e-3 px per frame and within " +
                  scalarName() + ": " + shortNumber(v));
    return v;
  }
  static const char* scalarName() { return sizeof(Scalar) == sizeof(float) ? "float" : "double"; }
  static double checkedFps(double v, const std::string& where) {
    if (!(std::isfinite(v) && v > 0)) throw Error(where + ": fps = " + shortNumber(v) + ": must be a finite positive rate, Hz");
    return v;
  }
  static ImageSize checkedImage(const ImageSize& v, const std::string& where) {
    const auto ok = [](double x) { return std::isfinite(Scalar(x)) && Scalar(x) >= Scalar(1); };
    if (!ok(v.width) || !ok(v.height))
      throw Error(where + ": the image size must be finite and > 0, at least 1 x 1 px and within " + scalarName() + ": " +
                  shortNumber(v.width) + "x" + shortNumber(v.height));
    return v;
  }

  static PVLSTM makeRandom(const ModelConfig& config, unsigned seed, const Limits& limits) {
    if (Hidden != Eigen::Dynamic && config.hiddenSize != Hidden) throw Error("PVLSTM::random: hidden size differs from the compiled one");
    checkEnums(config.task, config.decoder, config.inputFrame, "PVLSTM::random");
    if (!(config.crossingThreshold > 0 && config.crossingThreshold < 1) || !(config.fps >= 0 && std::isfinite(config.fps)) ||
        config.observe < 0)
      throw Error("PVLSTM::random: crossingThreshold must be in (0, 1), fps finite and >= 0, observe >= 0");
    std::mt19937 rng(seed);
    const Eigen::Index h = config.hiddenSize;
    std::uniform_real_distribution<double> u(-1 / std::sqrt(double(h)), 1 / std::sqrt(double(h)));
    const auto m = [&](Eigen::Index r, Eigen::Index c) {
      Eigen::MatrixXd x(r, c);
      for (Eigen::Index i = 0; i < x.size(); ++i) x.data()[i] = u(rng);
      return x;
    };
    const Kernel kernel = kernelInfo(config.kernel).kernel;  // once for every cell
    const Eigen::Index dim = config.boxDim();
    const auto cell = [&] { return Cell(m(4 * h, dim), m(4 * h, h), m(4 * h, 1), m(4 * h, 1), kernel); };
    PVLSTM p;
    p.limits_ = limits;
    p.config_ = p.fileConfig_ = config;
    if (config.crossing() && config.inputFrame != InputFrame::Absolute)
      throw Error("PVLSTM::random: the 2D task takes absolute image coordinates only");
    checkedHardtanh(config.hardtanhLimit, "PVLSTM::random");
    checkedImage(config.imageSize, "PVLSTM::random");
    p.speedEncoder_ = cell();
    if (config.positionEncoder) p.posEncoder_ = cell();
    p.speedDecoder_ = cell();
    p.classDecoder_ = cell();
    const Eigen::Index hp = p.speedEncoder_.paddedHiddenSize();
    const auto lin = [&](Eigen::Index rows, RowMatrixX& w, VectorX& b) {
      w = RowMatrixX::Zero(rows, hp);
      w.leftCols(h) = m(rows, h).template cast<Scalar>();
      b = m(rows, 1).template cast<Scalar>();
    };
    lin(dim, p.fcSpeedW_, p.fcSpeedB_);
    lin(config.crossing() ? 2 : 3, p.fcClassW_, p.fcClassB_);
    lin(dim, p.posEmbW_, p.posEmbB_);
    p.config_.bf16Weights = p.config_.int8Weights = false;
    p.config_.kernel = p.fileConfig_.kernel = p.speedEncoder_.kernel().kernel;
    if (config.bf16Weights && config.int8Weights)
      throw Error("PVLSTM::random: BF16 and int8 weights exclude each other");
    if (config.bf16Weights) p.reducePrecision(Reduced::bf16, "PVLSTM::random");
    if (config.int8Weights) p.reducePrecision(Reduced::int8, "PVLSTM::random");
    return p;
  }

  static std::string shortNumber(double v) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.3g", v);
    return buf;
  }

  static void checkMeta(const SafetensorsFile& f, const char* key, Eigen::Index value) {
    const std::string v = f.meta(key);
    if (!v.empty() && v != std::to_string(value))
      throw Error(f.path() + ": metadata '" + key + "' = " + v + " but the tensors say " + std::to_string(value));
  }

  Cell lstm(const SafetensorsFile& f, const std::string& prefix, const std::string& suffix) const {
    const Eigen::Index h = config_.hiddenSize;
    return f.withMatrix<Scalar>(prefix + "weight_hh" + suffix, 4 * h, h, [&](const auto& whh) {
      return Cell(f.matrix<Scalar>(prefix + "weight_ih" + suffix, 4 * h, fcInput(f)), whh,
                  f.matrix<Scalar>(prefix + "bias_ih" + suffix, 4 * h),
                  f.matrix<Scalar>(prefix + "bias_hh" + suffix, 4 * h), config_.kernel);
    });
  }

  // The box dimension of the file's tensors (init() has checked it is 4 or 6).
  static Eigen::Index fcInput(const SafetensorsFile& f) { return f.entry("speed_encoder.weight_ih_l0").shape[1]; }

  // A Linear(H -> rows) weight, zero-padded to the cell's padded hidden size so that
  // it applies to the whole state column.
  RowMatrixX linear(const SafetensorsFile& f, const std::string& prefix, Eigen::Index rows) const {
    RowMatrixX w = RowMatrixX::Zero(rows, speedEncoder_.paddedHiddenSize());
    w.leftCols(config_.hiddenSize) = f.matrix<Scalar>(prefix + "weight", rows, config_.hiddenSize);
    return w;
  }

  void check(const Eigen::Ref<const TrackBatch<Scalar>>& obs, Eigen::Index observe, Eigen::Index horizon,
             const Workspace& ws) const {
    requireModel("PVLSTM::predict");
    if (observe < 2) throw Error("PVLSTM::predict: observe = " + std::to_string(observe) + ": a track needs at least 2 boxes");
    detail::checkLimit("PVLSTM::predict: observe", observe, limits_.maxSteps, "maxSteps");
    detail::checkLimit("PVLSTM::predict: horizon", horizon, limits_.maxSteps, "maxSteps");
    if (obs.rows() != config_.boxDim())
      throw Error("PVLSTM::predict: observed has " + std::to_string(obs.rows()) + " rows, " +
                  std::to_string(config_.boxDim()) + " expected (" + taskName(config_.task) + ")");
    if (obs.cols() % observe) throw Error("PVLSTM::predict: " + std::to_string(obs.cols()) + " columns is not a multiple of observe = " + std::to_string(observe));
    if (ws.capacity() == 0 || ws.layout_ != layout())
      throw Error("PVLSTM::predict: workspace not made by this model's makeWorkspace() (nor one of its layout)");
    for (Eigen::Index c = 0; c < obs.cols(); ++c)
      if (!obs.col(c).allFinite())
        throw Error("PVLSTM::predict: non-finite box for pedestrian " + std::to_string(c / observe) + ", step " + std::to_string(c % observe));
  }

  void run(const ModelConfig& cfg, const Eigen::Ref<const TrackBatch<Scalar>>& observed, Eigen::Index observe,
           Eigen::Index horizon, Workspace& ws, Prediction<Scalar>& out) const {
    check(observed, observe, horizon, ws);
    const Eigen::Index n = observed.cols() / observe, dim = cfg.boxDim();
    const Eigen::Index attrCols = cfg.attribute() ? n * horizon : 0, crossCols = cfg.crossing() ? n * horizon : 0;
    detail::asError("PVLSTM::predict: output", [&] {
      if (out.boxes.rows() != dim || out.boxes.cols() != n * horizon) out.boxes.resize(dim, n * horizon);
      if (out.attributes.rows() != 3 || out.attributes.cols() != attrCols) out.attributes.resize(3, attrCols);
      if (out.crossing.rows() != 2 || out.crossing.cols() != crossCols) out.crossing.resize(2, crossCols);
    });
    PredictionRef<Scalar> ref{out.boxes, out.attributes, out.crossing};
    runChecked(cfg, observed, observe, horizon, ws, ref);
  }

  void runInto(const ModelConfig& cfg, const Eigen::Ref<const TrackBatch<Scalar>>& observed, Eigen::Index observe,
               Eigen::Index horizon, Workspace& ws, PredictionRef<Scalar>& out) const {
    check(observed, observe, horizon, ws);
    const Eigen::Index n = observed.cols() / observe;
    const Eigen::Index attrCols = cfg.attribute() ? n * horizon : 0, crossCols = cfg.crossing() ? n * horizon : 0;
    if (out.boxes.rows() != cfg.boxDim() || out.boxes.cols() != n * horizon || out.attributes.cols() != attrCols ||
        (attrCols && out.attributes.rows() != 3) || out.crossing.cols() != crossCols || (crossCols && out.crossing.rows() != 2))
      throw Error("PVLSTM::predict: the output blocks do not have the prediction's shape (PredictionRef)");
    runChecked(cfg, observed, observe, horizon, ws, out);
  }

  // run() and runInto() once the input, workspace and output are checked.
  void runChecked(const ModelConfig& cfg, const Eigen::Ref<const TrackBatch<Scalar>>& observed, Eigen::Index observe,
                  Eigen::Index horizon, Workspace& ws, PredictionRef<Scalar>& out) const {
    const Eigen::Index n = observed.cols() / observe;
    // Two threads: a model with both encoders and both decoders runs them side by side
    // up to 128 pedestrians, where that measured faster than halving the batch, then
    // halves; other models split by halves once each half fills a register tile
    // (docs/benchmarks.md has the two-thread figures).
    const bool stages = cfg.positionEncoder && cfg.classHead();
    const Eigen::Index minSplit = stages ? 128 : 2 * speedEncoder_.tileWidth();
    const Eigen::Index split = ws.worker_ && n >= minSplit ? n / 2 : 0;
    const auto chunks = [&](Workspace& w, Eigen::Index begin, Eigen::Index end, detail::Worker* worker) {
      for (Eigen::Index n0 = begin; n0 < end; n0 += w.capacity())
        forward(cfg, observed, observe, horizon, n0, std::min(w.capacity(), end - n0), w, worker, out);
    };
    if (split) {  // the helper is busy with its half: neither half may hand it work
      auto helper = [&] { chunks(*ws.second_, split, n, nullptr); };
      detail::parallelInvoke(*ws.worker_, helper, [&] { chunks(ws, 0, split, nullptr); });
    } else {
      chunks(ws, 0, n, ws.worker_.get());
    }
  }

  // One chunk of nc <= capacity pedestrians starting at n0. With a free helper thread
  // the encoders run side by side, then the decoders: each pair uses disjoint buffers.
  void forward(const ModelConfig& cfg, const Eigen::Ref<const TrackBatch<Scalar>>& obs, Eigen::Index T,
               Eigen::Index horizon, Eigen::Index n0, Eigen::Index nc, Workspace& ws, detail::Worker* worker,
               PredictionRef<Scalar>& out) const {
    // The boxes as the network sees them: in the model's input frame (zero origin for
    // an absolute one, where subtracting it changes nothing).
    auto o = ws.origin_.leftCols(nc);
    if (cfg.inputFrame == InputFrame::LastObserved)  // 3D only (init() refuses it in 2D)
      for (Eigen::Index j = 0; j < nc; ++j) o.col(j).template head<3>() = obs.col((n0 + j) * T + T - 1).template head<3>();
    const auto origin = [&](Eigen::Index j) { return o.col(j); };
    const auto box = [&](Eigen::Index j, Eigen::Index t) { return obs.col((n0 + j) * T + t) - o.col(j); };
    auto& S = ws.speed_;
    auto& P = ws.pos_;
    const auto speedEncoder = [&] {
      for (Eigen::Index t = 1; t < T; ++t) {
        auto x = S.input(nc);
        for (Eigen::Index j = 0; j < nc; ++j) x.col(j) = box(j, t) - box(j, t - 1);
        speedEncoder_.step(S, nc, t == 1);
      }
    };
    auto posEncoder = [&] {
      for (Eigen::Index t = 0; t < T; ++t) {
        auto x = P.input(nc);
        for (Eigen::Index j = 0; j < nc; ++j) x.col(j) = box(j, t);
        posEncoder_.step(P, nc, t == 0);
      }
    };
    if (!cfg.positionEncoder) speedEncoder();
    else if (worker) detail::parallelInvoke(*worker, posEncoder, speedEncoder);
    else {
      speedEncoder();
      posEncoder();
    }
    if (cfg.positionEncoder) {
      S.paddedHidden(nc) += P.paddedHidden(nc);
      S.paddedCell(nc) += P.paddedCell(nc);
    }
    const auto speedDecoder = [&] { decodeSpeed(cfg, box, origin, T, horizon, n0, nc, ws, out); };
    auto classDecoder = [&] { decodeClasses(box, T, horizon, n0, nc, ws, cfg.crossing() ? out.crossing : out.attributes); };
    if (!cfg.classHead()) return speedDecoder();
    // The attribute or crossing decoder starts from the same summed state.
    P.paddedHidden(nc) = S.paddedHidden(nc);
    P.paddedCell(nc) = S.paddedCell(nc);
    if (worker) detail::parallelInvoke(*worker, classDecoder, speedDecoder);
    else {
      speedDecoder();
      classDecoder();
    }
  }

  template <typename Box, typename Origin>
  void decodeSpeed(const ModelConfig& cfg, const Box& box, const Origin& origin, Eigen::Index T, Eigen::Index horizon,
                   Eigen::Index n0, Eigen::Index nc, Workspace& ws, PredictionRef<Scalar>& out) const {
    auto& S = ws.speed_;
    auto v = ws.velocity_.leftCols(nc);
    auto pos = ws.position_.leftCols(nc);
    for (Eigen::Index j = 0; j < nc; ++j) {
      v.col(j) = box(j, T - 1) - box(j, T - 2);
      pos.col(j) = box(j, T - 1);
    }
    S.input(nc) = v;
    const bool feedback = cfg.decoder == DecoderMode::Feedback;
    const bool is2D = cfg.crossing();
    const Scalar limit = Scalar(cfg.hardtanhLimit);
    const PositionClamp clamp = !cfg.clamp ? PositionClamp::None : is2D ? PositionClamp::Image2D : PositionClamp::Reference3D;
    if (!feedback) speedDecoder_.projectInput(S, nc, ws.pre_);
    for (Eigen::Index s = 0; s < horizon; ++s) {
      if (feedback) speedDecoder_.step(S, nc);
      else speedDecoder_.step(S, nc, ws.pre_);
      v.noalias() = fcSpeedW_.lazyProduct(S.paddedHidden(nc));
      v.colwise() += fcSpeedB_;
      if (is2D) v = v.cwiseMax(-limit).cwiseMin(limit);  // the 2D branch's hardtanh
      pos += v;
      for (Eigen::Index j = 0; j < nc; ++j) {
        auto b = out.boxes.col((n0 + j) * horizon + s);
        b = pos.col(j);
        clampPosition(b, clamp, cfg.imageSize);
        if (cfg.inputFrame == InputFrame::LastObserved) b += origin(j);
      }
      if (feedback) S.input(nc) = v;
    }
  }

  // The attribute or crossing decoder: probabilities = softmax(relu(fc(h))) into
  // `probs` (classes x N * horizon), next input relu(pos_embedding(h)).
  template <typename Box>
  void decodeClasses(const Box& box, Eigen::Index T, Eigen::Index horizon, Eigen::Index n0, Eigen::Index nc,
                     Workspace& ws, Eigen::Ref<TrackBatch<Scalar>> probs) const {
    auto& P = ws.pos_;
    auto logits = ws.logits_.topLeftCorner(fcClassW_.rows(), nc);
    for (Eigen::Index j = 0; j < nc; ++j) P.input(nc).col(j) = box(j, T - 1);
    for (Eigen::Index s = 0; s < horizon; ++s) {
      classDecoder_.step(P, nc);
      logits.noalias() = fcClassW_.lazyProduct(P.paddedHidden(nc));
      logits.colwise() += fcClassB_;
      logits = logits.cwiseMax(Scalar(0));
      for (Eigen::Index j = 0; j < nc; ++j) {
        const auto l = logits.col(j).array();
        const auto e = (l - l.maxCoeff()).exp();
        probs.col((n0 + j) * horizon + s) = (e / e.sum()).matrix();
      }
      auto x = P.input(nc);
      x.noalias() = posEmbW_.lazyProduct(P.paddedHidden(nc));
      x.colwise() += posEmbB_;
      x = x.cwiseMax(Scalar(0));
    }
  }

  PVLSTM() = default;

  // A moved-from model has no weights: every entry point refuses it.
  void requireModel(const char* who) const {
    if (speedEncoder_.empty()) throw Error(std::string(who) + ": an empty model (moved from)");
  }

  typename Workspace::Layout layout() const {
    const bool int8 = config_.int8Weights;
    return {speedEncoder_.stateRows(), speedEncoder_.paddedHiddenSize(), config_.boxDim(), config_.bf16Weights, int8,
            int8 && kernel().int8Products};
  }

  enum class Reduced { bf16, int8 };

  // LoadOptions::bf16Weights or int8Weights, at load only: a loaded model stays immutable.
  void reducePrecision(Reduced form, const std::string& where) {
    const bool int8 = form == Reduced::int8;
    if constexpr (!std::is_same<Scalar, float>::value) {
      throw Error(where + ": " + (int8 ? "int8" : "BF16") + " weights need a float model (PVLSTM<float>, not double)");
    } else {
      const char* const names[] = {"speed_encoder", "pos_encoder", "speed_decoder",
                                   config_.crossing() ? "crossing_decoder" : "attrib_decoder"};
      Cell* const cells[] = {&speedEncoder_, &posEncoder_, &speedDecoder_, &classDecoder_};
      for (int i = 0; i < 4; ++i) {
        if (cells[i]->empty()) continue;
        try {
          int8 ? cells[i]->quantizeWeightsToInt8() : cells[i]->convertWeightsToBf16();
        } catch (const Error& e) {
          throw Error(where + ": tensors '" + names[i] + ".weight_*': " + e.what());
        }
      }
      (int8 ? config_.int8Weights : config_.bf16Weights) = true;
    }
  }

  ModelConfig config_, fileConfig_;
  Limits limits_;
  // classDecoder_ is the attribute decoder (3D) or the crossing decoder (2D), with its
  // head fcClass (3 or 2 outputs) and the shared pos_embedding feedback.
  Cell speedEncoder_, posEncoder_, speedDecoder_, classDecoder_;
  RowMatrixX fcSpeedW_, fcClassW_, posEmbW_;
  VectorX fcSpeedB_, fcClassB_, posEmbB_;
  std::optional<SelfTest> selfTest_;
  std::optional<Uncertainty> uncertainty_;
};

// The entry points are defined out of the class, so not inline: in compiled mode the
// extern template declarations below keep a user's translation unit from instantiating
// them and everything they call.
template <typename Scalar_, int Hidden>
PVLSTM<Scalar_, Hidden>::PVLSTM(const SafetensorsFile& file, const LoadOptions& options) {
  detail::asError(file.path(), [&] { init(file, options); });
}

template <typename Scalar_, int Hidden>
PVLSTM<Scalar_, Hidden> PVLSTM<Scalar_, Hidden>::random(const ModelConfig& config, unsigned seed,
                                                const Limits& limits) {
  detail::checkLimit("PVLSTM::random: hidden size", config.hiddenSize, limits.maxHiddenSize, "maxHiddenSize");
  detail::checkLimit("PVLSTM::random: horizon", config.horizon, limits.maxSteps, "maxSteps");
  return detail::asError("PVLSTM::random", [&] { return makeRandom(config, seed, limits); });
}

template <typename Scalar_, int Hidden>
typename PVLSTM<Scalar_, Hidden>::Workspace PVLSTM<Scalar_, Hidden>::makeWorkspace(Eigen::Index capacity,
                                                                             int threads) const {
  detail::checkLimit("PVLSTM::makeWorkspace: capacity", capacity, limits_.maxBatch, "maxBatch");
  if (threads != 1 && threads != 2) throw Error("PVLSTM::makeWorkspace: 1 or 2 threads");
  if (workspaceBytes(capacity, threads) > double(limits_.maxWorkspaceBytes))
    throw Error("PVLSTM::makeWorkspace: a workspace for " + std::to_string(capacity) + " pedestrians takes " +
                std::to_string(std::uint64_t(workspaceBytes(capacity, threads)) >> 20) + " MiB, over the limit of " +
                std::to_string(limits_.maxWorkspaceBytes >> 20) + " MiB (Limits::maxWorkspaceBytes)");
  requireModel("PVLSTM::makeWorkspace");
  return detail::asError("PVLSTM::makeWorkspace", [&] {
    Workspace ws;
    ws.layout_ = layout();
    ws.speed_ = speedEncoder_.makeState(capacity);
    ws.pos_ = speedEncoder_.makeState(capacity);
    ws.pre_.setZero(4 * speedEncoder_.paddedHiddenSize(), capacity);
    const Eigen::Index dim = config_.boxDim();
    ws.velocity_.setZero(dim, capacity);
    ws.position_.setZero(dim, capacity);
    ws.origin_.setZero(dim, capacity);  // the size rows stay 0, and all of it for an absolute frame
    ws.logits_.setZero(3, capacity);
    if (threads == 2) {
      ws.second_ = std::make_unique<Workspace>(makeWorkspace(capacity, 1));
      ws.worker_ = std::make_unique<detail::Worker>();
    }
    return ws;
  });
}

template <typename Scalar_, int Hidden>
void PVLSTM<Scalar_, Hidden>::predict(const Eigen::Ref<const TrackBatch<Scalar>>& observed, Eigen::Index observe,
                                      Eigen::Index horizon, Workspace& ws, Prediction<Scalar>& out) const {
  const Eigen::Index h = horizon < 0 ? config_.horizon : horizon;
  run(config_, observed, observe, h, ws, out);
  if (uncertainty_ && h <= uncertainty_->steps()) {
    if (out.std.rows() != out.boxes.rows() || out.std.cols() != out.boxes.cols())
      out.std.resize(out.boxes.rows(), out.boxes.cols());
    predictStd<Scalar>(*uncertainty_, observed, observe, h, out.std);
  } else if (out.std.size() > 0) {
    out.std.resize(0, 0);
  }
}

template <typename Scalar_, int Hidden>
void PVLSTM<Scalar_, Hidden>::predict(const Eigen::Ref<const TrackBatch<Scalar>>& observed, Eigen::Index observe,
                                      Eigen::Index horizon, Workspace& ws, PredictionRef<Scalar> out) const {
  runInto(config_, observed, observe, horizon < 0 ? config_.horizon : horizon, ws, out);
}

template <typename Scalar_, int Hidden>
SelfTestResult PVLSTM<Scalar_, Hidden>::checkSelfTest() const {
  requireModel("checkSelfTest");
  if (!selfTest_) throw Error("checkSelfTest: the model file has no self-test");
  const SelfTest& st = *selfTest_;
  const double work = double(st.count) * flopsPerPedestrian(st.observe, st.horizon);
  if (!(work <= limits_.maxSelfTestFlops))  // a NaN limit refuses, it does not disable the bound
    throw Error("checkSelfTest: the self-test (" + std::to_string(st.count) + " tracks of " + std::to_string(st.observe) +
                " + " + std::to_string(st.horizon) + " steps) takes " + shortNumber(work) +
                " floating-point operations, over the limit of " + shortNumber(limits_.maxSelfTestFlops) +
                " (Limits::maxSelfTestFlops)");
  // The self-test is defined with the file's own task and horizon.
  ModelConfig cfg = fileConfig_;
  if (!cfg.crossing()) cfg.task = st.attributes.size() ? Task::Box3DAttribute : Task::Box3D;
  if (st.boxDim() != cfg.boxDim())
    throw Error("checkSelfTest: the self-test's boxes have " + std::to_string(st.boxDim()) + " components, the model's " +
                std::to_string(cfg.boxDim()));
  Workspace ws = makeWorkspace(st.count);
  Prediction<Scalar> out;
  run(cfg, st.observed.template cast<Scalar>(), st.observe, st.horizon, ws, out);
  const TrackBatch<double>& probs = cfg.crossing() ? st.crossing : st.attributes;
  const TrackBatch<Scalar>& got = cfg.crossing() ? out.crossing : out.attributes;
  if (out.boxes.rows() != st.predicted.rows() || out.boxes.cols() != st.predicted.cols() ||
      (probs.size() && got.cols() != probs.cols()))
    throw Error("checkSelfTest: the self-test's shapes do not match the model's output");
  SelfTestResult r;
  const bool isDouble = sizeof(Scalar) >= sizeof(double);
  r.boxError = (out.boxes.template cast<double>() - st.predicted).cwiseAbs().maxCoeff();
  r.boxTolerance = isDouble ? 1e-9 * std::max(1.0, st.predicted.cwiseAbs().maxCoeff())
                            : std::max(2 * st.f32Error, 1e-5);
  if (config_.bf16Weights) r.boxTolerance = cfg.crossing() ? kBf16BoxTolerance2D : kBf16BoxTolerance;
  if (config_.int8Weights) r.boxTolerance = cfg.crossing() ? kInt8BoxTolerance2D : kInt8BoxTolerance;
  if (probs.size()) {
    const double f32 = cfg.crossing() ? st.f32CrossingError : st.f32AttrError;
    r.attributeError = (got.template cast<double>() - probs).cwiseAbs().maxCoeff();
    r.attributeTolerance = isDouble ? 1e-9 : std::max(2 * f32, 1e-5);
    if (config_.bf16Weights) r.attributeTolerance = kBf16AttributeTolerance;
    if (config_.int8Weights) r.attributeTolerance = kInt8AttributeTolerance;
  }
  return r;
}

#ifdef BBOXPRED_COMPILED
extern template class PVLSTM<float>;
extern template class PVLSTM<double>;
#endif

}  // namespace bboxpred

BBOXPRED_WARNINGS_POP

