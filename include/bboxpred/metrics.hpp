// bboxpred — the paper's evaluation metrics over batches: ADE / FDE / AIOU / FIOU,
// per-step curves, size errors, attribute accuracy, and a streaming, mergeable
// accumulator with the public code's batch-mean aggregation. The single-pair distance
// and IoU are iou.hpp's.
//
// Boxes are the columns of 6 x (N * T) batches (prediction.hpp): (x, y, z, w, h, d),
// centre and size in metres in the camera frame. See docs/metrics.md.
#pragma once

#include <bboxpred/box.hpp>
#include <bboxpred/iou.hpp>
#include <bboxpred/detail/mode.hpp>
#include <bboxpred/detail/warnings.hpp>
#include <bboxpred/error.hpp>
#include <bboxpred/limits.hpp>
#include <bboxpred/prediction.hpp>

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <iterator>
#include <limits>
#include <map>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

BBOXPRED_WARNINGS_PUSH

namespace bboxpred {

namespace detail {

/// Neumaier's compensated sum in double: the result does not depend on the order of
/// the terms to ~1e-16 relative (for sums without heavy cancellation).
struct CompensatedSum {
  double sum = 0.0;
  double compensation = 0.0;

  void add(double x) {
    const double t = sum + x;
    if (std::abs(sum) >= std::abs(x))
      compensation += (sum - t) + x;
    else
      compensation += (x - t) + sum;
    sum = t;
  }
  void add(const CompensatedSum& o) {
    add(o.sum);
    add(o.compensation);
  }
  double value() const { return sum + compensation; }
};

}  // namespace detail

// ------------------------------------------------------------------------------------
// Aggregation.
// ------------------------------------------------------------------------------------

/// How per-sample values are averaged.
enum class Aggregation {
  /// Mean over every (track, step) pair, accumulated in compensated double sums.
  Pooled,
  /// The public code's test loop: tracks in input order are cut into batches of
  /// `batchSize`, the last partial batch is dropped (DataLoader drop_last=True), each
  /// metric is averaged per batch and the batch means are averaged. As all kept batches
  /// have the same size this equals the pooled mean over the first
  /// floor(N / batchSize) * batchSize tracks, which is how it is computed.
  BatchMean,
};

struct MetricsOptions {
  Aggregation aggregation = Aggregation::Pooled;
  /// Tracks per batch in BatchMean aggregation (the public code's default is 100).
  Eigen::Index batchSize = 100;

  /// The public repository's aggregation: batch means over batches of `batchSize`,
  /// last partial batch dropped.
  static MetricsOptions reference(Eigen::Index batchSize = 100) {
    MetricsOptions o;
    o.aggregation = Aggregation::BatchMean;
    o.batchSize = batchSize;
    return o;
  }
};

/// The metrics of a set of (prediction, ground truth) tracks of `horizon` steps.
/// Distances in metres, IoU dimensionless. Per-step vectors are indexed by the future
/// step 0 .. horizon - 1 (step 0 is the first predicted frame).
struct Metrics {
  using ConfusionMatrix = Eigen::Matrix<Eigen::Index, 3, 3>;

  Aggregation aggregation = Aggregation::Pooled;
  Eigen::Index batchSize = 0;  ///< BatchMean only
  Eigen::Index horizon = 0;    ///< T_pred
  Eigen::Index count = 0;      ///< tracks averaged over
  Eigen::Index dropped = 0;    ///< BatchMean: tracks of the dropped last partial batch

  double ade = 0;   ///< mean centre distance over tracks and steps, m
  double fde = 0;   ///< mean centre distance at the last step, m
  double aiou = 0;  ///< mean axis-aligned 3D IoU over tracks and steps
  double fiou = 0;  ///< mean axis-aligned 3D IoU at the last step
  /// Mean absolute error of (w, h, d) over tracks and steps, m.
  Eigen::Vector3d sizeError = Eigen::Vector3d::Zero();

