// bboxpred — the PV-LSTM network (3D and 2D tasks), loaded from exported PyTorch weights.
#pragma once

#include <bboxpred/detail/mode.hpp>
#include <bboxpred/detail/model_loader.hpp>
#include <bboxpred/detail/warnings.hpp>
#include <bboxpred/detail/worker.hpp>
#include <bboxpred/error.hpp>
#include <bboxpred/limits.hpp>
#include <bboxpred/lstm.hpp>
#include <bboxpred/model_config.hpp>
#include <bboxpred/prediction.hpp>
#include <bboxpred/safetensors.hpp>
#include <bboxpred/uncertainty.hpp>
#include <bboxpred/velocity.hpp>
#include <bboxpred/weights.hpp>

#include <Eigen/Core>

#include <algorithm>
#include <memory>
#include <cmath>
#include <optional>
#include <string>
#include <type_traits>

BBOXPRED_WARNINGS_PUSH

namespace bboxpred {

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
      WeightsForm weights = WeightsForm::Float;
      bool int8Products = false;
      bool operator!=(const Layout& o) const {
        return rows != o.rows || hidden != o.hidden || boxDim != o.boxDim || weights != o.weights ||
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
  const KernelInfo& kernel() const { return layers_.speedEncoder.kernel(); }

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
    const double rows = double(layers_.speedEncoder.stateRows()), hp = double(layers_.speedEncoder.paddedHiddenSize());
    // int8: the quads and scale, and for the widening kernels the same as floats.
    const double quads = double(detail::roundUp(Eigen::Index(hp), 4));
    const double int8State = config_.weights == WeightsForm::Int8 ? quads + 4 + (kernel().int8Products ? 0 : 4 * quads) : 0;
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

  /// Runs the file's self-test in Scalar. Tolerances: 1e-9 x max(1, max |predicted|)
  /// in double; twice PyTorch's own float32 error, floored at 1e-5, in float; the
  /// kBf16 bounds with BF16 weights, the kInt8 ones with int8 weights.
  SelfTestResult checkSelfTest() const;

 private:
  // Loading: the configuration (the file's, then the options'), the layers, then the
  // self-test on the float model, the reduced weights form, and the self-test again
  // within that form's bounds: the float check does not reach the BF16 and int8 kernels.
  void init(const SafetensorsFile& file, const LoadOptions& options) {
    const std::string& p = file.path();
    limits_ = options.limits;
    detail::ResolvedConfig r = detail::resolveConfig<Scalar>(file, options, Hidden);
    layers_ = detail::readLayers<Scalar, Hidden>(file, r.file, r.file.classHead() || r.model.classHead());
    r.file.kernel = r.model.kernel = layers_.speedEncoder.kernel().kernel;
    config_ = fileConfig_ = r.file;
    selfTest_ = std::move(r.selfTest);
    uncertainty_ = std::move(r.uncertainty);
    const bool verify = selfTest_ && options.verifySelfTest;
    if (verify) requireSelfTest(p);
    detail::reduceLayers(layers_, r.model.weights, r.model.crossing(), p);
    config_ = r.model;
    if (verify && config_.weights != WeightsForm::Float) requireSelfTest(p);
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
    if (!r.passed()) detail::selfTestFailure(r, config_.weights, fileConfig_.crossing(), p);
  }

  static PVLSTM makeRandom(const ModelConfig& config, unsigned seed, const Limits& limits) {
    const char* where = "PVLSTM::random";
    detail::validateConfig<Scalar>(config, Hidden, where);
    ModelConfig c = config;
    c.kernel = kernelInfo(config.kernel).kernel;  // once for every cell
    PVLSTM p;
    p.limits_ = limits;
    p.layers_ = detail::randomLayers<Scalar, Hidden>(c, seed);
    c.kernel = p.layers_.speedEncoder.kernel().kernel;
    p.fileConfig_ = c;
    p.fileConfig_.weights = WeightsForm::Float;
    detail::reduceLayers(p.layers_, config.weights, config.crossing(), where);
    p.config_ = c;
    return p;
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
    const Eigen::Index minSplit = stages ? 128 : 2 * layers_.speedEncoder.tileWidth();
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
        layers_.speedEncoder.step(S, nc, t == 1);
      }
    };
    auto posEncoder = [&] {
      for (Eigen::Index t = 0; t < T; ++t) {
        auto x = P.input(nc);
        for (Eigen::Index j = 0; j < nc; ++j) x.col(j) = box(j, t);
        layers_.posEncoder.step(P, nc, t == 0);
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
    if (!feedback) layers_.speedDecoder.projectInput(S, nc, ws.pre_);
    for (Eigen::Index s = 0; s < horizon; ++s) {
      if (feedback) layers_.speedDecoder.step(S, nc);
      else layers_.speedDecoder.step(S, nc, ws.pre_);
      v.noalias() = layers_.fcSpeedW.lazyProduct(S.paddedHidden(nc));
      v.colwise() += layers_.fcSpeedB;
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
    auto logits = ws.logits_.topLeftCorner(layers_.fcClassW.rows(), nc);
    for (Eigen::Index j = 0; j < nc; ++j) P.input(nc).col(j) = box(j, T - 1);
    for (Eigen::Index s = 0; s < horizon; ++s) {
      layers_.classDecoder.step(P, nc);
      logits.noalias() = layers_.fcClassW.lazyProduct(P.paddedHidden(nc));
      logits.colwise() += layers_.fcClassB;
      logits = logits.cwiseMax(Scalar(0));
      for (Eigen::Index j = 0; j < nc; ++j) {
        const auto l = logits.col(j).array();
        const auto e = (l - l.maxCoeff()).exp();
        probs.col((n0 + j) * horizon + s) = (e / e.sum()).matrix();
      }
      auto x = P.input(nc);
      x.noalias() = layers_.posEmbW.lazyProduct(P.paddedHidden(nc));
      x.colwise() += layers_.posEmbB;
      x = x.cwiseMax(Scalar(0));
    }
  }

  PVLSTM() = default;

  // A moved-from model has no weights: every entry point refuses it.
  void requireModel(const char* who) const {
    if (layers_.speedEncoder.empty()) throw Error(std::string(who) + ": an empty model (moved from)");
  }

  typename Workspace::Layout layout() const {
    const bool int8 = config_.weights == WeightsForm::Int8;
    return {layers_.speedEncoder.stateRows(), layers_.speedEncoder.paddedHiddenSize(), config_.boxDim(), config_.weights,
            int8 && kernel().int8Products};
  }

  ModelConfig config_, fileConfig_;
  Limits limits_;
  detail::PVLSTMLayers<Scalar, Hidden> layers_;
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
    ws.speed_ = layers_.speedEncoder.makeState(capacity);
    ws.pos_ = layers_.speedEncoder.makeState(capacity);
    ws.pre_.setZero(4 * layers_.speedEncoder.paddedHiddenSize(), capacity);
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
                " + " + std::to_string(st.horizon) + " steps) takes " + detail::shortNumber(work) +
                " floating-point operations, over the limit of " + detail::shortNumber(limits_.maxSelfTestFlops) +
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
  if (config_.weights == WeightsForm::Bf16) r.boxTolerance = cfg.crossing() ? kBf16BoxTolerance2D : kBf16BoxTolerance;
  if (config_.weights == WeightsForm::Int8) r.boxTolerance = cfg.crossing() ? kInt8BoxTolerance2D : kInt8BoxTolerance;
  if (probs.size()) {
    const double f32 = cfg.crossing() ? st.f32CrossingError : st.f32AttrError;
    r.attributeError = (got.template cast<double>() - probs).cwiseAbs().maxCoeff();
    r.attributeTolerance = isDouble ? 1e-9 : std::max(2 * f32, 1e-5);
    if (config_.weights == WeightsForm::Bf16) r.attributeTolerance = kBf16AttributeTolerance;
    if (config_.weights == WeightsForm::Int8) r.attributeTolerance = kInt8AttributeTolerance;
  }
  return r;
}

#ifdef BBOXPRED_COMPILED
extern template class PVLSTM<float>;
extern template class PVLSTM<double>;
#endif

}  // namespace bboxpred

BBOXPRED_WARNINGS_POP

