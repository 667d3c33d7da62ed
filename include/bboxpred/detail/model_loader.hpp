// bboxpred — internals: loading a PV-LSTM file. resolveConfig() reads the tensors'
// shapes and the metadata and applies the options; readLayers() builds the cells and
// heads from the exporter's tensor names (which stay here, out of the model);
// reduceLayers() converts the cells to a reduced weights form; selfTestFailure() words
// a failed self-test. PVLSTM::init() resolves, reads the layers, runs the self-test on
// the float model, reduces, and runs it again within the reduced form's bounds. Every
// option is checked before the tensors are read and before any self-test runs.
#pragma once

#include <bboxpred/detail/warnings.hpp>
#include <bboxpred/error.hpp>
#include <bboxpred/limits.hpp>
#include <bboxpred/lstm.hpp>
#include <bboxpred/model_config.hpp>
#include <bboxpred/safetensors.hpp>
#include <bboxpred/uncertainty.hpp>
#include <bboxpred/weights.hpp>

#include <Eigen/Core>

#include <cmath>
#include <cstdio>
#include <optional>
#include <random>
#include <string>
#include <type_traits>

BBOXPRED_WARNINGS_PUSH

namespace bboxpred {
namespace detail {

inline std::string shortNumber(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3g", v);
  return buf;
}

/// What a file and the load options make of a model: the file's own configuration (its
/// self-test is defined with it), the configuration with the options applied, the box
/// dimension of the tensors, and the metadata's self-test and uncertainty.
struct ResolvedConfig {
  ModelConfig file, model;
  Eigen::Index boxDim = 0;
  std::optional<SelfTest> selfTest;
  std::optional<Uncertainty> uncertainty;
};

// An enum cast from an integer out of its range (Task(42)) is refused, not read as
// some default by a switch.
inline void checkEnums(const std::optional<Task>& task, const std::optional<DecoderMode>& decoder,
                       const std::optional<InputFrame>& frame, WeightsForm weights, const std::string& where) {
  const auto out = [](auto v, auto last) { return int(v) < 0 || int(v) > int(last); };
  if (task && out(*task, Task::Box2DIntention)) throw Error(where + ": task = Task(" + std::to_string(int(*task)) + "): not a Task value");
  if (decoder && out(*decoder, DecoderMode::Feedback))
    throw Error(where + ": decoder = DecoderMode(" + std::to_string(int(*decoder)) + "): not a DecoderMode value");
  if (frame && out(*frame, InputFrame::LastObserved))
    throw Error(where + ": input frame = InputFrame(" + std::to_string(int(*frame)) + "): not an InputFrame value");
  checkWeightsForm(weights, where);
}

// Checked in the model's scalar, where they are used: 1e-46 is a positive double but 0
// in float, 1e39 a finite double but an infinite float.
template <typename Scalar>
const char* scalarName() {
  return sizeof(Scalar) == sizeof(float) ? "float" : "double";
}
template <typename Scalar>
double checkedHardtanh(double v, const std::string& where) {
  if (!(std::isfinite(Scalar(v)) && Scalar(v) >= Scalar(1e-3)))
    throw Error(where + ": the hardtanh limit must be a finite number > 0, at least 1e-3 px per frame and within " +
                scalarName<Scalar>() + ": " + shortNumber(v));
  return v;
}
template <typename Scalar>
ImageSize checkedImage(const ImageSize& v, const std::string& where) {
  const auto ok = [](double x) { return std::isfinite(Scalar(x)) && Scalar(x) >= Scalar(1); };
  if (!ok(v.width) || !ok(v.height))
    throw Error(where + ": the image size must be finite and > 0, at least 1 x 1 px and within " + scalarName<Scalar>() +
                ": " + shortNumber(v.width) + "x" + shortNumber(v.height));
  return v;
}
inline double checkedFps(double v, const std::string& where) {
  if (!(std::isfinite(v) && v > 0)) throw Error(where + ": fps = " + shortNumber(v) + ": must be a finite positive rate, Hz");
  return v;
}

inline void checkMeta(const SafetensorsFile& f, const char* key, Eigen::Index value) {
  const std::string v = f.meta(key);
  if (!v.empty() && v != std::to_string(value))
    throw Error(f.path() + ": metadata '" + key + "' = " + v + " but the tensors say " + std::to_string(value));
}

// The hidden size (into r.file) and the box dimension (r.boxDim) of the tensors.
inline void readShape(const SafetensorsFile& file, const Limits& limits, int compiledHidden, ResolvedConfig& r) {
  const std::string& p = file.path();
  const auto& hh = file.entry("speed_encoder.weight_hh_l0");
  if (hh.shape.size() != 2 || hh.shape[0] != 4 * hh.shape[1] || hh.shape[1] <= 0)
    throw Error(p + ": tensor 'speed_encoder.weight_hh_l0' has shape " + SafetensorsFile::shapeString(hh.shape) +
                ", expected [4H, H]");
  const Eigen::Index h = hh.shape[1];
  checkLimit(p + ": hidden size", h, limits.maxHiddenSize, "maxHiddenSize");
  // The box dimension is the encoders' input width: 6 in 3D, 4 in 2D.
  const auto& ih = file.entry("speed_encoder.weight_ih_l0");
  if (ih.shape.size() != 2 || (ih.shape[1] != 4 && ih.shape[1] != 6))
    throw Error(p + ": tensor 'speed_encoder.weight_ih_l0' has shape " + SafetensorsFile::shapeString(ih.shape) +
                ", expected [4H, 6] (3D task) or [4H, 4] (2D task)");
  if (compiledHidden != Eigen::Dynamic && h != compiledHidden)
    throw Error(p + ": hidden size " + std::to_string(h) + ", this PVLSTM is compiled for " +
                std::to_string(compiledHidden) + " (use Eigen::Dynamic for any size)");
  r.file.hiddenSize = h;
  checkMeta(file, "hidden_size", h);
  r.boxDim = ih.shape[1];
  r.file.positionEncoder = file.contains("pos_encoder.weight_ih_l0") || file.contains("pos_encoder.weight_hh_l0");
}

// The file's configuration, self-test and uncertainty from its metadata (and, for a
// file that does not name its task, options.task).
template <typename Scalar>
void readFileConfig(const SafetensorsFile& file, const LoadOptions& options, ResolvedConfig& r) {
  const std::string& p = file.path();
  const Eigen::Index dim = r.boxDim;
  const bool is2D = dim == 4;
  ModelConfig& c = r.file;
  const WeightsMetadata meta = readMetadata(file, dim, options.limits);
  if (options.task && boxDimension(*options.task) != dim)
    throw Error(p + ": task " + taskName(*options.task) + " asked, but the tensors take " + std::to_string(dim) +
                "-wide boxes (" + (is2D ? "the 2D task" : "a 3D task") + ")");
  c.observe = meta.observe;
  c.horizon = meta.predict;
  // 4-wide boxes have one task; a 3D file must say which of its two it was trained for.
  if (meta.task) c.task = *meta.task;
  else if (is2D) c.task = Task::Box2DIntention;
  else if (!options.task) throw Error(p + ": no 'task' in the metadata: give the task (--task)");
  if (options.task && !meta.task) c.task = *options.task;
  c.decoder = meta.decoder ? *meta.decoder : is2D ? DecoderMode::Feedback : DecoderMode::LastVelocity;
  c.clamp = meta.clamp;
  c.inputFrame = meta.inputFrame;
  if (is2D && c.inputFrame != InputFrame::Absolute)
    throw Error(p + ": metadata 'input_frame' = " + inputFrameName(c.inputFrame) +
                ": the 2D task takes absolute image coordinates only");
  if (!is2D && (meta.hardtanhLimit || meta.imageSize))
    throw Error(p + ": metadata '" + (meta.hardtanhLimit ? "hardtanh_limit" : "image_size") +
                "' belongs to the 2D task, but the tensors are of a 3D task");
  if (meta.hardtanhLimit) c.hardtanhLimit = checkedHardtanh<Scalar>(*meta.hardtanhLimit, p + ": metadata 'hardtanh_limit'");
  if (meta.imageSize) c.imageSize = checkedImage<Scalar>(*meta.imageSize, p + ": metadata 'image_size'");
  if (meta.fps) c.fps = *meta.fps;
  if (meta.crossingThreshold && !is2D)
    throw Error(p + ": metadata 'crossing_threshold' belongs to the 2D task, but the tensors are of a 3D task");
  if (meta.crossingThreshold) c.crossingThreshold = *meta.crossingThreshold;
  r.selfTest = meta.selfTest;
  r.uncertainty = meta.uncertainty;
  // Attribute probabilities in the self-test mean it was made by the attribute task.
  if (r.selfTest && r.selfTest->attributes.size()) c.task = Task::Box3DAttribute;
  // Resolved once, so that every cell runs the same kernel (BBOXPRED_KERNEL is read once).
  c.kernel = kernelInfo(options.kernel).kernel;
}

// The options over the file's configuration, into r.model.
template <typename Scalar>
void applyOptions(const SafetensorsFile& file, const LoadOptions& options, ResolvedConfig& r) {
  const std::string& p = file.path();
  const bool is2D = r.boxDim == 4;
  ModelConfig& c = r.model;
  c = r.file;
  if (options.task) {
    if (*options.task == Task::Box3DAttribute && !file.meta("task").empty() && !c.attribute())
      throw Error(p + ": task 3D_bounding_box-attribute asked, but the file says '" + file.meta("task") +
                  "': its attribute head is untrained");
    c.task = *options.task;
  }
  if (options.horizon) {
    checkLimit(p + ": horizon", *options.horizon, options.limits.maxSteps, "maxSteps");
    c.horizon = *options.horizon;
  }
  if (c.horizon == 0) throw Error(p + ": no 'predict' in the metadata: give the horizon (--horizon)");
  if (options.decoder) c.decoder = *options.decoder;
  if (options.clamp) c.clamp = *options.clamp;
  if (options.inputFrame) {
    if (is2D && *options.inputFrame != InputFrame::Absolute)
      throw Error(p + ": input frame " + inputFrameName(*options.inputFrame) +
                  " asked: the 2D task takes absolute image coordinates only");
    c.inputFrame = *options.inputFrame;
  }
  if (!is2D && (options.hardtanhLimit || options.imageSize))
    throw Error(p + ": a hardtanh limit or image size was given, but these belong to the 2D task and the file is 3D");
  if (options.hardtanhLimit) c.hardtanhLimit = checkedHardtanh<Scalar>(*options.hardtanhLimit, p);
  if (options.imageSize) c.imageSize = checkedImage<Scalar>(*options.imageSize, p);
  if (options.fps) c.fps = checkedFps(*options.fps, p);
  if (options.crossingThreshold) {
    if (!is2D) throw Error(p + ": a crossing threshold was given, but it belongs to the 2D task and the file is 3D");
    if (!(*options.crossingThreshold > 0 && *options.crossingThreshold < 1))
      throw Error(p + ": the crossing threshold must be in (0, 1): " + shortNumber(*options.crossingThreshold));
    c.crossingThreshold = *options.crossingThreshold;
  }
  c.weights = options.weights;
}

/// A file's configuration and the options' (ResolvedConfig). Throws Error naming the
/// file for a shape, metadata value or option that the model cannot run.
template <typename Scalar>
ResolvedConfig resolveConfig(const SafetensorsFile& file, const LoadOptions& options, int compiledHidden) {
  checkEnums(options.task, options.decoder, options.inputFrame, options.weights, file.path());
  ResolvedConfig r;
  readShape(file, options.limits, compiledHidden, r);
  readFileConfig<Scalar>(file, options, r);
  applyOptions<Scalar>(file, options, r);
  return r;
}

/// The checks of a configuration given whole (PVLSTM::random()): the compiled hidden
/// size, the enums, and the values resolveConfig() would refuse from a file or options.
/// A random model has no file, so neither its horizon nor fps needs to be set.
template <typename Scalar>
void validateConfig(const ModelConfig& c, int compiledHidden, const std::string& where) {
  if (compiledHidden != Eigen::Dynamic && c.hiddenSize != compiledHidden)
    throw Error(where + ": hidden size differs from the compiled one");
  checkEnums(c.task, c.decoder, c.inputFrame, c.weights, where);
  if (!(c.crossingThreshold > 0 && c.crossingThreshold < 1) || !(c.fps >= 0 && std::isfinite(c.fps)) || c.observe < 0)
    throw Error(where + ": crossingThreshold must be in (0, 1), fps finite and >= 0, observe >= 0");
  if (c.crossing() && c.inputFrame != InputFrame::Absolute)
    throw Error(where + ": the 2D task takes absolute image coordinates only");
  checkedHardtanh<Scalar>(c.hardtanhLimit, where);
  checkedImage<Scalar>(c.imageSize, where);
}

/// The network's layers: the four LSTM cells (classDecoder is the attribute decoder in
/// 3D, the crossing decoder in 2D; posEncoder is empty for a P-LSTM), the speed head,
/// the class head (3 or 2 outputs) and the shared pos_embedding feedback. The linear
/// weights are zero-padded to the cells' padded hidden size, so that they apply to a
/// whole state column.
template <typename Scalar, int Hidden>
struct PVLSTMLayers {
  using Cell = LSTMCell<Scalar, Eigen::Dynamic, Hidden>;
  using RowMatrixX = Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  using VectorX = Eigen::Matrix<Scalar, Eigen::Dynamic, 1>;
  Cell speedEncoder, posEncoder, speedDecoder, classDecoder;
  RowMatrixX fcSpeedW, fcClassW, posEmbW;
  VectorX fcSpeedB, fcClassB, posEmbB;
};

/// The layers of `file` for configuration `c` (resolveConfig()'s file configuration):
/// the class decoder when `classHead`.
template <typename Scalar, int Hidden>
PVLSTMLayers<Scalar, Hidden> readLayers(const SafetensorsFile& f, const ModelConfig& c, bool classHead) {
  using Layers = PVLSTMLayers<Scalar, Hidden>;
  const Eigen::Index h = c.hiddenSize, dim = c.boxDim();
  const auto lstm = [&](const std::string& prefix, const std::string& suffix) {
    return f.withMatrix<Scalar>(prefix + "weight_hh" + suffix, 4 * h, h, [&](const auto& whh) {
      return typename Layers::Cell(f.matrix<Scalar>(prefix + "weight_ih" + suffix, 4 * h, dim), whh,
                                   f.matrix<Scalar>(prefix + "bias_ih" + suffix, 4 * h),
                                   f.matrix<Scalar>(prefix + "bias_hh" + suffix, 4 * h), c.kernel);
    });
  };
  Layers l;
  const auto linear = [&](const std::string& prefix, Eigen::Index rows, typename Layers::RowMatrixX& w,
                          typename Layers::VectorX& b) {
    w = Layers::RowMatrixX::Zero(rows, l.speedEncoder.paddedHiddenSize());
    w.leftCols(h) = f.matrix<Scalar>(prefix + "weight", rows, h);
    b = f.matrix<Scalar>(prefix + "bias", rows);
  };
  l.speedEncoder = lstm("speed_encoder.", "_l0");
  if (c.positionEncoder) l.posEncoder = lstm("pos_encoder.", "_l0");
  l.speedDecoder = lstm("speed_decoder.", "");
  linear("fc_speed.", dim, l.fcSpeedW, l.fcSpeedB);
  if (c.crossing()) {
    l.classDecoder = lstm("crossing_decoder.", "");
    linear("fc_crossing.0.", 2, l.fcClassW, l.fcClassB);
  } else if (classHead) {
    l.classDecoder = lstm("attrib_decoder.", "");
    linear("fc_attrib.0.", 3, l.fcClassW, l.fcClassB);
  }
  if (!l.classDecoder.empty()) linear("pos_embedding.0.", dim, l.posEmbW, l.posEmbB);
  return l;
}

/// Layers with PyTorch's default initialisation, U(-1/sqrt(H), 1/sqrt(H)) for every
/// weight, seeded, on configuration `c`'s kernel.
template <typename Scalar, int Hidden>
PVLSTMLayers<Scalar, Hidden> randomLayers(const ModelConfig& c, unsigned seed) {
  using Layers = PVLSTMLayers<Scalar, Hidden>;
  std::mt19937 rng(seed);
  const Eigen::Index h = c.hiddenSize, dim = c.boxDim();
  std::uniform_real_distribution<double> u(-1 / std::sqrt(double(h)), 1 / std::sqrt(double(h)));
  const auto m = [&](Eigen::Index r, Eigen::Index cols) {
    Eigen::MatrixXd x(r, cols);
    for (Eigen::Index i = 0; i < x.size(); ++i) x.data()[i] = u(rng);
    return x;
  };
  const auto cell = [&] { return typename Layers::Cell(m(4 * h, dim), m(4 * h, h), m(4 * h, 1), m(4 * h, 1), c.kernel); };
  Layers l;
  l.speedEncoder = cell();
  if (c.positionEncoder) l.posEncoder = cell();
  l.speedDecoder = cell();
  l.classDecoder = cell();
  const Eigen::Index hp = l.speedEncoder.paddedHiddenSize();
  const auto lin = [&](Eigen::Index rows, typename Layers::RowMatrixX& w, typename Layers::VectorX& b) {
    w = Layers::RowMatrixX::Zero(rows, hp);
    w.leftCols(h) = m(rows, h).template cast<Scalar>();
    b = m(rows, 1).template cast<Scalar>();
  };
  lin(dim, l.fcSpeedW, l.fcSpeedB);
  lin(c.crossing() ? 2 : 3, l.fcClassW, l.fcClassB);
  lin(dim, l.posEmbW, l.posEmbB);
  return l;
}

/// Converts every cell of `l` to weights form `form` (Bf16 or Int8; Float leaves them):
/// when a model is made (loaded or random), so that the model stays immutable after. Errors name the cell's tensors
/// (`crossing`: the class decoder is the crossing one).
template <typename Scalar, int Hidden>
void reduceLayers(PVLSTMLayers<Scalar, Hidden>& l, WeightsForm form, bool crossing, const std::string& where) {
  if (form == WeightsForm::Float) return;
  const bool int8 = form == WeightsForm::Int8;
  if constexpr (!std::is_same<Scalar, float>::value) {
    throw Error(where + ": " + (int8 ? "int8" : "BF16") + " weights need a float model (PVLSTM<float>, not double)");
  } else {
    const char* const names[] = {"speed_encoder", "pos_encoder", "speed_decoder",
                                 crossing ? "crossing_decoder" : "attrib_decoder"};
    typename PVLSTMLayers<Scalar, Hidden>::Cell* const cells[] = {&l.speedEncoder, &l.posEncoder, &l.speedDecoder,
                                                                  &l.classDecoder};
    for (int i = 0; i < 4; ++i) {
      if (cells[i]->empty()) continue;
      try {
        int8 ? cells[i]->quantizeWeightsToInt8() : cells[i]->convertWeightsToBf16();
      } catch (const Error& e) {
        throw Error(where + ": tensors '" + names[i] + ".weight_*': " + e.what());
      }
    }
  }
}

/// Throws the Error of a self-test that `r` failed, naming the file `p`, for a model of
/// weights form `form` (`crossing`: the probabilities are the crossing ones).
[[noreturn]] inline void selfTestFailure(const SelfTestResult& r, WeightsForm form, bool crossing, const std::string& p) {
  const char* reduced = form == WeightsForm::Int8 ? "int8" : form == WeightsForm::Bf16 ? "BF16" : nullptr;
  const std::string errors = shortNumber(r.boxError) + " (" + (reduced ? "sanity bound " : "tolerance ") +
                             shortNumber(r.boxTolerance) + "), " + (crossing ? "crossing" : "attributes") + " by " +
                             shortNumber(r.attributeError) + " (" + (reduced ? "bound " : "tolerance ") +
                             shortNumber(r.attributeTolerance) + ")";
  if (!reduced) throw Error(p + ": self-test FAILED: this build's boxes differ from PyTorch's by " + errors);
  throw Error(p + ": self-test FAILED with " + reduced + " weights: the boxes differ from PyTorch's by " + errors +
              ": this build's reduced-precision kernel is broken, or the file's weights do not survive " +
              (form == WeightsForm::Int8 ? "8 bits" : "BF16") + " (docs/bf16-accuracy.md)");
}

}  // namespace detail
}  // namespace bboxpred

BBOXPRED_WARNINGS_POP