  Eigen::VectorXd perStepDisplacement;  ///< mean centre distance at each step, m
  Eigen::VectorXd perStepIou;           ///< mean 3D IoU at each step
  Eigen::Matrix3Xd perStepSizeError;    ///< 3 x horizon mean |w|, |h|, |d| errors, m

  /// (track, step) pairs where either box has a size <= 0: their IoU counts as 0.
  Eigen::Index degenerate = 0;
  Eigen::Index degeneratePredicted = 0;  ///< predicted boxes with a size <= 0
  Eigen::Index degenerateTruth = 0;      ///< ground-truth boxes with a size <= 0

  // Attribute / action anticipation: argmax of the predicted probabilities against the
  // argmax of the target (one-hot) over (standing, moving, sitting_lying_down).
  Eigen::Index attributeCount = 0;  ///< tracks with attributes; the fields below are 0 if none
  double finalAccuracy = 0;         ///< accuracy at the last step (the paper's number)
  double accuracy = 0;              ///< accuracy over all steps
  Eigen::VectorXd perStepAccuracy;
  /// Counts, row = target class, column = predicted class, at the last step / all steps.
  ConfusionMatrix finalConfusion = ConfusionMatrix::Zero();
  ConfusionMatrix confusion = ConfusionMatrix::Zero();

  bool hasAttributes() const { return attributeCount > 0; }
};

namespace detail {

/// Sums of per-sample values for one group of tracks (all of them, or one batch).
struct MetricSums {
  std::int64_t samples = 0;
  std::int64_t attributeSamples = 0;
  std::int64_t degenerate = 0, degeneratePredicted = 0, degenerateTruth = 0;
  std::vector<CompensatedSum> displacement;    // [t]
  std::vector<CompensatedSum> iou;             // [t]
  std::vector<CompensatedSum> sizeError;       // [3 t + axis]
  std::vector<std::int64_t> confusion;         // [9 t + 3 target + predicted]

