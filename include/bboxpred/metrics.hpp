// bboxpred — the papers' evaluation metrics over batches: ADE / FDE / AIOU / FIOU,
// per-step curves, size errors, attribute accuracy (3D task), crossing state and
// intention figures (2D task), and a streaming, mergeable accumulator with the public
// code's batch-mean aggregation. The single-pair distances and IoUs are iou.hpp's.
//
// Boxes are the columns of D x (N * T) batches (prediction.hpp): D = 6, (x, y, z, w, h, d),
// centre and size in metres in the camera frame, or D = 4, (x, y, w, h), centre and
// size in pixels of the image. See docs/metrics.md.
#pragma once

#include <bboxpred/binary_metrics.hpp>
#include <bboxpred/box.hpp>
#include <bboxpred/detail/batch_groups.hpp>
#include <bboxpred/detail/metric_sums.hpp>
#include <bboxpred/detail/mode.hpp>
#include <bboxpred/detail/warnings.hpp>
#include <bboxpred/error.hpp>
#include <bboxpred/iou.hpp>
#include <bboxpred/limits.hpp>
#include <bboxpred/prediction.hpp>

#include <Eigen/Core>

#include <cstdint>
#include <optional>
#include <string>
#include <type_traits>

BBOXPRED_WARNINGS_PUSH

namespace bboxpred {

namespace detail {
struct AccumulatorCodec;  // metrics_state.hpp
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
  /// The box dimension of an accumulator: 6 (3D boxes), 4 (2D image boxes), or 0 (the
  /// default): fixed by the first add() of at least one track (or merge() of such an
  /// accumulator). Either way, a batch of the other dimension is refused.
  int boxDim = 0;
  /// 2D task: a step's predicted crossing state is 1 when P(crossing) exceeds it
  /// (prediction.hpp's crossingState; 0.5: the public code's argmax). In (0, 1).
  double crossingThreshold = 0.5;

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
/// Distances in metres (3D boxes) or pixels (2D boxes), IoU dimensionless. Per-step
/// vectors are indexed by the future step 0 .. horizon - 1 (step 0 is the first
/// predicted frame).
struct Metrics {
  using ConfusionMatrix = Eigen::Matrix<Eigen::Index, 3, 3>;
  /// Binary counts, row = target (0 not crossing, 1 crossing), column = predicted.
  using CrossingConfusion = Eigen::Matrix<Eigen::Index, 2, 2>;

  Aggregation aggregation = Aggregation::Pooled;
  Eigen::Index batchSize = 0;  ///< BatchMean only
  Eigen::Index horizon = 0;    ///< T_pred
  Eigen::Index count = 0;      ///< tracks averaged over
  Eigen::Index dropped = 0;    ///< BatchMean: tracks of the dropped last partial batch
  /// 6: 3D boxes (x, y, z, w, h, d), metres; 4: 2D image boxes (x, y, w, h), pixels.
  int boxDim = 6;

  double ade = 0;   ///< mean centre distance over tracks and steps, m (3D) or px (2D)
  double fde = 0;   ///< mean centre distance at the last step
  double aiou = 0;  ///< mean axis-aligned IoU (3D, or 2D for 2D boxes) over tracks and steps
  double fiou = 0;  ///< mean axis-aligned IoU at the last step
  /// Mean absolute error of the size over tracks and steps: (w, h, d) for 3D boxes,
  /// (w, h, 0) for 2D boxes (sizeAxes() entries are meaningful; the third is 0).
  Eigen::Vector3d sizeError = Eigen::Vector3d::Zero();

  Eigen::VectorXd perStepDisplacement;  ///< mean centre distance at each step
  Eigen::VectorXd perStepIou;           ///< mean IoU at each step
  /// 3 x horizon mean |w|, |h|, |d| errors (2D: row 2 is 0).
  Eigen::Matrix3Xd perStepSizeError;

  /// Size axes of the boxes: 3 (w, h, d) or 2 (w, h).
  int sizeAxes() const { return boxDim / 2; }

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

