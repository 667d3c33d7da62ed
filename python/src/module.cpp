// bboxpred._core: the Python binding (pybind11) over the library's headers. No metric,
// IoU, baseline or model code of its own: it checks and converts NumPy arrays, maps
// them into the library's D x (N * T) column-major batches (a C-ordered [N, T, D]
// array is that matrix, so contiguous input of the computing dtype is not copied),
// calls the library with the GIL released, and converts bboxpred::Error into
// bboxpred.Error (a ValueError) with the library's message.
#include <bboxpred/baselines.hpp>
#include <bboxpred/iou.hpp>
#include <bboxpred/metrics.hpp>
#include <bboxpred/metrics_state.hpp>
#include <bboxpred/multimodal_metrics.hpp>
#include <bboxpred/oriented_iou.hpp>
#include <bboxpred/pvlstm.hpp>
#include <bboxpred/python_literal.hpp>
#include <bboxpred/tracker.hpp>

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#ifndef BBOXPRED_VERSION
#define BBOXPRED_VERSION "unknown"
#endif

namespace py = pybind11;
using bboxpred::Error;

namespace {

/// A bound object as a method's self or argument, checked by its caster below:
/// X.__new__(X) makes an instance whose C++ object was never constructed, and pybind11
/// would hand a method its uninitialised memory (a crash, or garbage values).
template <typename T>
struct Live {
  T* p = nullptr;
  T* operator->() const { return p; }
  T& operator*() const { return *p; }
};

/// The C++ object of h, an instance of T: TypeError when it was never constructed.
template <typename T>
T& held(py::handle h) {
  const auto vh = reinterpret_cast<py::detail::instance*>(h.ptr())->get_value_and_holder(py::detail::get_type_info(typeid(T)));
  if (!vh.holder_constructed()) {
    const std::string name = py::str(py::type::handle_of(h).attr("__qualname__"));
    throw py::type_error(name + ": this object was never initialised (made by " + name +
                         ".__new__ without its constructor)");
  }
  return *vh.value_ptr<T>();
}

/// A method of T, bound with a checked self.
template <typename T, typename R, typename... A>
auto live(R (T::*f)(A...)) {
  return [f](Live<T> self, A... a) -> R { return (self.p->*f)(std::forward<A>(a)...); };
}
template <typename T, typename R, typename... A>
auto live(R (T::*f)(A...) const) {
  return [f](Live<T> self, A... a) -> R { return (self.p->*f)(std::forward<A>(a)...); };
}

}  // namespace

namespace pybind11::detail {
template <typename T>
struct type_caster<Live<T>> {
  PYBIND11_TYPE_CASTER(Live<T>, const_name<T>());
  bool load(handle src, bool) {
    if (!isinstance<T>(src)) return false;  // another type: pybind11's own TypeError
    value.p = &held<T>(src);
    return true;
  }
};
}  // namespace pybind11::detail

namespace {

template <typename S>
using Batch = bboxpred::TrackBatch<S>;
template <typename S>
using ConstMap = Eigen::Map<const Batch<S>>;
template <typename S>
using MutMap = Eigen::Map<Batch<S>>;
template <typename S>
using CArray = py::array_t<S, py::array::c_style | py::array::forcecast>;

std::string shapeString(const py::array& a) {
  std::string s = "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i) s += (i ? ", " : "") + std::to_string(a.shape(i));
  return s + (a.ndim() == 1 ? ",)" : ")");
}

/// obj as a NumPy array of real numbers: float16 / float32 / float64 or integer. TypeError
/// for anything else (bool, complex, object, strings, ragged lists), for long double
/// (converting it to float64 would round, or overflow to inf, silently) and for masked
/// arrays (their masked entries would be read as data).
py::array numeric(const py::object& obj, const std::string& what) {
  static const py::handle masked = py::object(py::module_::import("numpy").attr("ma").attr("MaskedArray")).release();
  if (py::isinstance(obj, masked))
    throw py::type_error(what + ": a masked array; fill or drop the masked entries first (numpy.ma.filled, "
                                "numpy.ma.compress_rows)");
  py::array a = py::array::ensure(obj);
  if (!a) throw py::type_error(what + ": not convertible to a numeric NumPy array");
  const char kind = a.dtype().kind();
  const std::string dtype = py::str(static_cast<py::object>(a.dtype())).cast<std::string>();
  if (kind != 'f' && kind != 'i' && kind != 'u')
    throw py::type_error(what + ": dtype " + dtype + " is not a real number type (float32, float64 or an integer type)");
  if (kind == 'f' && a.dtype().itemsize() > 8)
    throw py::type_error(what + ": dtype " + dtype + " is wider than float64; convert it explicitly (.astype(numpy.float64))");
  return a;
}

PyObject* errorType = nullptr;  // bboxpred.Error, owned by the module

/// A library message in this module's names: the C++ functions the binding calls become
/// the Python functions that call them, and the C++ Limits fields (which Python cannot
/// set) are not named.
std::string pythonMessage(std::string m) {
  static const std::pair<const char*, const char*> names[] = {
      {"PVLSTM::predict", "PVLSTM.predict"},
      {"PVLSTM::makeWorkspace", "PVLSTM.make_workspace"},
      {"MetricsAccumulator::add", "MetricsAccumulator.add"},
      {"MetricsAccumulator::merge", "MetricsAccumulator.merge"},
      {"MetricsAccumulator::finalize", "MetricsAccumulator.result"},
      {"ConstantVelocity::predict", "constant_velocity"},
      {"ZeroVelocity::predict", "zero_velocity"},
      {"ConstantVelocity:", "constant_velocity:"},
  };
  for (const auto& [cpp, python] : names)
    for (std::size_t at = m.find(cpp); at != std::string::npos; at = m.find(cpp, at + std::strlen(python)))
      m.replace(at, std::strlen(cpp), python);
  for (std::size_t at = m.find(" (Limits::"); at != std::string::npos; at = m.find(" (Limits::", at)) {
    const std::size_t end = m.find(')', at);
    m.erase(at, end == std::string::npos ? std::string::npos : end + 1 - at);
  }
  return m;
}

bool isFloat32(const py::array& a) { return a.dtype().kind() == 'f' && a.dtype().itemsize() == 4; }

/// a as a C-contiguous array of S: itself when it already is one, else a copy (a
/// MemoryError on the copy becomes bboxpred.Error).
template <typename S>
CArray<S> contiguous(const py::array& a, const std::string& what) {
  try {
    return CArray<S>(a);
  } catch (py::error_already_set& e) {
    if (e.matches(PyExc_MemoryError))
      throw Error(what + ": out of memory converting an array of shape " + shapeString(a));
    throw;
  }
}

/// A new C-ordered array of S with `shape`; MemoryError and sizes beyond the address
/// space become bboxpred.Error.
template <typename S>
py::array_t<S> allocate(std::vector<py::ssize_t> shape, const std::string& what) {
  py::ssize_t total = 1;
  for (py::ssize_t d : shape) {
    if (d != 0 && total > PTRDIFF_MAX / static_cast<py::ssize_t>(sizeof(S)) / d)
      throw Error(what + ": the output is too large for this machine's address space");
    total *= d;
  }
  try {
    return py::array_t<S>(shape);
  } catch (py::error_already_set& e) {
    if (e.matches(PyExc_MemoryError)) throw Error(what + ": out of memory for the output");
    throw;
  }
}

/// Checks a box array [N, T, D]: D = `dim`, or, when dim is 0, 6 (3D) or 4 (2D).
void checkTracks(const py::array& a, const std::string& what, py::ssize_t dim = 0) {
  const std::string want = dim ? std::to_string(dim) : "6 or 4";
  if (a.ndim() != 3 || (dim ? a.shape(2) != dim : a.shape(2) != 6 && a.shape(2) != 4))
    throw Error(what + ": expected an array [N, T, " + want + "], got shape " + shapeString(a));
}

/// Checks a box array for the metrics: [N, T, 6] (3D) or [N, T, 4] (2D).
void checkMetricTracks(const py::array& a, const std::string& what) {
  if (a.ndim() != 3 || (a.shape(2) != 6 && a.shape(2) != 4))
    throw Error(what + ": expected an array [N, T, 6] (3D boxes x, y, z, w, h, d) or [N, T, 4] (2D boxes x, y, w, "
                       "h), got shape " + shapeString(a));
}

/// obj as a NumPy array of 0 / 1 values for crossing targets and labels: numeric() or
/// bool (converted to float64; the library checks the values).
py::array binary(const py::object& obj, const std::string& what) {
  py::array a = py::array::ensure(obj);
  if (a && a.dtype().kind() == 'b') return py::array_t<double, py::array::forcecast>(a);
  return numeric(obj, what);
}

template <typename S>
ConstMap<S> mapBatch(const CArray<S>& a) {
  const py::ssize_t rows = a.shape(2), cols = a.shape(0) * a.shape(1);
  return ConstMap<S>(a.data(), rows, cols);
}

template <typename S>
py::array_t<double> vectorOut(const Eigen::Matrix<S, Eigen::Dynamic, 1>& v) {
  py::array_t<double> out(v.size());
  for (Eigen::Index i = 0; i < v.size(); ++i) out.mutable_at(i) = static_cast<double>(v(i));
  return out;
}

py::array_t<std::int64_t> confusionOut(const bboxpred::Metrics::ConfusionMatrix& c) {
  py::array_t<std::int64_t> out({3, 3});
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) out.mutable_at(i, j) = static_cast<std::int64_t>(c(i, j));
  return out;
}

py::dict attributeDict(const bboxpred::Metrics& m) {
  py::dict d;
  d["accuracy"] = m.finalAccuracy;
  d["accuracy_all_steps"] = m.accuracy;
  d["confusion"] = confusionOut(m.finalConfusion);
  d["confusion_all_steps"] = confusionOut(m.confusion);
  return d;
}

py::array_t<std::int64_t> confusion2Out(const bboxpred::Metrics::CrossingConfusion& c) {
  py::array_t<std::int64_t> out({2, 2});
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 2; ++j) out.mutable_at(i, j) = static_cast<std::int64_t>(c(i, j));
  return out;
}

/// The ranking and threshold figures of `b` under `prefix` ("intention_" in metrics()).
void putBinary(py::dict& d, const bboxpred::BinaryMetrics& b, const std::string& prefix) {
  const auto optional = [](const std::optional<double>& v) { return v ? py::object(py::float_(*v)) : py::object(py::none()); };
  d[(prefix + "auc").c_str()] = optional(b.auc);
  d[(prefix + "average_precision").c_str()] = optional(b.averagePrecision);
  d[(prefix + "f1").c_str()] = b.f1;
  d[(prefix + "precision").c_str()] = b.precision;
  d[(prefix + "recall").c_str()] = b.recall;
  d[(prefix + "balanced_accuracy").c_str()] = b.balancedAccuracy;
}