  explicit MetricSums(Eigen::Index horizon = 0) { resize(horizon); }
  void resize(Eigen::Index horizon) {
    const auto t = static_cast<std::size_t>(horizon);
    displacement.assign(t, {});
    iou.assign(t, {});
    sizeError.assign(3 * t, {});
    confusion.assign(9 * t, 0);
  }
  void add(const MetricSums& o) {
    samples += o.samples;
    attributeSamples += o.attributeSamples;
    degenerate += o.degenerate;
    degeneratePredicted += o.degeneratePredicted;
    degenerateTruth += o.degenerateTruth;
    for (std::size_t i = 0; i < displacement.size(); ++i) displacement[i].add(o.displacement[i]);
    for (std::size_t i = 0; i < iou.size(); ++i) iou[i].add(o.iou[i]);
    for (std::size_t i = 0; i < sizeError.size(); ++i) sizeError[i].add(o.sizeError[i]);
    for (std::size_t i = 0; i < confusion.size(); ++i) confusion[i] += o.confusion[i];
  }
};

inline std::string trackStep(Eigen::Index track, Eigen::Index step) {
  return "track " + std::to_string(track) + ", step " + std::to_string(step) + " (0-based)";
}

template <typename Derived>
void checkBatchShape(const Eigen::MatrixBase<Derived>& m, Eigen::Index rows, Eigen::Index horizon,
                     const char* what) {
  if (m.rows() != rows)
    throw Error(std::string(what) + ": expected " + std::to_string(rows) + " rows, got " +
                std::to_string(m.rows()));
  if (horizon < 1) throw Error(std::string(what) + ": horizon must be >= 1");
  if (m.cols() % horizon != 0)
    throw Error(std::string(what) + ": " + std::to_string(m.cols()) +
                " columns are not a multiple of the horizon " + std::to_string(horizon));
}

template <typename Derived>
Eigen::Index firstNonFinite(const Eigen::MatrixBase<Derived>& col) {
  for (Eigen::Index i = 0; i < col.size(); ++i)
    if (!std::isfinite(col(i))) return i;
  return -1;
}

/// True when the centre distance and the size errors of two finite boxes are finite
/// (false only for coordinates near the scalar type's range).
template <typename DP, typename DT>
bool finitePair(const Eigen::MatrixBase<DP>& p, const Eigen::MatrixBase<DT>& g) {
  using Scalar = typename DP::Scalar;
  // Below a quarter of sqrt(max) no difference, square or sum of squares overflows.
  static const Scalar safe = std::sqrt(std::numeric_limits<Scalar>::max()) / 4;
  if (p.cwiseAbs().maxCoeff() < safe && g.cwiseAbs().maxCoeff() < safe) return true;
  if (!std::isfinite(centerDistance(p, g))) return false;
  for (int a = 3; a < 6; ++a)
    if (!std::isfinite(p(a) - g(a))) return false;
  return true;
}

/// Index of the largest entry of a 3-vector; the first on ties, like numpy.argmax.
template <typename Derived>
int argmax3(const Eigen::MatrixBase<Derived>& v) {
  int k = 0;
  if (v(1) > v(k)) k = 1;
  if (v(2) > v(k)) k = 2;
  return k;
}

/// Mean of f(pred column, truth column) over all columns (finalOnly: the last step of
/// every track), compensated; throws on non-finite input naming the track and step.
template <typename DP, typename DT, typename F>
double meanOverPairs(const Eigen::MatrixBase<DP>& pred, const Eigen::MatrixBase<DT>& truth,
                     Eigen::Index horizon, bool finalOnly, F f) {
  checkBatchShape(pred, 6, horizon, "predicted boxes");
  checkBatchShape(truth, 6, horizon, "ground-truth boxes");
  if (pred.cols() != truth.cols())
    throw Error("predicted and ground-truth boxes differ in size: " + std::to_string(pred.cols()) +
                " vs " + std::to_string(truth.cols()) + " columns");
  const Eigen::Index n = pred.cols() / horizon;
  if (n == 0) throw Error("no tracks to average over");
  CompensatedSum s;
  for (Eigen::Index k = 0; k < n; ++k) {
    for (Eigen::Index t = finalOnly ? horizon - 1 : 0; t < horizon; ++t) {
      const Eigen::Index c = k * horizon + t;
      if (firstNonFinite(pred.col(c)) >= 0)
        throw Error("non-finite value in the predicted box of " + trackStep(k, t));
      if (firstNonFinite(truth.col(c)) >= 0)
        throw Error("non-finite value in the ground-truth box of " + trackStep(k, t));
      const double v = static_cast<double>(f(pred.col(c), truth.col(c)));
      if (!std::isfinite(v)) throw Error("the metric overflows at " + trackStep(k, t) + ": coordinates too large");
      s.add(v);
    }
  }
  const double mean = s.value() / static_cast<double>(finalOnly ? n : n * horizon);
  if (!std::isfinite(mean)) throw Error("the metric's sum overflows: coordinates too large");
  return mean;
}

}  // namespace detail

// ------------------------------------------------------------------------------------
// Whole batches, pooled: 6 x (N * horizon) predicted and ground-truth boxes.
// ------------------------------------------------------------------------------------

/// Average displacement error: mean centre distance over all tracks and steps, m.
template <typename DP, typename DT>
double ade(const Eigen::MatrixBase<DP>& pred, const Eigen::MatrixBase<DT>& truth,
           Eigen::Index horizon) {
  return detail::meanOverPairs(pred, truth, horizon, false,
                               [](const auto& a, const auto& b) { return centerDistance(a, b); });
}
/// Final displacement error: mean centre distance at the last step, m.
template <typename DP, typename DT>
double fde(const Eigen::MatrixBase<DP>& pred, const Eigen::MatrixBase<DT>& truth,
           Eigen::Index horizon) {
  return detail::meanOverPairs(pred, truth, horizon, true,
                               [](const auto& a, const auto& b) { return centerDistance(a, b); });
}
/// Average IoU: mean axis-aligned 3D IoU over all tracks and steps.
template <typename DP, typename DT>
double aiou(const Eigen::MatrixBase<DP>& pred, const Eigen::MatrixBase<DT>& truth,
            Eigen::Index horizon) {
  return detail::meanOverPairs(pred, truth, horizon, false,
                               [](const auto& a, const auto& b) { return iou3(a, b); });
}
/// Final IoU: mean axis-aligned 3D IoU at the last step.
template <typename DP, typename DT>
double fiou(const Eigen::MatrixBase<DP>& pred, const Eigen::MatrixBase<DT>& truth,
            Eigen::Index horizon) {
  return detail::meanOverPairs(pred, truth, horizon, true,
                               [](const auto& a, const auto& b) { return iou3(a, b); });
}

// ------------------------------------------------------------------------------------
// Streaming accumulator.
// ------------------------------------------------------------------------------------

/// Accumulates (prediction, ground truth) batches of tracks of a fixed horizon and
/// finalizes to Metrics. Not thread-safe: use one accumulator per thread and merge().
///
/// Every track has a sample index: its position in the whole evaluation set. add()
/// takes the index of its first track (`firstSample`); by default it continues after
/// the previous add() of this accumulator (0 for the first). Pooled aggregation ignores
/// the indices except in messages. BatchMean aggregation uses them to form the batches
/// (index / batchSize), so any split of the input across accumulators, in any merge
/// order, gives the single-stream result; finalize() requires that the merged indices
/// cover 0 .. N - 1 exactly once.
template <typename Scalar_>
class MetricsAccumulator {
 public:
  using Scalar = Scalar_;