  // Crossing (2D task, test.py's test_2d): the predicted state of a step is the argmax
  // of its (not crossing, crossing) probabilities (0 on a tie), the target its true
  // state (0 / 1); the predicted intention is the state of the last step, its target
  // the track's label. Positive = crossing. Counted over every (track, step) pair of
  // the tracks averaged over (BatchMean: the kept batches' tracks, pooled).
  Eigen::Index crossingCount = 0;  ///< tracks with crossing data; the fields below are 0 if none
  double stateAccuracy = 0;        ///< (TP + TN) / (tracks * horizon)
  double stateRecall = 0;          ///< TP / (TP + FN); 1 when there is no positive target
  double statePrecision = 0;       ///< TP / (TP + FP); 1 when nothing is predicted positive
  double intentionAccuracy = 0;    ///< tracks whose intention equals the label / tracks
  Eigen::VectorXd perStepStateAccuracy;  ///< state accuracy at each step (zeros if none)
  CrossingConfusion stateConfusion = CrossingConfusion::Zero();      ///< all steps
  CrossingConfusion intentionConfusion = CrossingConfusion::Zero();  ///< row = label
  /// The intention as a binary decision from the last step's P(crossing) against the
  /// label (binary_metrics.hpp: AUC, AP, F1, ... at MetricsOptions::crossingThreshold),
  /// over every track added, pooled whatever the aggregation; empty without crossing data.
  std::optional<BinaryMetrics> intentionScores;