py::dict metricsDict(const bboxpred::Metrics& m, bool perStep) {
  py::dict d;
  d["ade"] = m.ade;
  d["fde"] = m.fde;
  d["aiou"] = m.aiou;
  d["fiou"] = m.fiou;
  d["count"] = m.count;
  d["horizon"] = m.horizon;
  d["box_dim"] = m.boxDim;
  d["dropped"] = m.dropped;
  d["batch_mean"] = m.aggregation == bboxpred::Aggregation::BatchMean ? py::object(py::int_(m.batchSize))
                                                                       : py::object(py::none());
  const int axes = m.sizeAxes();
  py::tuple size(axes);
  for (int a = 0; a < axes; ++a) size[static_cast<std::size_t>(a)] = m.sizeError(a);
  d["size_error"] = size;
  d["degenerate"] = m.degenerate;
  d["degenerate_predicted"] = m.degeneratePredicted;
  d["degenerate_truth"] = m.degenerateTruth;
  if (m.hasAttributes()) {
    for (auto kv : attributeDict(m)) d[kv.first] = kv.second;
    d["attribute_count"] = m.attributeCount;
  }
  if (m.hasCrossing()) {
    d["state_accuracy"] = m.stateAccuracy;
    d["state_recall"] = m.stateRecall;
    d["state_precision"] = m.statePrecision;
    d["intention_accuracy"] = m.intentionAccuracy;
    d["state_confusion"] = confusion2Out(m.stateConfusion);
    d["intention_confusion"] = confusion2Out(m.intentionConfusion);
    d["crossing_count"] = m.crossingCount;
  }
  if (m.intentionScores) putBinary(d, *m.intentionScores, "intention_");
  if (perStep) {
    py::dict ps;
    ps["displacement"] = vectorOut<double>(m.perStepDisplacement);
    ps["iou"] = vectorOut<double>(m.perStepIou);
    py::array_t<double> sizes({static_cast<py::ssize_t>(m.horizon), py::ssize_t(axes)});
    for (Eigen::Index t = 0; t < m.horizon; ++t)
      for (int a = 0; a < axes; ++a) sizes.mutable_at(t, a) = m.perStepSizeError(a, t);
    ps["size_error"] = sizes;
    if (m.hasAttributes()) ps["accuracy"] = vectorOut<double>(m.perStepAccuracy);
    if (m.hasCrossing()) ps["state_accuracy"] = vectorOut<double>(m.perStepStateAccuracy);
    d["per_step"] = ps;
  }
  return d;
}

bboxpred::MetricsOptions metricsOptions(const std::optional<py::ssize_t>& batchMean, double crossingThreshold = 0.5) {
  if (!(crossingThreshold > 0 && crossingThreshold < 1))
    throw Error("crossing_threshold = " + std::to_string(crossingThreshold) + ": must be in (0, 1)");
  if (batchMean && *batchMean < 1) throw Error("batch_mean = " + std::to_string(*batchMean) + ": must be >= 1");
  bboxpred::MetricsOptions o =
      batchMean ? bboxpred::MetricsOptions::reference(static_cast<Eigen::Index>(*batchMean)) : bboxpred::MetricsOptions{};
  o.crossingThreshold = crossingThreshold;
  return o;
}

// ---- multimodal metrics ---------------------------------------------------------------

py::dict multimodalResult(const bboxpred::MultimodalMetrics& m, bool perStep) {
  py::dict d;
  d["min_ade"] = m.minAde;
  d["min_fde"] = m.minFde;
  d["ade_of_min_fde"] = m.adeOfMinFde;
  d["miss_rate"] = m.missRate;
  d["miss_rate_fde"] = m.missRateFde;
  d["brier_min_fde"] = m.brierMinFde ? py::object(py::float_(*m.brierMinFde)) : py::object(py::none());
  d["count"] = m.count;
  if (perStep) {
    py::dict ps;
    ps["min_ade"] = vectorOut<double>(m.perStepMinAde);
    ps["min_fde"] = vectorOut<double>(m.perStepMinFde);
    d["per_step"] = ps;
  }
  return d;
}

/// A streaming bboxpred.multimodal_metrics: batches pred [n, K, T, D], true [n, T, D],
/// probabilities [n, K]; mergeable and picklable like MetricsAccumulator.
class Multimodal {
 public:
  Multimodal(py::ssize_t modes, py::ssize_t horizon, std::optional<py::ssize_t> k, double missThreshold) {
    bboxpred::MultimodalOptions o;
    if (k) o.k = static_cast<Eigen::Index>(*k);
    o.missThreshold = missThreshold;
    acc_.emplace(static_cast<Eigen::Index>(modes), static_cast<Eigen::Index>(horizon), o);
  }
  explicit Multimodal(bboxpred::MultimodalAccumulator<double> acc) : acc_(std::move(acc)) {}

  void add(const py::object& pred, const py::object& truth, const py::object& probabilities) {
    const py::array p = numeric(pred, "pred"), t = numeric(truth, "true");
    if (p.ndim() != 4 || t.ndim() != 3 || p.shape(0) != t.shape(0) || p.shape(2) != t.shape(1) ||
        p.shape(3) != t.shape(2) || (t.shape(2) != 6 && t.shape(2) != 4))
      throw Error("multimodal_metrics: pred must be [N, K, T, D] and true [N, T, D] (D = 6 or 4), got " +
                  shapeString(p) + " and " + shapeString(t));
    const py::ssize_t n = p.shape(0), modes = p.shape(1), T = p.shape(2), D = p.shape(3);
    const CArray<double> pd = contiguous<double>(p, "pred"), td = contiguous<double>(t, "true");
    const Eigen::Map<const bboxpred::TrackBatch<double>> pm(pd.data(), D, n * modes * T), tm(td.data(), D, n * T);
    std::optional<CArray<double>> qd;
    if (!probabilities.is_none()) {
      const py::array q = numeric(probabilities, "probabilities");
      if (q.ndim() != 2 || q.shape(0) != n || q.shape(1) != modes)
        throw Error("multimodal_metrics: probabilities must be [N, K] = [" + std::to_string(n) + ", " +
                    std::to_string(modes) + "], got " + shapeString(q));
      qd.emplace(contiguous<double>(q, "probabilities"));
    }
    py::gil_scoped_release release;
    std::lock_guard<std::mutex> lock(mutex_);
    if (!qd) return acc_->add(pm, tm);
    const Eigen::Ref<const bboxpred::TrackBatch<double>> qm =
        Eigen::Map<const bboxpred::TrackBatch<double>>(qd->data(), modes, n);
    acc_->add(pm, tm, &qm);
  }
  void merge(Multimodal& other) {
    if (&other == this) throw Error("MultimodalAccumulator.merge: cannot merge an accumulator into itself");
    py::gil_scoped_release release;
    std::scoped_lock lock(mutex_, other.mutex_);
    acc_->merge(*other.acc_);
  }
  py::dict result(bool perStep) {
    bboxpred::MultimodalMetrics m;
    {
      py::gil_scoped_release release;
      std::lock_guard<std::mutex> lock(mutex_);
      m = acc_->finalize();
    }
    return multimodalResult(m, perStep);
  }
  py::ssize_t count() {
    std::lock_guard<std::mutex> lock(mutex_);
    return py::ssize_t(acc_->count());
  }
  py::bytes state() {
    std::lock_guard<std::mutex> lock(mutex_);
    return py::bytes(bboxpred::saveAccumulator(*acc_));
  }
  static std::unique_ptr<Multimodal> fromState(const py::bytes& state) {
    const std::string b = state.cast<std::string>();
    return std::make_unique<Multimodal>(
        bboxpred::loadMultimodalAccumulator<double>(b, "MultimodalAccumulator: pickled state"));
  }

 private:
  std::optional<bboxpred::MultimodalAccumulator<double>> acc_;
  std::mutex mutex_;
};

/// bboxpred.multimodal_metrics: pred [N, K, T, D], true [N, T, D], probabilities [N, K].
py::dict multimodalDict(const py::object& pred, const py::object& truth, const py::object& probabilities,
                        std::optional<py::ssize_t> k, double missThreshold, bool perStep) {
  const py::array p = numeric(pred, "pred");
  if (p.ndim() != 4) throw Error("multimodal_metrics: pred must be [N, K, T, D] (D = 6 or 4), got " + shapeString(p));
  Multimodal acc(p.shape(1), p.shape(2), k, missThreshold);
  acc.add(p, truth, probabilities);
  return acc.result(perStep);
}

/// bboxpred.binary_metrics: scikit-learn's binary metrics of scores against 0 / 1 labels.
py::dict binaryMetricsDict(const py::object& scores, const py::object& labels, double threshold) {
  const py::array s = numeric(scores, "scores"), l = numeric(labels, "labels");
  if (s.ndim() != 1 || l.ndim() != 1 || s.shape(0) != l.shape(0))
    throw Error("binary_metrics: scores and labels must be 1-D of one length, got " + shapeString(s) + " and " +
                shapeString(l));
  const CArray<double> sd = contiguous<double>(s, "scores"), ld = contiguous<double>(l, "labels");
  const auto m = bboxpred::binaryMetrics(Eigen::Map<const Eigen::VectorXd>(sd.data(), s.shape(0)),
                                         Eigen::Map<const Eigen::VectorXd>(ld.data(), l.shape(0)), threshold);
  py::dict d;
  putBinary(d, m, "");
  d["accuracy"] = m.accuracy;
  d["count"] = m.count;
  d["positives"] = m.positives;
  return d;
}

/// The crossing keyword arguments of metrics() and MetricsAccumulator.add().
struct CrossingArgs {
  py::object crossing = py::none(), truth = py::none(), label = py::none();
};

/// The checked arrays of one metrics batch.
struct MetricsInput {
  py::array pred, truth, predAttr, truthAttr;  // numeric, shapes checked
  py::array crossing, crossingTruth, label;    // crossing [N, T, 2]; [N, T] (or one-hot [N, T, 2]); [N]
  bool attributes = false, hasCrossing = false, oneHotTruth = false;
  py::ssize_t n = 0, t = 0;
};

void checkCrossing(MetricsInput& in, const CrossingArgs& c) {
  const int given = !c.crossing.is_none() + !c.truth.is_none() + !c.label.is_none();
  if (given == 0) return;
  if (given != 3) throw Error("crossing, crossing_true and label go together: give all three or none");
  if (in.attributes)
    throw Error("attributes (the 3D task's) and crossing data (the 2D task's) cannot be given together");
  if (in.pred.shape(2) != 4)
    throw Error("crossing, crossing_true and label are the 2D task's, but the boxes are 3D [N, T, 6]");
  in.hasCrossing = true;
  in.crossing = numeric(c.crossing, "crossing");
  in.crossingTruth = binary(c.truth, "crossing_true");
  in.label = binary(c.label, "label");
  const std::string nt = std::to_string(in.n) + ", " + std::to_string(in.t);
  if (in.crossing.ndim() != 3 || in.crossing.shape(0) != in.n || in.crossing.shape(1) != in.t || in.crossing.shape(2) != 2)
    throw Error("crossing: expected [N, T, 2] = (" + nt + ", 2) probabilities of (not crossing, crossing), got shape " +
                shapeString(in.crossing));
  const py::array& s = in.crossingTruth;
  in.oneHotTruth = s.ndim() == 3;
  if (!((s.ndim() == 2 || (s.ndim() == 3 && s.shape(2) == 2)) && s.shape(0) == in.n && s.shape(1) == in.t))
    throw Error("crossing_true: expected [N, T] = (" + nt + ") states 0 / 1 (or one-hot [N, T, 2]), got shape " +
                shapeString(s));
  if (in.label.ndim() != 1 || in.label.shape(0) != in.n)
    throw Error("label: expected [N] = (" + std::to_string(in.n) + ",) intention labels 0 / 1, got shape " +
                shapeString(in.label));
}