  explicit MetricsAccumulator(Eigen::Index horizon, MetricsOptions options = {})
      : horizon_(horizon), options_(options),
        sums_(detail::asError("MetricsAccumulator", [&] {
          // Checked before the per-step sums are allocated.
          detail::checkLimit("MetricsAccumulator: horizon", horizon, Limits().maxSteps, "maxSteps");
          return detail::MetricSums(horizon);
        })) {
    if (options.aggregation == Aggregation::BatchMean && options.batchSize < 1)
      throw Error("MetricsAccumulator: batch size must be >= 1");
  }

  Eigen::Index horizon() const { return horizon_; }
  const MetricsOptions& options() const { return options_; }
  /// Tracks added so far (including those a BatchMean finalize would drop).
  Eigen::Index samples() const { return added_; }

  /// Adds 6 x (n * horizon) predicted and ground-truth boxes.
  template <typename DP, typename DT>
  void add(const Eigen::MatrixBase<DP>& predicted, const Eigen::MatrixBase<DT>& truth,
           Eigen::Index firstSample = -1) {
    detail::asError("MetricsAccumulator::add", [&] {
      addImpl(predicted, truth, static_cast<const TrackBatch<Scalar>*>(nullptr),
              static_cast<const TrackBatch<Scalar>*>(nullptr), firstSample);
    });
  }

  /// Adds boxes and 3 x (n * horizon) attribute probabilities (predicted) and targets
  /// (one-hot or probabilities; the argmax is the class).
  template <typename DP, typename DT, typename DPA, typename DTA>
  void add(const Eigen::MatrixBase<DP>& predicted, const Eigen::MatrixBase<DT>& truth,
           const Eigen::MatrixBase<DPA>& predictedAttributes,
           const Eigen::MatrixBase<DTA>& truthAttributes, Eigen::Index firstSample = -1) {
    detail::asError("MetricsAccumulator::add", [&] {
      addImpl(predicted, truth, &predictedAttributes.derived(), &truthAttributes.derived(), firstSample);
    });
  }