  bool hasCrossing() const { return crossingCount > 0; }
};

}  // namespace bboxpred

// The parts of an accumulator's batch finalize into Metrics, so they follow it.
#include <bboxpred/detail/metric_parts.hpp>

namespace bboxpred {


// ------------------------------------------------------------------------------------
// Whole batches, pooled: D x (N * horizon) predicted and ground-truth boxes, D = 6 (3D)
// or 4 (2D), the same for both.
// ------------------------------------------------------------------------------------

/// Average displacement error: mean centre distance over all tracks and steps; m over
/// (x, y, z) for 3D boxes, pixels over (x, y) for 2D boxes.
template <typename DP, typename DT>
double ade(const Eigen::MatrixBase<DP>& pred, const Eigen::MatrixBase<DT>& truth,
           Eigen::Index horizon) {
  return detail::meanOverPairs(pred, truth, horizon, false,
                               [](auto ops, const auto& a, const auto& b) { return ops.distance(a, b); });
}
/// Final displacement error: mean centre distance at the last step.
template <typename DP, typename DT>
double fde(const Eigen::MatrixBase<DP>& pred, const Eigen::MatrixBase<DT>& truth,
           Eigen::Index horizon) {
  return detail::meanOverPairs(pred, truth, horizon, true,
                               [](auto ops, const auto& a, const auto& b) { return ops.distance(a, b); });
}
/// Average IoU: mean axis-aligned IoU (3D, or 2D for 2D boxes) over all tracks and steps.
template <typename DP, typename DT>
double aiou(const Eigen::MatrixBase<DP>& pred, const Eigen::MatrixBase<DT>& truth,
            Eigen::Index horizon) {
  return detail::meanOverPairs(pred, truth, horizon, false,
                               [](auto ops, const auto& a, const auto& b) { return ops.iou(a, b); });
}
/// Final IoU: mean axis-aligned IoU at the last step.
template <typename DP, typename DT>
double fiou(const Eigen::MatrixBase<DP>& pred, const Eigen::MatrixBase<DT>& truth,
            Eigen::Index horizon) {
  return detail::meanOverPairs(pred, truth, horizon, true,
                               [](auto ops, const auto& a, const auto& b) { return ops.iou(a, b); });
}

// ------------------------------------------------------------------------------------
// Streaming accumulator.
// ------------------------------------------------------------------------------------


/// Accumulates (prediction, ground truth) batches of tracks of a fixed horizon and
/// finalizes to Metrics. Not thread-safe: use one accumulator per thread and merge().
///
/// Box dimension: every batch of one accumulator has the same, 6 (3D) or 4 (2D):
/// MetricsOptions::boxDim, or (boxDim 0) the dimension of the first add() of at least
/// one track. A batch of the other dimension is refused (Error naming both).
///
/// Every track has a sample index: its position in the whole evaluation set. add()
/// takes the index of its first track (`firstSample`); by default it continues after
/// the previous add() of this accumulator (0 for the first). Pooled aggregation ignores
/// the indices except in messages. BatchMean aggregation uses them to form the batches
/// (index / batchSize), so any split of the input across accumulators, in any merge
/// order, gives the single-stream result; finalize() requires that the merged indices
/// cover 0 .. N - 1 exactly once.
///
/// A throwing add() or merge() leaves the accumulator unchanged.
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
        })),
        dim_(options.boxDim) {
    if (options.aggregation == Aggregation::BatchMean && options.batchSize < 1)
      throw Error("MetricsAccumulator: batch size must be >= 1");
    if (!(options.crossingThreshold > 0 && options.crossingThreshold < 1))
      throw Error("MetricsAccumulator: the crossing threshold must be in (0, 1)");
    if (options.boxDim != 0 && options.boxDim != 4 && options.boxDim != 6)
      throw Error("MetricsAccumulator: boxDim = " + std::to_string(options.boxDim) +
                  ": must be 6 (3D boxes), 4 (2D boxes) or 0 (from the first batch)");
  }

  Eigen::Index horizon() const { return horizon_; }
  const MetricsOptions& options() const { return options_; }
  /// Tracks added so far (including those a BatchMean finalize would drop).
  Eigen::Index samples() const { return added_; }
  /// The box dimension, 6 or 4; 0 while it is still open (boxDim 0, nothing added).
  int boxDim() const { return dim_; }

  /// Adds D x (n * horizon) predicted and ground-truth boxes.
  template <typename DP, typename DT>
  void add(const Eigen::MatrixBase<DP>& predicted, const Eigen::MatrixBase<DT>& truth,
           Eigen::Index firstSample = -1) {
    detail::asError("MetricsAccumulator::add", [&] {
      addImpl(detail::BoxPart<DP, DT>{predicted, truth}, firstSample);
    });
  }

  /// Adds boxes and 3 x (n * horizon) attribute probabilities (predicted) and targets
  /// (one-hot or probabilities; the argmax is the class).
  template <typename DP, typename DT, typename DPA, typename DTA>
  void add(const Eigen::MatrixBase<DP>& predicted, const Eigen::MatrixBase<DT>& truth,
           const Eigen::MatrixBase<DPA>& predictedAttributes,
           const Eigen::MatrixBase<DTA>& truthAttributes, Eigen::Index firstSample = -1) {
    detail::asError("MetricsAccumulator::add", [&] {
      addImpl(detail::BoxPart<DP, DT>{predicted, truth}, firstSample,
              detail::AttributePart<DPA, DTA>{predictedAttributes.derived(), truthAttributes.derived()});
    });
  }

  /// Adds boxes with the crossing figures (the 2D task): `predictedCrossing` is
  /// 2 x (n * horizon) probabilities of (not crossing, crossing) per step (the layout
  /// of Prediction::crossing), `truthCrossing` the true state of each step, 0 or 1,
  /// 1 x (n * horizon) (or a column), `labels` each track's intention label, 0 or 1,
  /// 1 x n (or a column). Any other value, or a non-finite one, is refused naming the
  /// track and step.
  template <typename DP, typename DT, typename DPC, typename DTC, typename DL>
  void add(const Eigen::MatrixBase<DP>& predicted, const Eigen::MatrixBase<DT>& truth,
           const Eigen::MatrixBase<DPC>& predictedCrossing, const Eigen::MatrixBase<DTC>& truthCrossing,
           const Eigen::MatrixBase<DL>& labels, Eigen::Index firstSample = -1) {
    detail::asError("MetricsAccumulator::add", [&] {
      addImpl(detail::BoxPart<DP, DT>{predicted, truth}, firstSample,
              detail::CrossingPart<DPC, DTC, DL>{predictedCrossing.derived(), truthCrossing.derived(), labels.derived(),
                                                 options_.crossingThreshold});
    });
  }

  /// Adds a Prediction; its attributes are used when both they and `truthAttributes`
  /// are non-empty.
  void add(const Prediction<Scalar>& prediction, const TrackBatch<Scalar>& truthBoxes,
           const TrackBatch<Scalar>& truthAttributes = TrackBatch<Scalar>(),
           Eigen::Index firstSample = -1);

  /// Adds a Prediction with its crossing probabilities (which it must have) against the
  /// true per-step states (1 x (n * horizon)) and the tracks' labels (1 x n), as the
  /// crossing add() above.
  void add(const Prediction<Scalar>& prediction, const TrackBatch<Scalar>& truthBoxes,
           const TrackBatch<Scalar>& truthCrossing, const TrackBatch<Scalar>& labels,
           Eigen::Index firstSample = -1);

  /// Adds the tracks of `other` (same horizon, aggregation options and box dimension,
  /// or one of them still open). The result does not depend on the merge order; in
  /// BatchMean aggregation sample indices must not overlap.
  void merge(const MetricsAccumulator& other);

  /// The metrics of everything added. Throws when nothing can be averaged (no tracks;
  /// BatchMean: fewer than one full batch, or missing / duplicated sample indices) or
  /// when a sum overflows.
  Metrics finalize() const;

 private:
  friend struct detail::AccumulatorCodec;
  using Sums = detail::MetricSums;
  using Groups = detail::BatchGroups<Sums>;

  void mergeImpl(const MetricsAccumulator& other) {
    if (other.horizon_ != horizon_)
      throw Error("MetricsAccumulator::merge: horizons differ (" + std::to_string(horizon_) +
                  " vs " + std::to_string(other.horizon_) + ")");
    if (other.options_.aggregation != options_.aggregation ||
        (options_.aggregation == Aggregation::BatchMean &&
         other.options_.batchSize != options_.batchSize))
      throw Error("MetricsAccumulator::merge: aggregation options differ");
    if (other.options_.crossingThreshold != options_.crossingThreshold)
      throw Error("MetricsAccumulator::merge: crossing thresholds differ");
    if (dim_ != 0 && other.dim_ != 0 && dim_ != other.dim_)
      throw Error("MetricsAccumulator::merge: box dimensions differ: " + detail::boxDimName(dim_) + " vs " +
                  detail::boxDimName(other.dim_));
    if (options_.aggregation == Aggregation::BatchMean)
      batches_.merge(other.batches_, other.sums_, sums_, options_.batchSize, horizon_);
    else
      sums_.add(other.sums_);
    if (dim_ == 0) dim_ = other.dim_;
    added_ += other.added_;
  }

  Metrics finalizeImpl() const {
    Metrics m;
    m.aggregation = options_.aggregation;
    m.horizon = horizon_;
    m.boxDim = dim_ != 0 ? dim_ : 6;
    if (options_.aggregation == Aggregation::BatchMean) {
      m.batchSize = options_.batchSize;
      batches_.requireCovered();
      m.dropped = batches_.openSamples();
      if (sums_.samples == 0)
        throw Error("batch-mean aggregation: " + std::to_string(added_) +
                    " tracks make no complete batch of " + std::to_string(options_.batchSize) +
                    " (the last partial batch is dropped, as with drop_last=True)");
    } else if (sums_.samples == 0) {
      throw Error("no tracks to average over");
    }
    detail::finalizeBoxes(m, sums_, horizon_);
    detail::finalizeAttributes(m, sums_, horizon_);
    detail::finalizeCrossing(m, sums_, horizon_, options_.crossingThreshold);
    return m;
  }

  // One batch: its boxes and the task's parts (detail/metric_parts.hpp) are checked and
  // validated whole, then accumulated track by track into the sums of each track's
  // group (all tracks, or its batch), so that a throw leaves the accumulator unchanged.
  template <typename DP, typename DT, typename... Parts>
  void addImpl(const detail::BoxPart<DP, DT>& boxes, Eigen::Index firstSample, const Parts&... parts) {
    static_assert(std::is_same<typename DP::Scalar, Scalar>::value &&
                      std::is_same<typename DT::Scalar, Scalar>::value,
                  "boxes must have the accumulator's scalar type");
    const Eigen::Index T = horizon_;
    const int D = boxes.check(T, dim_);
    (parts.check(T, boxes.cols()), ...);
    const Eigen::Index n = boxes.cols() / T;
    const Eigen::Index first = firstSample >= 0 ? firstSample : next_;
    if (first > Eigen::NumTraits<Eigen::Index>::highest() - n)
      throw Error("firstSample = " + std::to_string(first) + ": the batch's " + std::to_string(n) +
                  " tracks would number past the largest index");
    boxes.validate(T, first);
    (parts.validate(T, first), ...);
    if (n == 0) return;
    // Nothing below throws but std::bad_alloc (a new batch's sums), which leaves the
    // sums of earlier batches intact; the indices are recorded first.
    const bool batched = options_.aggregation == Aggregation::BatchMean;
    if (batched) Groups::insertRange(batches_.ranges, first, first + n);
    dim_ = D;
    next_ = first + n;
    added_ += n;
    const auto run = [&](Sums& s, Eigen::Index k0, Eigen::Index k1) {
      for (Eigen::Index k = k0; k < k1; ++k) {
        boxes.accumulate(s, T, k);
        (parts.accumulate(s, T, k), ...);
      }
    };
    if (batched) batches_.addRuns(first, n, options_.batchSize, T, sums_, run);
    else run(sums_, 0, n);
  }

  Eigen::Index horizon_;
  MetricsOptions options_;
  Sums sums_;       // pooled sums, or the sums of the complete batches
  Groups batches_;  // BatchMean: the incomplete batches and the indices seen
  int dim_ = 0;  // box dimension, 0 while open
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
void MetricsAccumulator<Scalar_>::add(const Prediction<Scalar>& prediction, const TrackBatch<Scalar>& truthBoxes,
                                      const TrackBatch<Scalar>& truthCrossing, const TrackBatch<Scalar>& labels,
                                      Eigen::Index firstSample) {
  if (prediction.crossing.size() == 0 && prediction.boxes.cols() > 0)
    throw Error("MetricsAccumulator::add: the prediction has no crossing probabilities (not the 2D "
                "intention task's model?), but crossing targets were given");
  add(prediction.boxes, truthBoxes, prediction.crossing, truthCrossing, labels, firstSample);
}