MetricsInput metricsInput(const py::object& pred, const py::object& truth, const py::object& predAttr,
                          const py::object& truthAttr, const CrossingArgs& crossing = {}) {
  MetricsInput in;
  in.pred = numeric(pred, "pred");
  in.truth = numeric(truth, "true");
  checkMetricTracks(in.pred, "pred");
  checkMetricTracks(in.truth, "true");
  if (in.pred.shape(2) != in.truth.shape(2))
    throw Error("pred has boxes of " + std::to_string(in.pred.shape(2)) + " values but true of " +
                std::to_string(in.truth.shape(2)) + ": both 6 (3D) or both 4 (2D)");
  if (in.pred.shape(0) != in.truth.shape(0) || in.pred.shape(1) != in.truth.shape(1))
    throw Error("pred and true differ in shape: " + shapeString(in.pred) + " vs " + shapeString(in.truth));
  in.n = in.pred.shape(0);
  in.t = in.pred.shape(1);
  if (predAttr.is_none() != truthAttr.is_none())
    throw Error("pred_attributes and true_attributes go together: give both or neither");
  if (!predAttr.is_none()) {
    if (in.pred.shape(2) != 6)
      throw Error("pred_attributes and true_attributes are the 3D attribute task's, but the boxes are 2D [N, T, 4]");
    in.attributes = true;
    in.predAttr = numeric(predAttr, "pred_attributes");
    in.truthAttr = numeric(truthAttr, "true_attributes");
    for (const auto* a : {&in.predAttr, &in.truthAttr})
      if (a->ndim() != 3 || a->shape(0) != in.n || a->shape(1) != in.t || a->shape(2) != 3)
        throw Error("attributes: expected [N, T, 3] = (" + std::to_string(in.n) + ", " + std::to_string(in.t) +
                    ", 3) probabilities or one-hot targets, got shape " + shapeString(*a));
  }
  checkCrossing(in, crossing);
  return in;
}

/// Probabilities p [N, T, K] in [0, 1], the rule (and words) of the command line's
/// evaluate: logits or scores given for probabilities would still yield figures,
/// silently wrong. Non-finite values are left to the library, which names them.
template <typename S>
void checkProbabilities(const CArray<S>& p, const char* arg, const char* what) {
  const py::ssize_t t = p.shape(1), k = p.shape(2);
  const S* v = p.data();
  for (py::ssize_t i = 0; i < p.size(); ++i)
    if (std::isfinite(v[i]) && (v[i] < 0 || v[i] > 1)) {
      std::string text;
      bboxpred::appendPythonFloat(text, v[i]);
      throw Error(std::string(arg) + ": " + bboxpred::detail::trackStep(i / k / t, i / k % t) + ": " + what +
                  " probability " + text + " (entry " + std::to_string(i % k) + ") outside [0, 1]");
    }
}

/// A checked batch converted to S (C-contiguous; mapped, not copied, when it already is).
/// Crossing targets and labels stay in double: a value such as 1 + 1e-12 must be refused,
/// not rounded to 1.
template <typename S>
struct Converted {
  CArray<S> pred, truth, predAttr, truthAttr, crossing;
  CArray<double> crossingTruth, label;
  bool attributes = false, hasCrossing = false;
};

template <typename S>
Converted<S> convert(const MetricsInput& in) {
  Converted<S> c;
  c.pred = contiguous<S>(in.pred, "pred");
  c.truth = contiguous<S>(in.truth, "true");
  c.attributes = in.attributes;
  c.hasCrossing = in.hasCrossing;
  if (in.attributes) {
    c.predAttr = contiguous<S>(in.predAttr, "pred_attributes");
    c.truthAttr = contiguous<S>(in.truthAttr, "true_attributes");
    checkProbabilities(c.predAttr, "pred_attributes", "predicted attribute");
    checkProbabilities(c.truthAttr, "true_attributes", "target attribute");
  }
  if (in.hasCrossing) {
    c.crossing = contiguous<S>(in.crossing, "crossing");
    checkProbabilities(c.crossing, "crossing", "predicted crossing");
    c.label = contiguous<double>(in.label, "label");
    if (!in.oneHotTruth) {
      c.crossingTruth = contiguous<double>(in.crossingTruth, "crossing_true");
    } else {  // one-hot (not crossing, crossing) pairs, as the public loader's targets
      const CArray<double> pairs = contiguous<double>(in.crossingTruth, "crossing_true");
      c.crossingTruth = allocate<double>({in.n, in.t}, "crossing_true");
      const double* p = pairs.data();
      double* out = c.crossingTruth.mutable_data();
      for (py::ssize_t i = 0; i < in.n * in.t; ++i) {
        const double a = p[2 * i], b = p[2 * i + 1];
        if (!((a == 1.0 && b == 0.0) || (a == 0.0 && b == 1.0)))
          throw Error("crossing_true: the one-hot pair (" + bboxpred::detail::numberText(a) + ", " +
                      bboxpred::detail::numberText(b) + ") at track " + std::to_string(i / in.t) + ", step " +
                      std::to_string(i % in.t) + " (0-based) is neither (1, 0) nor (0, 1)");
        out[i] = b;
      }
    }
  }
  return c;
}

/// Adds a converted batch to `acc`; touches no Python object (runs without the GIL).
template <typename S>
void addConverted(bboxpred::MetricsAccumulator<S>& acc, const Converted<S>& c, Eigen::Index firstSample) {
  if (c.attributes) {
    acc.add(mapBatch(c.pred), mapBatch(c.truth), mapBatch(c.predAttr), mapBatch(c.truthAttr), firstSample);
  } else if (c.hasCrossing) {
    const auto n = static_cast<Eigen::Index>(c.label.shape(0));
    const Eigen::Map<const Eigen::Matrix<double, 1, Eigen::Dynamic>> states(c.crossingTruth.data(), c.crossingTruth.size());
    const Eigen::Map<const Eigen::Matrix<double, 1, Eigen::Dynamic>> labels(c.label.data(), n);
    acc.add(mapBatch(c.pred), mapBatch(c.truth), mapBatch(c.crossing), states, labels, firstSample);
  } else {
    acc.add(mapBatch(c.pred), mapBatch(c.truth), firstSample);
  }
}

bool allFloat32(const MetricsInput& in) {
  return isFloat32(in.pred) && isFloat32(in.truth) &&
         (!in.attributes || (isFloat32(in.predAttr) && isFloat32(in.truthAttr))) &&
         (!in.hasCrossing || isFloat32(in.crossing));
}

template <typename S>
bboxpred::Metrics evaluateAs(const MetricsInput& in, const bboxpred::MetricsOptions& options) {
  const Converted<S> c = convert<S>(in);
  py::gil_scoped_release release;
  bboxpred::MetricsAccumulator<S> acc(static_cast<Eigen::Index>(in.t), options);
  addConverted(acc, c, -1);
  return acc.finalize();
}

py::dict metrics(const py::object& pred, const py::object& truth, std::optional<py::ssize_t> batchMean,
                 bool perStep, const py::object& predAttr, const py::object& truthAttr, const py::object& crossing,
                 const py::object& crossingTruth, const py::object& label, double crossingThreshold) {
  const MetricsInput in = metricsInput(pred, truth, predAttr, truthAttr, {crossing, crossingTruth, label});
  const auto options = metricsOptions(batchMean, crossingThreshold);
  return metricsDict(allFloat32(in) ? evaluateAs<float>(in, options) : evaluateAs<double>(in, options), perStep);
}

// ---- the streaming accumulator ------------------------------------------------------

class Accumulator {
 public:
  Accumulator(std::optional<py::ssize_t> horizon, std::optional<py::ssize_t> batchMean, const py::object& dtype,
              std::optional<int> boxDim, double crossingThreshold)
      : options_(metricsOptions(batchMean, crossingThreshold)) {
    if (boxDim) {
      if (*boxDim != 4 && *boxDim != 6)
        throw Error("MetricsAccumulator: box_dim = " + std::to_string(*boxDim) + ": 6 (3D boxes) or 4 (2D boxes)");
      options_.boxDim = *boxDim;
    }
    const py::dtype dt = py::dtype::from_args(dtype);
    if (dt.kind() != 'f' || (dt.itemsize() != 4 && dt.itemsize() != 8))
      throw py::type_error("MetricsAccumulator: dtype must be float32 or float64, got " +
                           py::str(static_cast<const py::object&>(dt)).cast<std::string>());
    f32_ = dt.itemsize() == 4;
    if (horizon) make(*horizon);
  }

  // The mutex is taken with the GIL released, so that a thread holding it may wait
  // for the GIL without a deadlock.
  void add(const py::object& pred, const py::object& truth, const py::object& predAttr,
           const py::object& truthAttr, std::optional<py::ssize_t> firstSample, const py::object& crossing,
           const py::object& crossingTruth, const py::object& label) {
    const MetricsInput in = metricsInput(pred, truth, predAttr, truthAttr, {crossing, crossingTruth, label});
    if (firstSample && *firstSample < 0) throw Error("first_sample must be >= 0");
    const Eigen::Index first = firstSample ? static_cast<Eigen::Index>(*firstSample) : -1;
    if (f32_) addLocked(f_, convert<float>(in), in.t, first);
    else addLocked(d_, convert<double>(in), in.t, first);
  }

  void merge(Accumulator& other) {
    if (&other == this) throw Error("MetricsAccumulator.merge: cannot merge an accumulator into itself");
    py::gil_scoped_release release;
    std::scoped_lock lock(mutex_, other.mutex_);
    if (other.f32_ != f32_) throw Error("MetricsAccumulator.merge: dtypes differ (float32 vs float64)");
    if (!other.made()) return;
    if (!made()) make(other.horizon());
    if (f32_) f_->merge(*other.f_);
    else d_->merge(*other.d_);
  }

  py::dict result(bool perStep) {
    bboxpred::Metrics m;
    {
      py::gil_scoped_release release;
      std::lock_guard<std::mutex> lock(mutex_);
      if (!made()) throw Error("MetricsAccumulator.result: nothing was added");
      m = f32_ ? f_->finalize() : d_->finalize();
    }
    return metricsDict(m, perStep);
  }