  /// Adds a Prediction; its attributes are used when both they and `truthAttributes`
  /// are non-empty.
  void add(const Prediction<Scalar>& prediction, const TrackBatch<Scalar>& truthBoxes,
           const TrackBatch<Scalar>& truthAttributes = TrackBatch<Scalar>(),
           Eigen::Index firstSample = -1);

  /// Adds the tracks of `other` (same horizon and options). The result does not depend
  /// on the merge order; in BatchMean aggregation sample indices must not overlap.
  void merge(const MetricsAccumulator& other);

  /// The metrics of everything added. Throws when nothing can be averaged (no tracks;
  /// BatchMean: fewer than one full batch, or missing / duplicated sample indices) or
  /// when a sum overflows.
  Metrics finalize() const;

 private:
  void mergeImpl(const MetricsAccumulator& other) {
    if (other.horizon_ != horizon_)
      throw Error("MetricsAccumulator::merge: horizons differ (" + std::to_string(horizon_) +
                  " vs " + std::to_string(other.horizon_) + ")");
    if (other.options_.aggregation != options_.aggregation ||
        (options_.aggregation == Aggregation::BatchMean &&
         other.options_.batchSize != options_.batchSize))
      throw Error("MetricsAccumulator::merge: aggregation options differ");
    for (const auto& r : other.ranges_) insertRange(r.first, r.second);
    sums_.add(other.sums_);
    for (const auto& kv : other.open_) {
      auto it = open_.find(kv.first);
      if (it == open_.end()) it = open_.emplace(kv.first, detail::MetricSums(horizon_)).first;
      it->second.add(kv.second);
      closeIfComplete(it);
    }
    added_ += other.added_;
  }

  Metrics finalizeImpl() const {
    Metrics m;
    m.aggregation = options_.aggregation;
    m.horizon = horizon_;
    if (options_.aggregation == Aggregation::BatchMean) {
      m.batchSize = options_.batchSize;
      if (!ranges_.empty() && (ranges_.size() != 1 || ranges_.front().first != 0))
        throw Error("batch-mean aggregation: sample indices do not cover 0 .. N-1 (" +
                    describeGaps() + ")");
      std::int64_t open = 0;
      for (const auto& kv : open_) open += kv.second.samples;
      m.dropped = open;
      if (sums_.samples == 0)
        throw Error("batch-mean aggregation: " + std::to_string(added_) +
                    " tracks make no complete batch of " + std::to_string(options_.batchSize) +
                    " (the last partial batch is dropped, as with drop_last=True)");
    } else if (sums_.samples == 0) {
      throw Error("no tracks to average over");
    }
    const detail::MetricSums& s = sums_;
    const double n = static_cast<double>(s.samples);
    const Eigen::Index T = horizon_;
    m.count = s.samples;
    m.perStepDisplacement.resize(T);
    m.perStepIou.resize(T);
    m.perStepSizeError.resize(3, T);
    detail::CompensatedSum disp, iou, size[3];
    for (Eigen::Index t = 0; t < T; ++t) {
      const auto ut = static_cast<std::size_t>(t);
      disp.add(s.displacement[ut]);
      iou.add(s.iou[ut]);
      m.perStepDisplacement(t) = s.displacement[ut].value() / n;
      m.perStepIou(t) = s.iou[ut].value() / n;
      for (int a = 0; a < 3; ++a) {
        size[a].add(s.sizeError[3 * ut + a]);
        m.perStepSizeError(a, t) = s.sizeError[3 * ut + a].value() / n;
      }
    }
    const double pairs = n * static_cast<double>(T);
    m.ade = disp.value() / pairs;
    if (!std::isfinite(m.ade) || !m.perStepDisplacement.allFinite() || !std::isfinite(size[0].value() + size[1].value() + size[2].value()))
      throw Error("the metrics overflow: the distances or size errors sum beyond the range of double");
    m.aiou = iou.value() / pairs;
    m.fde = m.perStepDisplacement(T - 1);
    m.fiou = m.perStepIou(T - 1);
    for (int a = 0; a < 3; ++a) m.sizeError(a) = size[a].value() / pairs;
    m.degenerate = s.degenerate;
    m.degeneratePredicted = s.degeneratePredicted;
    m.degenerateTruth = s.degenerateTruth;

    m.attributeCount = s.attributeSamples;
    m.perStepAccuracy = Eigen::VectorXd::Zero(T);
    if (s.attributeSamples > 0) {
      const double na = static_cast<double>(s.attributeSamples);
      std::int64_t correct = 0;
      for (Eigen::Index t = 0; t < T; ++t) {
        std::int64_t ct = 0;
        for (int i = 0; i < 3; ++i)
          for (int j = 0; j < 3; ++j) {
            const std::int64_t c = s.confusion[9 * static_cast<std::size_t>(t) + 3 * i + j];
            m.confusion(i, j) += static_cast<Eigen::Index>(c);
            if (t == T - 1) m.finalConfusion(i, j) = static_cast<Eigen::Index>(c);
            if (i == j) ct += c;
          }
        m.perStepAccuracy(t) = static_cast<double>(ct) / na;
        correct += ct;
      }
      m.finalAccuracy = m.perStepAccuracy(T - 1);
      m.accuracy = static_cast<double>(correct) / (na * static_cast<double>(T));
    }
    return m;
  }