template <typename Scalar_>
void MetricsAccumulator<Scalar_>::merge(const MetricsAccumulator& other) {
  detail::asError("MetricsAccumulator::merge", [&] { mergeImpl(other); });
}

template <typename Scalar_>
Metrics MetricsAccumulator<Scalar_>::finalize() const {
  return detail::asError("MetricsAccumulator::finalize", [&] { return finalizeImpl(); });
}

/// All metrics of D x (N * horizon) predicted and ground-truth boxes (D = 6 or 4) in
/// one call.
template <typename DP, typename DT>
Metrics evaluate(const Eigen::MatrixBase<DP>& predicted, const Eigen::MatrixBase<DT>& truth,
                 Eigen::Index horizon, MetricsOptions options = {}) {
  MetricsAccumulator<typename DP::Scalar> acc(horizon, options);
  acc.add(predicted, truth);
  return acc.finalize();
}

/// All metrics of a Prediction (3D or 2D boxes), with attribute accuracy when both the
/// prediction's attributes and `truthAttributes` (3 x (N * horizon)) are non-empty.
template <typename Scalar>
Metrics evaluate(const Prediction<Scalar>& prediction, const TrackBatch<Scalar>& truthBoxes,
                 Eigen::Index horizon,
                 const TrackBatch<Scalar>& truthAttributes = TrackBatch<Scalar>(),
                 MetricsOptions options = {}) {
  MetricsAccumulator<Scalar> acc(horizon, options);
  acc.add(prediction, truthBoxes, truthAttributes);
  return acc.finalize();
}