  py::object horizonOrNone() {
    Eigen::Index h = 0;
    {
      py::gil_scoped_release release;
      std::lock_guard<std::mutex> lock(mutex_);
      h = made() ? horizon() : 0;
    }
    return h ? py::object(py::int_(h)) : py::object(py::none());
  }
  py::ssize_t samples() {
    py::gil_scoped_release release;
    std::lock_guard<std::mutex> lock(mutex_);
    return !made() ? 0 : f32_ ? f_->samples() : d_->samples();
  }
  std::string dtype() const { return f32_ ? "float32" : "float64"; }
  /// The pickled state: (1, dtype, batch_mean, box_dim, crossing_threshold, the
  /// library's state bytes or None before the first add).
  py::tuple getState() {
    std::string bytes;
    bool have = false;
    {
      py::gil_scoped_release release;
      std::lock_guard<std::mutex> lock(mutex_);
      have = made();
      if (have) bytes = f32_ ? bboxpred::saveAccumulator(*f_) : bboxpred::saveAccumulator(*d_);
    }
    const bool batched = options_.aggregation == bboxpred::Aggregation::BatchMean;
    return py::make_tuple(1, dtype(), batched ? py::object(py::int_(options_.batchSize)) : py::object(py::none()),
                          options_.boxDim ? py::object(py::int_(options_.boxDim)) : py::object(py::none()),
                          options_.crossingThreshold, have ? py::object(py::bytes(bytes)) : py::object(py::none()));
  }
  static std::unique_ptr<Accumulator> fromState(const py::tuple& t) {
    const char* what = "MetricsAccumulator: pickled state";
    if (t.size() != 6 || !py::isinstance<py::int_>(t[0]) || t[0].cast<py::ssize_t>() != 1)
      throw Error(std::string(what) + ": not a state of this bboxpred (a tuple of 6 beginning with 1)");
    if (!t[5].is_none() && !py::isinstance<py::bytes>(t[5])) throw Error(std::string(what) + ": the state is not bytes");
    std::unique_ptr<Accumulator> a;
    try {
      a = std::make_unique<Accumulator>(std::nullopt, t[2].cast<std::optional<py::ssize_t>>(), t[1],
                                        t[3].cast<std::optional<int>>(), t[4].cast<double>());
    } catch (const py::cast_error&) {
      throw Error(std::string(what) + ": batch_mean, box_dim or crossing_threshold of the wrong type");
    }
    if (t[5].is_none()) return a;
    const std::string bytes = t[5].cast<std::string>();
    py::gil_scoped_release release;
    if (a->f32_) a->f_.emplace(bboxpred::loadAccumulator<float>(bytes, what));
    else a->d_.emplace(bboxpred::loadAccumulator<double>(bytes, what));
    a->options_ = a->f32_ ? a->f_->options() : a->d_->options();  // the bytes' own
    return a;
  }
  py::object boxDim() {
    int d = 0;
    {
      py::gil_scoped_release release;
      std::lock_guard<std::mutex> lock(mutex_);
      d = !made() ? options_.boxDim : f32_ ? f_->boxDim() : d_->boxDim();
    }
    return d ? py::object(py::int_(d)) : py::object(py::none());
  }

 private:
  template <typename S>
  void addLocked(std::optional<bboxpred::MetricsAccumulator<S>>& acc, const Converted<S>& c, py::ssize_t steps,
                 Eigen::Index first) {
    py::gil_scoped_release release;
    std::lock_guard<std::mutex> lock(mutex_);
    if (!acc) acc.emplace(static_cast<Eigen::Index>(steps), options_);
    if (steps != acc->horizon())
      throw Error("MetricsAccumulator.add: " + std::to_string(steps) + " steps, the accumulator's horizon is " +
                  std::to_string(acc->horizon()));
    addConverted(*acc, c, first);
  }

  bool made() const { return f_ || d_; }
  Eigen::Index horizon() const { return f32_ ? f_->horizon() : d_->horizon(); }
  void make(py::ssize_t horizon) {
    if (f32_) f_.emplace(static_cast<Eigen::Index>(horizon), options_);
    else d_.emplace(static_cast<Eigen::Index>(horizon), options_);
  }

  bboxpred::MetricsOptions options_;
  bool f32_ = false;
  std::optional<bboxpred::MetricsAccumulator<float>> f_;
  std::optional<bboxpred::MetricsAccumulator<double>> d_;
  std::mutex mutex_;
};

// ---- action accuracy ----------------------------------------------------------------

py::dict actionAccuracy(const py::object& probs, const py::object& labels) {
  const py::array p = numeric(probs, "probs");
  const py::array l = numeric(labels, "labels");
  if (p.ndim() != 3 || p.shape(2) != 3)
    throw Error("probs: expected [N, T, 3] probabilities, got shape " + shapeString(p));
  const py::ssize_t n = p.shape(0), t = p.shape(1);
  CArray<double> target;
  if (l.ndim() == 2) {  // class indices
    if (l.shape(0) != n || l.shape(1) != t)
      throw Error("labels: expected [N, T] class indices or [N, T, 3] one-hot targets matching probs " +
                  shapeString(p) + ", got shape " + shapeString(l));
    if (l.dtype().kind() == 'f') throw py::type_error("labels: class indices [N, T] must be integers");
    const CArray<std::int64_t> idx = contiguous<std::int64_t>(l, "labels");
    target = allocate<double>({n, t, 3}, "action_accuracy");
    double* out = target.mutable_data();
    for (py::ssize_t i = 0; i < n * t; ++i) {
      const std::int64_t c = idx.data()[i];
      if (c < 0 || c > 2)
        throw Error("labels: class " + std::to_string(c) + " at track " + std::to_string(i / std::max<py::ssize_t>(t, 1)) +
                    ", step " + std::to_string(i % std::max<py::ssize_t>(t, 1)) +
                    " (0-based) is not 0 (standing), 1 (moving) or 2 (sitting_lying_down)");
      for (int k = 0; k < 3; ++k) out[3 * i + k] = k == c ? 1.0 : 0.0;
    }
  } else {
    if (l.ndim() != 3 || l.shape(0) != n || l.shape(1) != t || l.shape(2) != 3)
      throw Error("labels: expected [N, T] class indices or [N, T, 3] one-hot targets matching probs " +
                  shapeString(p) + ", got shape " + shapeString(l));
    target = contiguous<double>(l, "labels");
  }
  const CArray<double> pp = contiguous<double>(p, "probs");
  checkProbabilities(pp, "probs", "predicted attribute");
  if (l.ndim() == 3) checkProbabilities(target, "labels", "target attribute");
  bboxpred::Metrics m;
  {
    py::gil_scoped_release release;
    // The library accumulates attributes beside boxes: a constant unit box stands in
    // for them (an expression, nothing allocated), its metrics are discarded.
    bboxpred::MetricsAccumulator<double> acc(static_cast<Eigen::Index>(t));
    const auto unit = Batch<double>::Constant(6, static_cast<Eigen::Index>(n * t), 1.0);
    acc.add(unit, unit, mapBatch(pp), mapBatch(target));
    m = acc.finalize();
  }
  py::dict d = attributeDict(m);
  d["count"] = m.attributeCount;
  d["per_step"] = vectorOut<double>(m.perStepAccuracy);
  return d;
}

// ---- pairwise IoUs --------------------------------------------------------------------

/// f over the broadcast pairs of boxes a [..., D] and b [..., D]; a float when both
/// are single boxes, else an array of the broadcast leading shape.
template <int D, typename S, typename F>
py::object pairwiseAs(const py::array& a0, const py::array& b0, const std::string& name, F f) {
  const py::module_ np = py::module_::import("numpy");
  py::array a = py::array_t<S, py::array::forcecast>(a0), b = py::array_t<S, py::array::forcecast>(b0);
  py::tuple lead;
  try {
    lead = np.attr("broadcast_shapes")(py::tuple(a.attr("shape"))[py::slice(0, a.ndim() - 1, 1)],
                                       py::tuple(b.attr("shape"))[py::slice(0, b.ndim() - 1, 1)]);
  } catch (py::error_already_set& e) {
    if (!e.matches(PyExc_ValueError)) throw;
    throw Error(name + ": shapes " + shapeString(a0) + " and " + shapeString(b0) + " do not broadcast");
  }
  std::vector<py::ssize_t> shape;
  for (auto d : lead) shape.push_back(d.cast<py::ssize_t>());
  std::vector<py::ssize_t> full = shape;
  full.push_back(D);
  const py::array av = np.attr("broadcast_to")(a, py::cast(full)), bv = np.attr("broadcast_to")(b, py::cast(full));
  py::array_t<S> out = allocate<S>(shape, name);
  const auto nd = static_cast<std::size_t>(av.ndim());
  const char* pa = static_cast<const char*>(av.data());
  const char* pb = static_cast<const char*>(bv.data());
  std::vector<py::ssize_t> sa(av.strides(), av.strides() + nd), sb(bv.strides(), bv.strides() + nd);
  S* o = out.mutable_data();
  const py::ssize_t total = out.size();
  {
    py::gil_scoped_release release;
    std::vector<py::ssize_t> idx(nd - 1, 0);
    py::ssize_t oa = 0, ob = 0;
    Eigen::Matrix<S, D, 1> va, vb;
    for (py::ssize_t i = 0; i < total; ++i) {
      for (int k = 0; k < D; ++k) {
        std::memcpy(&va(k), pa + oa + k * sa[nd - 1], sizeof(S));  // any alignment
        std::memcpy(&vb(k), pb + ob + k * sb[nd - 1], sizeof(S));
      }
      if (!va.allFinite() || !vb.allFinite()) {
        std::string at;
        for (std::size_t j = 0; j + 1 < nd; ++j) at += (j ? ", " : "") + std::to_string(idx[j]);
        throw Error(name + ": non-finite value in the boxes at index (" + at + ")");
      }
      o[i] = f(va, vb);
      for (std::size_t j = nd - 1; j-- > 0;) {  // odometer over the leading dimensions
        oa += sa[j];
        ob += sb[j];
        if (++idx[j] < shape[j]) break;
        oa -= sa[j] * shape[j];
        ob -= sb[j] * shape[j];
        idx[j] = 0;
      }
    }
  }
  if (shape.empty()) return py::float_(static_cast<double>(o[0]));
  return std::move(out);
}

template <int D, typename F32, typename F64>
py::object pairwise(const py::object& a, const py::object& b, const std::string& name, F32 f32, F64 f64) {
  const py::array aa = numeric(a, "a"), bb = numeric(b, "b");
  for (const auto* x : {&aa, &bb})
    if (x->ndim() < 1 || x->shape(x->ndim() - 1) != D)
      throw Error(name + ": boxes must be arrays [..., " + std::to_string(D) + "], got shape " + shapeString(*x));
  if (isFloat32(aa) && isFloat32(bb)) return pairwiseAs<D, float>(aa, bb, name, f32);
  return pairwiseAs<D, double>(aa, bb, name, f64);
}

// ---- baselines ----------------------------------------------------------------------

/// A float model's input given in another dtype: a finite value beyond float32's
/// range would become inf in the conversion (and numpy's overflow warning), then read
/// as a non-finite box; it is named as what it is.
void checkFitsFloat(const py::array& obs, const std::string& what) {
  const CArray<double> c = contiguous<double>(obs, what);
  const double* d = c.data();
  const py::ssize_t t = obs.shape(1), dim = obs.shape(2);
  for (py::ssize_t i = 0; i < c.size(); ++i)
    if (std::isfinite(d[i]) && std::abs(d[i]) > double(std::numeric_limits<float>::max()))
      throw Error(what + ": value " + bboxpred::detail::numberText(d[i]) + " for pedestrian " +
                  std::to_string(i / dim / t) + ", step " + std::to_string(i / dim % t) +
                  " (0-based) is out of range of float32, the model's precision");
}

template <typename S>
CArray<S> observedAs(const py::array& obs) {
  CArray<S> c = contiguous<S>(obs, "obs");
  const S* d = c.data();
  const py::ssize_t t = obs.shape(1), dim = obs.shape(2);
  for (py::ssize_t i = 0; i < c.size(); ++i)
    if (!std::isfinite(d[i]))
      throw Error("obs: non-finite value for pedestrian " + std::to_string(i / dim / t) + ", step " +
                  std::to_string(i / dim % t) + " (0-based)");
  return c;
}