  template <typename DP, typename DT, typename DPA, typename DTA>
  void addImpl(const Eigen::MatrixBase<DP>& pred, const Eigen::MatrixBase<DT>& truth,
               const DPA* predAttr, const DTA* truthAttr, Eigen::Index firstSample) {
    static_assert(std::is_same<typename DP::Scalar, Scalar>::value &&
                      std::is_same<typename DT::Scalar, Scalar>::value,
                  "boxes must have the accumulator's scalar type");
    const Eigen::Index T = horizon_;
    detail::checkBatchShape(pred, 6, T, "predicted boxes");
    detail::checkBatchShape(truth, 6, T, "ground-truth boxes");
    if (pred.cols() != truth.cols())
      throw Error("predicted and ground-truth boxes differ in size: " +
                  std::to_string(pred.cols()) + " vs " + std::to_string(truth.cols()) +
                  " columns");
    const bool attrs = predAttr != nullptr && truthAttr != nullptr;
    if (attrs) {
      detail::checkBatchShape(*predAttr, 3, T, "predicted attributes");
      detail::checkBatchShape(*truthAttr, 3, T, "target attributes");
      if (predAttr->cols() != pred.cols() || truthAttr->cols() != pred.cols())
        throw Error("attributes must have one column per box (" + std::to_string(pred.cols()) +
                    "), got " + std::to_string(predAttr->cols()) + " predicted and " +
                    std::to_string(truthAttr->cols()) + " target columns");
    }
    const Eigen::Index n = pred.cols() / T;
    const Eigen::Index first = firstSample >= 0 ? firstSample : next_;
    if (first > Eigen::NumTraits<Eigen::Index>::highest() - n)
      throw Error("firstSample = " + std::to_string(first) + ": the batch's " + std::to_string(n) +
                  " tracks would number past the largest index");
    // Validate everything before touching the sums, so that a throw leaves the
    // accumulator unchanged.
    for (Eigen::Index k = 0; k < n; ++k)
      for (Eigen::Index t = 0; t < T; ++t) {
        const Eigen::Index c = k * T + t;
        if (detail::firstNonFinite(pred.col(c)) >= 0)
          throw Error("non-finite value in the predicted box of " +
                      detail::trackStep(first + k, t));
        if (detail::firstNonFinite(truth.col(c)) >= 0)
          throw Error("non-finite value in the ground-truth box of " +
                      detail::trackStep(first + k, t));
        if (!detail::finitePair(pred.col(c), truth.col(c)))
          throw Error("the distance or size error of " + detail::trackStep(first + k, t) +
                      " overflows: coordinates too large");
        if (attrs) {
          if (detail::firstNonFinite(predAttr->col(c)) >= 0)
            throw Error("non-finite predicted attribute probability at " +
                        detail::trackStep(first + k, t));
          if (detail::firstNonFinite(truthAttr->col(c)) >= 0)
            throw Error("non-finite target attribute at " + detail::trackStep(first + k, t));
        }
      }
    if (n == 0) return;
    if (options_.aggregation == Aggregation::BatchMean) insertRange(first, first + n);
    next_ = first + n;
    added_ += n;

    Eigen::Index k = 0;
    while (k < n) {
      // A run of tracks that belong to the same group (all, or one batch).
      detail::MetricSums* s = &sums_;
      Eigen::Index end = n;
      typename std::map<Eigen::Index, detail::MetricSums>::iterator it;
      const bool batched = options_.aggregation == Aggregation::BatchMean;
      if (batched) {
        const Eigen::Index B = options_.batchSize;
        const Eigen::Index batch = (first + k) / B;
        end = std::min(n, (batch + 1) * B - first);
        it = open_.find(batch);
        if (it == open_.end()) it = open_.emplace(batch, detail::MetricSums(T)).first;
        s = &it->second;
      }
      for (; k < end; ++k) accumulateTrack(*s, pred, truth, predAttr, truthAttr, attrs, k);
      if (batched) closeIfComplete(it);
    }
  }

