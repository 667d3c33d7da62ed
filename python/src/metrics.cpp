// bboxpred._core's metrics: metrics() and MetricsAccumulator (ADE, FDE, AIOU, FIOU, the
// attribute and crossing figures), multimodal_metrics() and MultimodalAccumulator,
// binary_metrics(), action_accuracy() and the pairwise IoUs. No metric or IoU code of
// its own: it checks and converts the arrays (conversions.hpp), calls the library with
// the GIL released, and returns its figures as dicts; the accumulators pickle as the
// library's state bytes.
#include "conversions.hpp"

#include <bboxpred/iou.hpp>
#include <bboxpred/metrics.hpp>
#include <bboxpred/metrics_state.hpp>
#include <bboxpred/multimodal_metrics.hpp>
#include <bboxpred/oriented_iou.hpp>
#include <bboxpred/python_literal.hpp>

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <type_traits>
#include <vector>

using bboxpred::Error;
using namespace bboxpred::python;

namespace {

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
  if (a && a.dtype().kind() == 'b') return converted<double, py::array::forcecast>(a, what);
  return numeric(obj, what);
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

/// checkFitsFloat of a box batch [N, T, D], naming the track, step and coordinate.
void checkBoxesFitFloat(const py::array& a, const char* arg) {
  const py::ssize_t t = a.shape(1), dim = a.shape(2);
  checkFitsFloat(a, arg, [&](py::ssize_t i) {
    return bboxpred::detail::trackStep(i / dim / t, i / dim % t) + ", coordinate " + std::to_string(i % dim);
  }, "the accumulator's precision");
}

template <typename S>
Converted<S> convert(const MetricsInput& in) {
  if constexpr (std::is_same<S, float>::value) {
    checkBoxesFitFloat(in.pred, "pred");
    checkBoxesFitFloat(in.truth, "true");
  }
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
  py::array a = converted<S, py::array::forcecast>(a0, name + ": a"), b = converted<S, py::array::forcecast>(b0, name + ": b");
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

// ---- the bindings ------------------------------------------------------------------

void bindMultimodal(py::module_& m) {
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
}

void bindMetrics(py::module_& m) {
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
}

void bindAccumulator(py::module_& m) {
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
}

void bindActionAndIous(py::module_& m) {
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
}

}  // namespace

void initMetrics(py::module_& m) {
  bindMultimodal(m);
  bindMetrics(m);
  bindAccumulator(m);
  bindActionAndIous(m);
}