py::array checkedObserved(const py::object& obs) {
  const py::array a = numeric(obs, "obs");
  checkTracks(a, "obs");
  return a;
}

template <typename S, typename Predictor>
py::array runBaseline(const py::array& obs, py::ssize_t horizon, const Predictor& p, const char* who) {
  bboxpred::detail::checkLimit(std::string(who) + ": horizon", horizon, bboxpred::Limits().maxSteps, "maxSteps");
  const CArray<S> in = observedAs<S>(obs);
  const py::ssize_t n = obs.shape(0), t = obs.shape(1), dim = obs.shape(2);
  py::array_t<S> out = allocate<S>({n, horizon, dim}, who);
  {
    py::gil_scoped_release release;
    MutMap<S> o(out.mutable_data(), static_cast<Eigen::Index>(dim), static_cast<Eigen::Index>(n * horizon));
    p.predict(mapBatch(in), static_cast<Eigen::Index>(t), static_cast<Eigen::Index>(horizon), o);
  }
  return std::move(out);
}

py::array zeroVelocity(const py::object& obs, py::ssize_t horizon, bool clamp) {
  const py::array a = checkedObserved(obs);
  if (isFloat32(a)) {
    bboxpred::ZeroVelocity<float>::Options o;
    o.clampXY = clamp;
    return runBaseline<float>(a, horizon, bboxpred::ZeroVelocity<float>(o), "zero_velocity");
  }
  bboxpred::ZeroVelocity<double>::Options o;
  o.clampXY = clamp;
  return runBaseline<double>(a, horizon, bboxpred::ZeroVelocity<double>(o), "zero_velocity");
}

template <typename S>
py::array constantVelocityAs(const py::array& a, py::ssize_t horizon, py::ssize_t window, bool extrapolateSize,
                             bool clamp) {
  typename bboxpred::ConstantVelocity<S>::Options o;
  o.window = static_cast<Eigen::Index>(window);
  o.extrapolateSize = extrapolateSize;
  o.clampXY = clamp;
  return runBaseline<S>(a, horizon, bboxpred::ConstantVelocity<S>(o), "constant_velocity");
}

py::array constantVelocity(const py::object& obs, py::ssize_t horizon, py::ssize_t window, bool extrapolateSize,
                           bool clamp) {
  const py::array a = checkedObserved(obs);
  return isFloat32(a) ? constantVelocityAs<float>(a, horizon, window, extrapolateSize, clamp)
                      : constantVelocityAs<double>(a, horizon, window, extrapolateSize, clamp);
}

// ---- the model ----------------------------------------------------------------------

template <typename S>
struct Slot {
  typename bboxpred::PVLSTM<S>::Workspace ws;
  bboxpred::Prediction<S> out;
};

/// A workspace made by PVLSTM.make_workspace: one thread at a time may predict with it.
struct Workspace {
  // The model it was made by, kept alive by it: a freed model's address cannot be
  // reused by another while a workspace of it remains.
  std::shared_ptr<const void> owner;
  std::unique_ptr<Slot<float>> f;
  std::unique_ptr<Slot<double>> d;
  std::mutex busy;
  py::ssize_t capacity = 0;
  int threads = 1;
};

/// A path's bytes, as the CLI gets them from argv: os.fsencode of a str (whose
/// surrogate escapes name the bytes of a name that is not UTF-8, as os.listdir returns
/// it), bytes, or an os.PathLike of either.
std::string pathBytes(const py::object& path) {
  std::string s = py::module_::import("os").attr("fsencode")(path).cast<std::string>();
  if (s.find('\0') != std::string::npos) throw py::value_error("path: embedded null byte");
  return s;
}

/// A path's bytes back as the str os.fsdecode makes of them (what os.listdir returns).
py::str pathText(const std::string& bytes) { return py::module_::import("os").attr("fsdecode")(py::bytes(bytes)); }

py::array_t<double> tracksOut(const Batch<double>& m, py::ssize_t perTrack) {
  const py::ssize_t rows = m.rows(), n = perTrack ? m.cols() / perTrack : 0;
  py::array_t<double> out({n, perTrack, rows});
  std::memcpy(out.mutable_data(), m.data(), sizeof(double) * static_cast<std::size_t>(m.size()));
  return out;
}

class Model {
 public:
  static Model load(const py::object& path, std::optional<std::string> task, std::optional<py::ssize_t> horizon,
                    std::optional<std::string> decoder, bool bf16, int threads, const py::object& dtype,
                    std::optional<bool> clamp, std::optional<std::string> inputFrame, std::optional<std::string> kernel,
                    bool verifySelfTest, std::optional<double> hardtanhLimit,
                    std::optional<std::pair<double, double>> imageSize, bool int8) {
    const std::string p = pathBytes(path);
    const py::dtype dt = py::dtype::from_args(dtype);
    if (dt.kind() != 'f' || (dt.itemsize() != 4 && dt.itemsize() != 8))
      throw py::type_error("PVLSTM.load: dtype must be float32 or float64, got " + py::str(static_cast<const py::object&>(dt)).cast<std::string>());
    if (threads != 1 && threads != 2) throw Error("PVLSTM.load: threads = " + std::to_string(threads) + ": 1 or 2");
    if ((int8 || bf16) && dt.itemsize() == 8)
      throw Error(std::string("PVLSTM.load: ") + (int8 ? "int8" : "bf16") + "=True needs dtype float32 (" +
                  (int8 ? "int8" : "BF16") + " weights are for float models), got float64");
    bboxpred::LoadOptions o;
    if (task) o.task = bboxpred::parseTask(*task, "task");
    if (horizon) o.horizon = static_cast<Eigen::Index>(*horizon);
    if (decoder) o.decoder = bboxpred::parseDecoder(*decoder, "decoder");
    if (inputFrame) o.inputFrame = bboxpred::parseInputFrame(*inputFrame, "input_frame");
    if (kernel) o.kernel = bboxpred::kernelFromName(*kernel, "kernel");
    o.clamp = clamp;
    o.hardtanhLimit = hardtanhLimit;
    if (imageSize) o.imageSize = bboxpred::ImageSize{imageSize->first, imageSize->second};
    o.bf16Weights = bf16;
    o.int8Weights = int8;
    o.verifySelfTest = verifySelfTest;
    Model m;
    m.threads_ = threads;
    m.path_ = p;
    py::gil_scoped_release release;
    if (dt.itemsize() == 4) m.f_ = std::make_shared<const bboxpred::PVLSTM<float>>(bboxpred::PVLSTM<float>::load(p, o));
    else m.d_ = std::make_shared<const bboxpred::PVLSTM<double>>(bboxpred::PVLSTM<double>::load(p, o));
    return m;
  }

  const bboxpred::ModelConfig& cfg() const { return f_ ? f_->config() : d_->config(); }

  py::dict config() const {
    const auto& c = cfg();
    py::dict d;
    d["task"] = bboxpred::taskName(c.task);
    d["attribute"] = c.attribute();
    d["crossing"] = c.crossing();
    d["box_dim"] = c.boxDim();
    if (c.crossing()) {
      d["hardtanh_limit"] = c.hardtanhLimit;
      d["image_size"] = py::make_tuple(c.imageSize.width, c.imageSize.height);
    }
    d["hidden_size"] = c.hiddenSize;
    d["observe"] = c.observe;
    d["horizon"] = c.horizon;
    d["decoder"] = bboxpred::decoderName(c.decoder);
    d["clamp"] = c.clamp;
    d["input_frame"] = bboxpred::inputFrameName(c.inputFrame);
    d["fps"] = c.fps > 0 ? py::object(py::float_(c.fps)) : py::none();
    const auto& u = f_ ? f_->uncertainty() : d_->uncertainty();
    d["uncertainty"] = u ? py::object(py::dict(py::arg("distribution") = u->distribution, py::arg("steps") = u->steps()))
                         : py::object(py::none());
    d["position_encoder"] = c.positionEncoder;
    d["bf16_weights"] = c.bf16Weights;
    d["int8_weights"] = c.int8Weights;
    d["int8_products"] = c.int8Weights && f_->kernel().int8Products;
    d["kernel"] = kernelName();
    d["dtype"] = f_ ? "float32" : "float64";
    d["threads"] = threads_;
    d["path"] = pathText(path_);
    return d;
  }

  std::string kernelName() const { return f_ ? f_->kernel().name : d_->kernel().name; }
  const std::shared_ptr<const bboxpred::PVLSTM<float>>& floatModel() const { return f_; }
  const std::shared_ptr<const bboxpred::PVLSTM<double>>& doubleModel() const { return d_; }

  py::object selfTest() const {
    const auto& st = f_ ? f_->selfTest() : d_->selfTest();
    if (!st) return py::none();
    py::dict d;
    d["observe"] = st->observe;
    d["horizon"] = st->horizon;
    d["count"] = st->count;
    d["observed"] = tracksOut(st->observed, st->observe);
    d["predicted"] = tracksOut(st->predicted, st->horizon);
    d["attributes"] = st->attributes.size() ? py::object(tracksOut(st->attributes, st->horizon)) : py::none();
    d["crossing"] = st->crossing.size() ? py::object(tracksOut(st->crossing, st->horizon)) : py::none();
    d["f32_error"] = st->f32Error;
    d["f32_attr_error"] = st->f32AttrError;
    d["f32_crossing_error"] = st->f32CrossingError;
    return std::move(d);
  }

  py::dict checkSelfTest() const {
    bboxpred::SelfTestResult r;
    {
      py::gil_scoped_release release;
      r = f_ ? f_->checkSelfTest() : d_->checkSelfTest();
    }
    py::dict d;
    d["box_error"] = r.boxError;
    d["attribute_error"] = r.attributeError;
    d["box_tolerance"] = r.boxTolerance;
    d["attribute_tolerance"] = r.attributeTolerance;
    d["passed"] = r.passed();
    return d;
  }

  std::shared_ptr<Workspace> makeWorkspace(py::ssize_t capacity, std::optional<int> threads) const {
    auto w = std::make_shared<Workspace>();
    w->owner = owner();
    w->capacity = capacity;
    w->threads = threads.value_or(threads_);
    if (w->threads != 1 && w->threads != 2) throw Error("make_workspace: threads = " + std::to_string(w->threads) + ": 1 or 2");
    py::gil_scoped_release release;
    if (f_) w->f = std::make_unique<Slot<float>>(Slot<float>{f_->makeWorkspace(capacity, w->threads), {}});
    else w->d = std::make_unique<Slot<double>>(Slot<double>{d_->makeWorkspace(capacity, w->threads), {}});
    return w;
  }

  py::tuple predict(const py::object& obs, std::optional<py::ssize_t> horizon, const py::object& workspace, bool withStd) {
    std::shared_ptr<Workspace> ws;
    if (!workspace.is_none()) {
      if (!py::isinstance<Workspace>(workspace)) throw py::type_error("PVLSTM.predict: workspace must be a bboxpred.Workspace");
      held<Workspace>(workspace);
      ws = workspace.cast<std::shared_ptr<Workspace>>();
    }
    return f_ ? predictAs<float>(*f_, obs, horizon, ws, withStd) : predictAs<double>(*d_, obs, horizon, ws, withStd);
  }