  template <typename DP, typename DT, typename DPA, typename DTA>
  void accumulateTrack(detail::MetricSums& s, const Eigen::MatrixBase<DP>& pred,
                       const Eigen::MatrixBase<DT>& truth, const DPA* predAttr,
                       const DTA* truthAttr, bool attrs, Eigen::Index k) const {
    const Eigen::Index T = horizon_;
    for (Eigen::Index t = 0; t < T; ++t) {
      const Eigen::Index c = k * T + t;
      const auto p = pred.col(c);
      const auto g = truth.col(c);
      const auto ut = static_cast<std::size_t>(t);
      s.displacement[ut].add(static_cast<double>(centerDistance(p, g)));
      const bool dp = isDegenerateBox(p), dg = isDegenerateBox(g);
      s.degeneratePredicted += dp;
      s.degenerateTruth += dg;
      s.degenerate += (dp || dg);
      s.iou[ut].add(static_cast<double>(iou3(p, g)));
      for (int a = 0; a < 3; ++a)
        s.sizeError[3 * ut + a].add(static_cast<double>(std::abs(p(3 + a) - g(3 + a))));
      if (attrs) {
        const int target = detail::argmax3(truthAttr->col(c));
        const int predicted = detail::argmax3(predAttr->col(c));
        ++s.confusion[9 * ut + 3 * target + predicted];
      }
    }
    ++s.samples;
    if (attrs) ++s.attributeSamples;
  }

  void closeIfComplete(typename std::map<Eigen::Index, detail::MetricSums>::iterator it) {
    if (it->second.samples > options_.batchSize)
      throw Error("batch-mean aggregation: batch " + std::to_string(it->first) + " has " +
                  std::to_string(it->second.samples) + " tracks, more than the batch size");
    if (it->second.samples == options_.batchSize) {
      sums_.add(it->second);
      open_.erase(it);
    }
  }

  /// Records the sample indices [b, e); throws if any was already recorded.
  void insertRange(Eigen::Index b, Eigen::Index e) {
    auto pos = std::lower_bound(ranges_.begin(), ranges_.end(), std::make_pair(b, e));
    if ((pos != ranges_.end() && pos->first < e) ||
        (pos != ranges_.begin() && std::prev(pos)->second > b))
      throw Error("batch-mean aggregation: sample indices " + std::to_string(b) + " .. " +
                  std::to_string(e - 1) + " were already added");
    pos = ranges_.insert(pos, {b, e});
    // Coalesce with the neighbours.
    if (pos != ranges_.begin() && std::prev(pos)->second == pos->first) {
      std::prev(pos)->second = pos->second;
      pos = std::prev(ranges_.erase(pos));
    }
    if (std::next(pos) != ranges_.end() && std::next(pos)->first == pos->second) {
      pos->second = std::next(pos)->second;
      ranges_.erase(std::next(pos));
    }
  }