/// All metrics of a 2D task's Prediction with its crossing figures: `truthCrossing`
/// the true state per track and step (1 x (N * horizon), 0 / 1), `labels` the tracks'
/// intention labels (1 x N, 0 / 1).
template <typename Scalar>
Metrics evaluate(const Prediction<Scalar>& prediction, const TrackBatch<Scalar>& truthBoxes,
                 Eigen::Index horizon, const TrackBatch<Scalar>& truthCrossing,
                 const TrackBatch<Scalar>& labels, MetricsOptions options = {}) {
  MetricsAccumulator<Scalar> acc(horizon, options);
  acc.add(prediction, truthBoxes, truthCrossing, labels);
  return acc.finalize();
}

#ifdef BBOXPRED_COMPILED
extern template class MetricsAccumulator<float>;
extern template class MetricsAccumulator<double>;
extern template Metrics evaluate(const Prediction<float>&, const TrackBatch<float>&, Eigen::Index,
                                 const TrackBatch<float>&, MetricsOptions);
extern template Metrics evaluate(const Prediction<double>&, const TrackBatch<double>&, Eigen::Index,
                                 const TrackBatch<double>&, MetricsOptions);
extern template Metrics evaluate(const Prediction<float>&, const TrackBatch<float>&, Eigen::Index,
                                 const TrackBatch<float>&, const TrackBatch<float>&, MetricsOptions);
extern template Metrics evaluate(const Prediction<double>&, const TrackBatch<double>&, Eigen::Index,
                                 const TrackBatch<double>&, const TrackBatch<double>&, MetricsOptions);
#endif

}  // namespace bboxpred

BBOXPRED_WARNINGS_POP