  py::str repr() const {
    const auto& c = cfg();
    const std::string rest = std::string(bboxpred::taskName(c.task)) + ", H " + std::to_string(c.hiddenSize) +
                             ", horizon " + std::to_string(c.horizon) + ", " + (f_ ? "float32" : "float64") +
                             ", kernel " + kernelName();
    return py::str("<bboxpred.PVLSTM {}: {}>").format(pathText(path_), rest);
  }

 private:
  std::shared_ptr<const void> owner() const {
    return f_ ? std::shared_ptr<const void>(f_) : std::shared_ptr<const void>(d_);
  }

  template <typename S>
  static Slot<S>& slotOf(Workspace& w) {
    if constexpr (std::is_same<S, float>::value) return *w.f;
    else return *w.d;
  }

  template <typename S>
  py::tuple predictAs(const bboxpred::PVLSTM<S>& model, const py::object& obs, std::optional<py::ssize_t> horizon,
                      const std::shared_ptr<Workspace>& given, bool withStd) {
    const py::array a = numeric(obs, "obs");
    const py::ssize_t dim = model.config().boxDim();
    checkTracks(a, "obs (" + std::string(bboxpred::taskName(model.config().task)) + ")", dim);
    const py::ssize_t n = a.shape(0), t = a.shape(1);
    const py::ssize_t h = horizon ? *horizon : model.config().horizon;
    bboxpred::detail::checkLimit("PVLSTM.predict: horizon", h, model.limits().maxSteps, "maxSteps");
    if (withStd && !model.uncertainty())
      throw Error("PVLSTM.predict: with_std=True, but the model's file has no 'uncertainty' metadata "
                  "(tools/calibrate_uncertainty.py adds it)");
    if (withStd && h > model.uncertainty()->steps())
      throw Error("PVLSTM.predict: with_std=True for " + std::to_string(h) + " steps, but the file's uncertainty is "
                  "fitted for " + std::to_string(model.uncertainty()->steps()));
    bboxpred::detail::checkLimit("PVLSTM.predict: observed length", t, model.limits().maxSteps, "maxSteps");
    // As the command line: another length than the training's runs, with a warning.
    const auto trained = model.config().observe;
    if (trained && t != trained && n > 0) {
      const std::string w = "PVLSTM.predict: " + std::to_string(t) + " observed boxes, but the model was trained on " +
                            std::to_string(trained) + " (metadata 'observe'): it runs, but its accuracy there is unmeasured";
      if (PyErr_WarnEx(PyExc_UserWarning, w.c_str(), 1) != 0) throw py::error_already_set();
    }
    if (given && given->owner.get() != owner().get())
      throw Error("PVLSTM.predict: the workspace was made by another model");
    // Only a float wider than float32 can hold a finite value beyond it.
    if constexpr (std::is_same<S, float>::value)
      if (a.dtype().kind() == 'f' && a.dtype().itemsize() > 4) checkFitsFloat(a, "obs");
    const CArray<S> in = contiguous<S>(a, "obs");
    // The second output: the attribute task's 3 probabilities, or the 2D task's 2
    // crossing probabilities, per step.
    const bool attr = model.config().attribute(), cross = model.config().crossing();
    const py::ssize_t classes = attr ? 3 : 2;
    py::array_t<S> boxes = allocate<S>({n, h, dim}, "PVLSTM.predict");
    py::array_t<S> attrs = allocate<S>({attr || cross ? n : 0, h, classes}, "PVLSTM.predict");
    py::array_t<S> sd = allocate<S>({withStd ? n : 0, h, dim}, "PVLSTM.predict");
    // A workspace of the caller's (locked for the call), or one of the pool's.
    std::shared_ptr<Workspace> ws = given;
    std::unique_lock<std::mutex> lock;
    if (ws) {
      lock = std::unique_lock<std::mutex>(ws->busy, std::try_to_lock);
      if (!lock.owns_lock()) throw Error("PVLSTM.predict: the workspace is in use by another thread");
    } else {
      std::lock_guard<std::mutex> g(pool_->mutex);
      if (!pool_->free.empty()) {
        ws = std::move(pool_->free.back());
        pool_->free.pop_back();
      }
    }
    if (!ws) ws = makeWorkspace(64, std::nullopt);
    struct Return {  // the pool's workspace goes back even when predict throws
      Pool& pool;
      std::shared_ptr<Workspace>& w;
      bool pooled;
      ~Return() {
        if (!pooled) return;
        std::lock_guard<std::mutex> g(pool.mutex);
        pool.free.push_back(std::move(w));
      }
    } back{*pool_, ws, !given};
    Slot<S>& slot = slotOf<S>(*ws);
    {
      py::gil_scoped_release release;
      model.predict(mapBatch(in), static_cast<Eigen::Index>(t), static_cast<Eigen::Index>(h), slot.ws, slot.out);
      if (slot.out.boxes.size())
        std::memcpy(boxes.mutable_data(), slot.out.boxes.data(), sizeof(S) * static_cast<std::size_t>(slot.out.boxes.size()));
      const auto& probs = attr ? slot.out.attributes : slot.out.crossing;
      if ((attr || cross) && probs.size())
        std::memcpy(attrs.mutable_data(), probs.data(), sizeof(S) * static_cast<std::size_t>(probs.size()));
      if (withStd && slot.out.std.size())
        std::memcpy(sd.mutable_data(), slot.out.std.data(), sizeof(S) * static_cast<std::size_t>(slot.out.std.size()));
    }
    // Finite inputs near the scalar's range (or hostile weights) can overflow inside the
    // network: an error naming the pedestrian, as the command line's, never inf or NaN.
    const auto& probs = attr ? slot.out.attributes : slot.out.crossing;
    for (py::ssize_t j = 0; j < n; ++j)
      if (!slot.out.boxes.middleCols(j * h, h).allFinite() || ((attr || cross) && !probs.middleCols(j * h, h).allFinite()))
        throw Error("PVLSTM.predict: pedestrian " + std::to_string(j) +
                    ": the prediction overflows (non-finite); the input's values are too large for the model");
    const py::object second = attr || cross ? py::object(attrs) : py::none();
    return withStd ? py::make_tuple(boxes, second, sd) : py::make_tuple(boxes, second);
  }

  std::shared_ptr<const bboxpred::PVLSTM<float>> f_;
  std::shared_ptr<const bboxpred::PVLSTM<double>> d_;
  int threads_ = 1;
  std::string path_;  // its bytes
  struct Pool {  // the workspaces of calls without one, reused
    std::mutex mutex;
    std::vector<std::shared_ptr<Workspace>> free;
  };
  std::shared_ptr<Pool> pool_ = std::make_shared<Pool>();
};


// ---- the tracker ----------------------------------------------------------------------

/// bboxpred.Tracker: a bboxpred::Tracker over a loaded model, with any hashable Python
/// ids mapped to the tracker's integers while their tracks live.
class PyTracker {
 public:
  PyTracker(Live<Model> model, std::optional<double> maxGap, std::optional<double> evictAfter, std::optional<double> fps,
            py::ssize_t capacity, py::ssize_t history) {
    // Refused here by their Python names (the library names its C++ fields).
    const auto positive = [](const std::optional<double>& v, const char* name) {
      if (v && !(std::isfinite(*v) && *v > 0 && std::isfinite(1 / *v)))
        throw Error(std::string("Tracker: ") + name + " = " + bboxpred::detail::shortest(*v) + ": must be finite and > 0");
    };
    positive(maxGap, "max_gap");
    positive(evictAfter, "evict_after");
    positive(fps, "fps");
    if (capacity < 1) throw Error("Tracker: capacity = " + std::to_string(capacity) + ": must be >= 1");
    if (history < 1) throw Error("Tracker: history = " + std::to_string(history) + ": must be >= 1");
    bboxpred::TrackerOptions o;
    o.maxGap = maxGap;
    o.evictAfter = evictAfter;
    o.fps = fps;
    o.capacity = capacity;
    o.history = history;
    if (model->floatModel()) f_ = std::make_unique<bboxpred::Tracker<float>>(model->floatModel(), o);
    else d_ = std::make_unique<bboxpred::Tracker<double>>(model->doubleModel(), o);
  }

  py::tuple update(double t, const py::object& ids, const py::object& boxes, bool withStd) {
    std::unique_lock<std::mutex> lock(busy_, std::try_to_lock);
    if (!lock.owns_lock()) throw Error("Tracker.update: the tracker is in use by another thread");
    if (withStd && !(f_ ? f_->model().uncertainty().has_value() : d_->model().uncertainty().has_value()))
      throw Error("Tracker.update: with_std=True, but the model's file has no 'uncertainty' metadata "
                  "(tools/calibrate_uncertainty.py adds it)");
    py::tuple out = f_ ? updateAs<float>(*f_, t, ids, boxes) : updateAs<double>(*d_, t, ids, boxes);
    if (!withStd) return out;
    return f_ ? withStdOf(*f_, out) : withStdOf(*d_, out);
  }

  py::list evicted() const { return evicted_; }
  double fps() const { return f_ ? f_->fps() : d_->fps(); }
  double maxGap() const { return f_ ? f_->maxGap() : d_->maxGap(); }
  double evictAfter() const { return f_ ? f_->evictAfter() : d_->evictAfter(); }
  py::ssize_t liveTracks() {
    std::unique_lock<std::mutex> lock(busy_, std::try_to_lock);  // an update runs without the GIL
    if (!lock.owns_lock()) throw Error("Tracker.live_tracks: the tracker is in use by another thread");
    return f_ ? f_->liveTracks() : d_->liveTracks();
  }

 private:
  template <typename S>
  py::tuple updateAs(bboxpred::Tracker<S>& tracker, double t, const py::object& ids, const py::object& boxes) {
    if (py::isinstance<py::str>(ids) || py::isinstance<py::bytes>(ids) || !py::isinstance<py::sequence>(ids))
      throw py::type_error("Tracker.update: ids must be a sequence of ids (a list), not " +
                           py::str(py::type::of(ids).attr("__name__")).cast<std::string>());
    const py::list idList(ids);
    const py::ssize_t n = py::ssize_t(idList.size()), dim = tracker.model().config().boxDim();
    const py::array a = numeric(boxes, "boxes");
    if (a.ndim() != 2 || a.shape(0) != n || a.shape(1) != dim)
      throw Error("Tracker.update: boxes has shape " + shapeString(a) + ", expected [" + std::to_string(n) + ", " +
                  std::to_string(dim) + "] (one box per id)");
    const CArray<S> in = contiguous<S>(a, "boxes");
    std::vector<std::int64_t> numbers(static_cast<std::size_t>(n));
    py::list added;
    try {
      for (py::ssize_t i = 0; i < n; ++i) numbers[std::size_t(i)] = intern(idList[std::size_t(i)], added);
    } catch (py::error_already_set& e) {  // an unhashable id: nothing of this frame stays
      for (const auto& k : added) forget(numbers_[k].cast<std::int64_t>());
      if (e.matches(PyExc_TypeError)) throw py::type_error("Tracker.update: ids: " + std::string(py::str(e.value())));
      throw;
    }
    const bboxpred::TrackerFrame<S>* f = nullptr;
    try {
      py::gil_scoped_release release;
      f = &tracker.update(t, numbers, Eigen::Map<const bboxpred::TrackBatch<S>>(in.data(), dim, n));
    } catch (const bboxpred::TrackError& e) {
      const auto name = e.id() ? names_.find(*e.id()) : names_.end();
      const std::string who = name != names_.end() ? "id " + py::repr(name->second).cast<std::string>() + " at " : "";
      // An overflow kept the frame's observations: its ids stay known, its evictions happen.
      if (e.observed()) settleEvictions(tracker.frame(), numbers);
      else for (const auto& k : added) forget(numbers_[k].cast<std::int64_t>());
      throw Error("Tracker.update: " + who + "timestamp " + bboxpred::detail::shortest(t) + ": " + e.reason());
    }
    settleEvictions(*f, numbers);
    const auto& c = tracker.model().config();
    return output(*f, c.attribute() ? 3 : c.crossing() ? 2 : 0);
  }