  std::string describeGaps() const {
    std::string s;
    Eigen::Index at = 0;
    for (const auto& r : ranges_) {
      if (r.first > at) {
        if (!s.empty()) s += ", ";
        s += "missing " + std::to_string(at) + " .. " + std::to_string(r.first - 1);
      }
      at = r.second;
    }
    return s;
  }

  Eigen::Index horizon_;
  MetricsOptions options_;
  detail::MetricSums sums_;  // pooled sums, or the sums of the complete batches
  std::map<Eigen::Index, detail::MetricSums> open_;  // BatchMean: incomplete batches
  std::vector<std::pair<Eigen::Index, Eigen::Index>> ranges_;  // BatchMean: indices seen
  Eigen::Index next_ = 0;
  Eigen::Index added_ = 0;
};

// Out of the class, so not inline: in compiled mode (detail/mode.hpp) they come from
// bboxpred::compiled for float and double.
template <typename Scalar_>
void MetricsAccumulator<Scalar_>::add(const Prediction<Scalar>& prediction, const TrackBatch<Scalar>& truthBoxes,
                                      const TrackBatch<Scalar>& truthAttributes, Eigen::Index firstSample) {
  if (prediction.attributes.size() > 0 && truthAttributes.size() > 0)
    add(prediction.boxes, truthBoxes, prediction.attributes, truthAttributes, firstSample);
  else
    add(prediction.boxes, truthBoxes, firstSample);
}

template <typename Scalar_>
void MetricsAccumulator<Scalar_>::merge(const MetricsAccumulator& other) {
  detail::asError("MetricsAccumulator::merge", [&] { mergeImpl(other); });
}

template <typename Scalar_>
Metrics MetricsAccumulator<Scalar_>::finalize() const {
  return detail::asError("MetricsAccumulator::finalize", [&] { return finalizeImpl(); });
}

/// All metrics of 6 x (N * horizon) predicted and ground-truth boxes in one call.
template <typename DP, typename DT>
Metrics evaluate(const Eigen::MatrixBase<DP>& predicted, const Eigen::MatrixBase<DT>& truth,
                 Eigen::Index horizon, MetricsOptions options = {}) {
  MetricsAccumulator<typename DP::Scalar> acc(horizon, options);
  acc.add(predicted, truth);
  return acc.finalize();
}

/// All metrics of a Prediction, with attribute accuracy when both the prediction's
/// attributes and `truthAttributes` (3 x (N * horizon)) are non-empty.
template <typename Scalar>
Metrics evaluate(const Prediction<Scalar>& prediction, const TrackBatch<Scalar>& truthBoxes,
                 Eigen::Index horizon,
                 const TrackBatch<Scalar>& truthAttributes = TrackBatch<Scalar>(),
                 MetricsOptions options = {}) {
  MetricsAccumulator<Scalar> acc(horizon, options);
  acc.add(prediction, truthBoxes, truthAttributes);
  return acc.finalize();
}

#ifdef BBOXPRED_COMPILED
extern template class MetricsAccumulator<float>;
extern template class MetricsAccumulator<double>;
extern template Metrics evaluate(const Prediction<float>&, const TrackBatch<float>&, Eigen::Index,
                                 const TrackBatch<float>&, MetricsOptions);
extern template Metrics evaluate(const Prediction<double>&, const TrackBatch<double>&, Eigen::Index,
                                 const TrackBatch<double>&, MetricsOptions);
#endif

}  // namespace bboxpred

BBOXPRED_WARNINGS_POP