  // update()'s tuple with the frame's std [m, H, D] after the probabilities.
  template <typename S>
  py::tuple withStdOf(const bboxpred::Tracker<S>& tracker, const py::tuple& out) {
    const auto& f = tracker.frame();
    const py::ssize_t n = f.size(), h = f.horizon(), dim = f.boxes().rows();
    if (n && f.std().cols() == 0)
      throw Error("Tracker.update: with_std=True, but the model's uncertainty is fitted for fewer steps than the "
                  "horizon " + std::to_string(h));
    py::array_t<S> sd = allocate<S>({n, h, dim}, "Tracker.update");
    if (n) std::memcpy(sd.mutable_data(), f.std().data(), sizeof(S) * std::size_t(n * h * dim));
    return py::make_tuple(out[0], out[1], out[2], sd, out[3]);
  }

  template <typename S>
  void settleEvictions(const bboxpred::TrackerFrame<S>& f, const std::vector<std::int64_t>& numbers) {
    evicted_ = py::list();
    for (const std::int64_t gone : f.evicted()) {
      evicted_.append(names_.at(gone));
      // An id evicted and seen again in this frame restarted under the same number.
      if (std::find(numbers.begin(), numbers.end(), gone) == numbers.end()) forget(gone);
    }
  }

  std::int64_t intern(const py::handle& id, py::list& added) {
    if (numbers_.contains(id)) return numbers_[id].cast<std::int64_t>();
    const std::int64_t k = next_++;
    numbers_[id] = k;
    names_.emplace(k, py::reinterpret_borrow<py::object>(id));
    added.append(id);
    return k;
  }

  void forget(std::int64_t k) {
    const auto it = names_.find(k);
    if (it == names_.end()) return;
    PyDict_DelItem(numbers_.ptr(), it->second.ptr());
    names_.erase(it);
  }

  template <typename S>
  py::tuple output(const bboxpred::TrackerFrame<S>& f, py::ssize_t classes) {
    const py::ssize_t n = f.size(), h = f.horizon(), dim = f.boxes().rows();
    py::list outIds;
    for (py::ssize_t i = 0; i < n; ++i) outIds.append(names_.at(f.id(i)));
    py::array_t<S> boxes = allocate<S>({n, h, dim}, "Tracker.update");
    if (n) std::memcpy(boxes.mutable_data(), f.boxes().data(), sizeof(S) * std::size_t(n * h * dim));
    py::object probs = py::none();
    if (classes) {
      const auto p = classes == 3 ? f.attributes() : f.crossing();
      py::array_t<S> a = allocate<S>({n, h, classes}, "Tracker.update");
      if (n) std::memcpy(a.mutable_data(), p.data(), sizeof(S) * std::size_t(p.size()));
      probs = a;
    }
    py::array_t<double> times({h});
    for (py::ssize_t k = 0; k < h; ++k) times.mutable_at(k) = f.futureTimestamp(k);
    return py::make_tuple(outIds, boxes, probs, times);
  }

  std::unique_ptr<bboxpred::Tracker<float>> f_;
  std::unique_ptr<bboxpred::Tracker<double>> d_;
  std::mutex busy_;
  py::dict numbers_;  // Python id -> the tracker's number
  std::unordered_map<std::int64_t, py::object> names_;
  std::int64_t next_ = 0;
  py::list evicted_;
};

}  // namespace

void initEvaluation(py::module_& m);  // evaluation.cpp

PYBIND11_MODULE(_core, m) {
  m.doc() = "bboxpred: the PV-LSTM pedestrian box predictor and the papers' metrics, 3D and 2D (C++ library binding).";
  m.attr("__version__") = BBOXPRED_VERSION;
  auto& error = py::register_exception<Error>(m, "Error", PyExc_ValueError);
  // Tried before register_exception's own translator: the same exception, with the C++
  // names in the library's messages replaced by this module's.
  errorType = error.ptr();
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const Error& e) {
      // A message may echo a path's bytes that are not UTF-8: shown escaped, where
      // PyErr_SetString would lose the message to a UnicodeDecodeError.
      const std::string m = pythonMessage(e.what());
      const py::object text = py::reinterpret_steal<py::object>(
          PyUnicode_DecodeUTF8(m.data(), static_cast<py::ssize_t>(m.size()), "backslashreplace"));
      if (text) PyErr_SetObject(errorType, text.ptr());
    }
  });
  error.attr("__module__") = "bboxpred";
  error.attr("__doc__") =
      "Every failure the library detects (bboxpred::Error), with its message: wrong shapes, non-finite values "
      "(naming the track and step), files, limits, memory refused. A ValueError.";

  m.def("multimodal_metrics", &multimodalDict, py::arg("pred"), py::arg("true"), py::arg("probabilities") = py::none(),
        py::arg("k") = py::none(), py::arg("miss_threshold") = 2.0, py::arg("per_step") = false,
        R"(K-mode metrics of pred [N, K, T, D] against true [N, T, D] (D = 6, metres: centre
x, y, z; or 4, pixels: centre x, y), probabilities [N, K] optional. With probabilities
the k most probable modes are scored (k=None: all K; k < K needs them). Returns min_ade
and min_fde (nuScenes, Trajnet++), ade_of_min_fde (Argoverse), miss_rate (nuScenes
MissRateTopK: every mode has a step farther than miss_threshold), miss_rate_fde
(Argoverse: the min FDE beyond it), brier_min_fde (Argoverse 2: min FDE + (1 - p of
that mode)^2, probabilities as given, None without them), count; per_step=True adds
per_step['min_ade'] and ['min_fde'], the displacement curves of the min-ADE and min-FDE
modes. A tie keeps the more probable (without probabilities: the lower) mode.
docs/metrics.md has each definition and its source.)");
  py::class_<Multimodal>(m, "MultimodalAccumulator",
                         "Streams K-mode batches for multimodal_metrics(); mergeable (one per worker) and picklable.")
      .def(py::init<py::ssize_t, py::ssize_t, std::optional<py::ssize_t>, double>(), py::arg("modes"), py::arg("horizon"),
           py::kw_only(), py::arg("k") = py::none(), py::arg("miss_threshold") = 2.0,
           "modes: K; horizon: T; k and miss_threshold as multimodal_metrics().")
      .def("add", live(&Multimodal::add), py::arg("pred"), py::arg("true"), py::arg("probabilities") = py::none(),
           "Adds pred [n, K, T, D] against true [n, T, D], with probabilities [n, K] (every batch or none).")
      .def("merge", [](Live<Multimodal> self, Live<Multimodal> other) { self->merge(*other); }, py::arg("other"),
           "Adds another accumulator's tracks (same K, T, k, miss_threshold and use of probabilities).")
      .def("result", live(&Multimodal::result), py::arg("per_step") = false, "The dict of multimodal_metrics().")
      .def_property_readonly("count", live(&Multimodal::count), "tracks added so far")
      .def(py::pickle([](Live<Multimodal> self) { return self->state(); }, &Multimodal::fromState))
      .def("__reduce_ex__", [](Live<Multimodal> self, py::handle) {
        return py::make_tuple(py::module_::import("bboxpred").attr("_restore_accumulator"),
                              py::make_tuple("MultimodalAccumulator", self->state()));
      });
  m.def("binary_metrics", &binaryMetricsDict, py::arg("scores"), py::arg("labels"), py::arg("threshold") = 0.5,
        R"(Binary metrics of scores [N] against labels [N] (0 or 1), scikit-learn's definitions:
auc (roc_auc_score; None with one class), average_precision (average_precision_score;
None without positives), and at score > threshold: f1, precision, recall
(zero_division=1), balanced_accuracy, accuracy; plus count and positives.
docs/metrics.md states each.)");
  m.def("metrics", &metrics, py::arg("pred"), py::arg("true"), py::arg("batch_mean") = py::none(),
        py::arg("per_step") = false, py::kw_only(), py::arg("pred_attributes") = py::none(),
        py::arg("true_attributes") = py::none(), py::arg("crossing") = py::none(),
        py::arg("crossing_true") = py::none(), py::arg("label") = py::none(), py::arg("crossing_threshold") = 0.5,
        R"(ADE, FDE, AIOU, FIOU of predicted against true boxes: [N, T, 6] (3D: x, y, z,
w, h, d; metres, camera frame; distances over x, y, z, 3D IoU) or [N, T, 4] (2D: x, y,
w, h, centre and size in pixels; distances over x, y, 2D IoU), the same for both.
batch_mean=B: the public code's mean of per-batch means over batches of B tracks with
the last partial batch dropped; None: pooled over all tracks.
pred_attributes / true_attributes [N, T, 3] (3D task) add the action accuracy (argmax
classes). crossing [N, T, 2] (not crossing, crossing) probabilities, crossing_true
[N, T] true states 0 / 1 (or one-hot [N, T, 2]) and label [N] intention labels 0 / 1
(2D task, all three) add test_2d's figures: state_accuracy, state_recall,
state_precision (positive = crossing; 1 when there is no positive target / no positive
prediction, sklearn's zero_division=1), intention_accuracy (argmax of the last step, 0
on a tie, against label), state_confusion and intention_confusion [2, 2] int64 (row =
target), crossing_count; with batch_mean they are pooled over the kept tracks.
crossing_threshold: a step is predicted crossing when P(crossing) exceeds it (0.5: the
argmax); the intention is also scored from the last step's P(crossing) as a binary
decision, pooled: intention_auc, intention_average_precision (None when undefined),
intention_f1, intention_precision, intention_recall, intention_balanced_accuracy
(binary_metrics()'s definitions).
Probabilities outside [0, 1] raise bboxpred.Error, as in the command line's evaluate.
float32 when every box and probability input is float32 (sums in double), else
float64. Returns a dict: ade, fde, aiou, fiou, count, horizon, box_dim, dropped,
batch_mean, size_error ((w, h, d) or (w, h)), degenerate counts, the accuracy or
crossing fields, per_step arrays [T] when asked.)");

  py::class_<Accumulator>(m, "MetricsAccumulator",
                          "Streams (pred, true) batches [n, T, 6] or [n, T, 4] (one box dimension per accumulator) "
                          "and finalizes to metrics()' dict; mergeable across accumulators (one per worker).")
      .def(py::init<std::optional<py::ssize_t>, std::optional<py::ssize_t>, const py::object&, std::optional<int>,
                    double>(),
           py::arg("horizon") = py::none(), py::arg("batch_mean") = py::none(), py::arg("dtype") = "float64",
           py::kw_only(), py::arg("box_dim") = py::none(), py::arg("crossing_threshold") = 0.5,
           "horizon: T (None: the first batch's); batch_mean: as metrics(); dtype: float32 or float64, the type "
           "boxes are computed in (inputs are converted); box_dim: 6 or 4 (None: the first batch's). A batch of "
           "the other box dimension raises bboxpred.Error.")
      .def("add", live(&Accumulator::add), py::arg("pred"), py::arg("true"), py::arg("pred_attributes") = py::none(),
           py::arg("true_attributes") = py::none(), py::arg("first_sample") = py::none(), py::kw_only(),
           py::arg("crossing") = py::none(), py::arg("crossing_true") = py::none(), py::arg("label") = py::none(),
           "Adds boxes [n, T, 6] or [n, T, 4], with attributes [n, T, 3] (3D) or crossing [n, T, 2], "
           "crossing_true [n, T] and label [n] (2D) as metrics(). first_sample: the index of the batch's first "
           "track in the whole set (None: after the previous add); batch_mean uses it to form the batches.")
      .def("merge", [](Live<Accumulator> self, Live<Accumulator> other) { self->merge(*other); }, py::arg("other"),
           "Adds another accumulator's tracks (same horizon, batch_mean, dtype and box dimension).")
      .def("result", live(&Accumulator::result), py::arg("per_step") = false, "The metrics of everything added, as metrics().")
      .def_property_readonly("horizon", live(&Accumulator::horizonOrNone), "T, or None before the first add")
      .def_property_readonly("box_dim", live(&Accumulator::boxDim), "6 or 4, or None before the first add of a track")
      .def_property_readonly("samples", live(&Accumulator::samples), "tracks added so far")
      .def_property_readonly("dtype", live(&Accumulator::dtype), "'float32' or 'float64'")
      .def(py::pickle([](Live<Accumulator> self) { return self->getState(); }, &Accumulator::fromState))
      // Every protocol through a module function: protocols 0 and 1 would otherwise take
      // copyreg's path, which cannot make a pybind11 object (it aborted the process).
      .def("__reduce_ex__", [](Live<Accumulator> self, py::handle) {
        return py::make_tuple(py::module_::import("bboxpred").attr("_restore_accumulator"),
                              py::make_tuple("MetricsAccumulator", self->getState()));
      });

  m.def("action_accuracy", &actionAccuracy, py::arg("probs"), py::arg("labels"),
        R"(Action accuracy of predicted probabilities [N, T, 3] (standing, moving,
sitting_lying_down) against labels: [N, T, 3] one-hot (or probabilities; argmax, first
on ties) or [N, T] integer classes. Returns accuracy (last step, the paper's number),
accuracy_all_steps, per_step [T], confusion and confusion_all_steps [3, 3] int64
(row = true class, column = predicted), count (tracks).)");

  m.def(
      "iou3d",
      [](const py::object& a, const py::object& b) {
        return pairwise<6>(
            a, b, "iou3d", [](const auto& x, const auto& y) { return bboxpred::iou3(x, y); },
            [](const auto& x, const auto& y) { return bboxpred::iou3(x, y); });
      },
      py::arg("a"), py::arg("b"),
      "Axis-aligned 3D IoU of boxes a [..., 6] and b [..., 6] (x, y, z, w, h, d), broadcast over the leading "
      "dimensions; a float for two single boxes. A size <= 0 gives 0.");
  m.def(
      "iou2d",
      [](const py::object& a, const py::object& b) {
        return pairwise<4>(
            a, b, "iou2d", [](const auto& x, const auto& y) { return bboxpred::iou2(x, y); },
            [](const auto& x, const auto& y) { return bboxpred::iou2(x, y); });
      },
      py::arg("a"), py::arg("b"),
      "Axis-aligned 2D IoU of image boxes a [..., 4] and b [..., 4] (x, y, w, h; pixels), broadcast; a float for "
      "two single boxes. A size <= 0 gives 0.");
  m.def(
      "oriented_iou3d",
      [](const py::object& a, const py::object& b, int verticalAxis) {
        if (verticalAxis < 0 || verticalAxis > 2)
          throw Error("oriented_iou3d: vertical_axis = " + std::to_string(verticalAxis) + ": 0, 1 or 2");
        const auto f = [verticalAxis](const auto& x, const auto& y) {
          using S = typename std::decay_t<decltype(x)>::Scalar;
          return bboxpred::orientedIou(bboxpred::OrientedBox3<S>::fromVector(x),
                                       bboxpred::OrientedBox3<S>::fromVector(y), verticalAxis);
        };
        return pairwise<7>(a, b, "oriented_iou3d", f, f);
      },
      py::arg("a"), py::arg("b"), py::arg("vertical_axis") = 1,
      "IoU of 3D boxes rotated about the vertical axis, a [..., 7] and b [..., 7] (x, y, z, w, h, d, yaw; m, "
      "radians), broadcast. vertical_axis: 1 = the camera frame's y (down), 0 = x, 2 = z.");

  m.def("zero_velocity", &zeroVelocity, py::arg("obs"), py::arg("horizon"), py::arg("clamp") = false,
        "Zero-Vel: every future box [N, horizon, D] is the last observed box of obs [N, T_obs, D], D = 6 (3D) or "
        "4 (2D). clamp: centres clamped as the model does (3D x, y to [-100, 100] m; 2D to the 1920 x 1080 image).");
  m.def("constant_velocity", &constantVelocity, py::arg("obs"), py::arg("horizon"), py::arg("window") = 1,
        py::arg("extrapolate_size") = false, py::arg("clamp") = false,
        "Constant velocity: centres move on with the mean of the last `window` velocities of obs [N, T_obs, D] "
        "(D = 6 or 4, T_obs > window); sizes kept unless extrapolate_size. Returns [N, horizon, D].");

  py::class_<Workspace, std::shared_ptr<Workspace>>(m, "Workspace",
                                                    "Scratch memory of one PVLSTM for `capacity` pedestrians at a "
                                                    "time (PVLSTM.make_workspace); one thread at a time.")
      .def_property_readonly("capacity", [](Live<Workspace> w) { return w->capacity; })
      .def_property_readonly("threads", [](Live<Workspace> w) { return w->threads; });

  py::class_<Model>(m, "PVLSTM", "A loaded PV-LSTM (immutable; threads may predict at once).")
      .def_static("load", &Model::load, py::arg("path"), py::arg("task") = py::none(), py::arg("horizon") = py::none(),
                  py::arg("decoder") = py::none(), py::arg("bf16") = false, py::arg("threads") = 1,
                  py::kw_only(), py::arg("dtype") = "float32", py::arg("clamp") = py::none(),
                  py::arg("input_frame") = py::none(), py::arg("kernel") = py::none(),
                  py::arg("verify_self_test") = true, py::arg("hardtanh_limit") = py::none(),
                  py::arg("image_size") = py::none(), py::arg("int8") = false,
                  R"(Loads a bboxpred weights file (safetensors) and checks its self-test.
path: str, bytes or os.PathLike (a name that is not UTF-8 as os.listdir gives it);
task: '3D_bounding_box', '3D_bounding_box-attribute' or '2D_bounding_box-intention' (a
4-wide file is the 2D task); horizon: default T_pred;
decoder: 'last_velocity' or 'feedback'; bf16: BF16 LSTM weights (float32 only);
int8: int8 recurrent LSTM weights and hidden states quantized per step (float32 only,
not with bf16; AVX512-VNNI products where the CPU has them);
threads: 1, or 2 for a helper thread per workspace; dtype: float32 or float64 (the
model's scalar type); clamp, input_frame ('absolute', 'last_observed'), kernel
('automatic', 'baseline', 'avx2', 'avx512', 'avx512bf16'), and for the 2D task
hardtanh_limit (px per frame) and image_size ((width, height), px) override the file.)")
      .def_property_readonly("config", live(&Model::config), "The configuration, as a dict.")
      .def_property_readonly("kernel", live(&Model::kernelName), "The LSTM kernel the model runs.")
      .def_property_readonly("self_test", live(&Model::selfTest),
                             "The file's self-test (observed [n, T_obs, D], predicted [n, T_pred, D], attributes, "
                             "crossing, f32 errors), or None.")
      .def("check_self_test", live(&Model::checkSelfTest), "Runs the self-test: box_error, attribute_error, tolerances, passed.")
      .def("make_workspace", live(&Model::makeWorkspace), py::arg("capacity") = 64, py::arg("threads") = py::none(),
           "A workspace for `capacity` pedestrians at a time (larger batches run in chunks); threads: 1 or 2 "
           "(None: the model's).")
      .def("predict", live(&Model::predict), py::arg("obs"), py::arg("horizon") = py::none(),
           py::arg("workspace") = py::none(), py::kw_only(), py::arg("with_std") = false,
           R"(Future boxes of observed tracks obs [N, T_obs, D] (T_obs >= 2; D = 6, metres, or 4,
pixels, config['box_dim']): returns (boxes [N, T_pred, D], probabilities), in the
model's dtype; probabilities are the attribute task's [N, T_pred, 3], the 2D task's
crossing [N, T_pred, 2] (not crossing, crossing), or None.
horizon: T_pred (None: config['horizon']). Releases the GIL; without a workspace it
takes one of the model's (one per concurrent caller, reused).
with_std: also return std [N, T_pred, D], the standard deviation of each coordinate
from the file's calibrated 'uncertainty' (config['uncertainty']); bboxpred.Error for a
file without it or a horizon beyond its fitted steps.)")
      .def("__repr__", live(&Model::repr));

  py::class_<PyTracker>(m, "Tracker",
                        "Predictions from a tracker's stream: each id's observations resampled to the model's time "
                        "base, every complete track of a frame in one model call (docs/streaming.md). One thread "
                        "at a time; any number of Trackers may share a model.")
      .def(py::init<Live<Model>, std::optional<double>, std::optional<double>, std::optional<double>, py::ssize_t,
                    py::ssize_t>(),
           py::arg("model"), py::arg("max_gap") = py::none(), py::arg("evict_after") = py::none(), py::kw_only(),
           py::arg("fps") = py::none(), py::arg("capacity") = 256, py::arg("history") = 256,
           R"(model: a bboxpred.PVLSTM; max_gap, evict_after: seconds (default 2 / fps and
(observe - 1) / fps + max_gap); fps: the time base, Hz (default: the model's 'fps');
capacity: live tracks at most; history: observations kept per track.)")
      .def("update", live(&PyTracker::update), py::arg("timestamp"), py::arg("ids"), py::arg("boxes"), py::kw_only(),
           py::arg("with_std") = false,
           R"(Adds one frame: ids (a list of hashable ids, e.g. str or int) observed at timestamp
(seconds) with boxes [n, D]. Returns (ids, boxes [m, H, D], probabilities [m, H, C] or
None, future timestamps [H]) for the m ids whose history is complete, in the frame's
order; with_std=True: (ids, boxes, probabilities, std [m, H, D], future timestamps),
std from the file's calibrated 'uncertainty' (PVLSTM.predict's). A refused frame raises bboxpred.Error and changes nothing, except a prediction
that overflows (boxes near float's range): that frame's observations are kept.)")
      .def_property_readonly("evicted", live(&PyTracker::evicted), "The ids evicted by the last update.")
      .def_property_readonly("fps", live(&PyTracker::fps))
      .def_property_readonly("max_gap", live(&PyTracker::maxGap))
      .def_property_readonly("evict_after", live(&PyTracker::evictAfter))
      .def_property_readonly("live_tracks", live(&PyTracker::liveTracks));

  initEvaluation(m);
}
