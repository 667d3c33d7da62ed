// bboxpred — the papers' evaluation metrics over batches: ADE / FDE / AIOU / FIOU,
// per-step curves, size errors, attribute accuracy (3D task), crossing state and
// intention figures (2D task), and a streaming, mergeable accumulator with the public
// code's batch-mean aggregation. The single-pair distances and IoUs are iou.hpp's.
//
// Boxes are the columns of D x (N * T) batches (prediction.hpp): D = 6, (x, y, z, w, h, d),
// centre and size in metres in the camera frame, or D = 4, (x, y, w, h), centre and
// size in pixels of the image. See docs/metrics.md.
#pragma once

#include <bboxpred/box.hpp>
#include <bboxpred/iou.hpp>
#include <bboxpred/detail/mode.hpp>
#include <bboxpred/detail/warnings.hpp>
#include <bboxpred/error.hpp>
#include <bboxpred/limits.hpp>
#include <bboxpred/binary_metrics.hpp>
#include <bboxpred/prediction.hpp>

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <iterator>
#include <limits>
#include <map>
#include <optional>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

BBOXPRED_WARNINGS_PUSH

namespace bboxpred {

namespace detail {

struct AccumulatorCodec;  // metrics_state.hpp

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

namespace detail {

/// Sums of per-sample values for one group of tracks (all of them, or one batch).
struct MetricSums {
  std::int64_t samples = 0;
  std::int64_t attributeSamples = 0;
  std::int64_t crossingSamples = 0;
  std::int64_t degenerate = 0, degeneratePredicted = 0, degenerateTruth = 0;
  std::vector<CompensatedSum> displacement;    // [t]
  std::vector<CompensatedSum> iou;             // [t]
  std::vector<CompensatedSum> sizeError;       // [3 t + axis]
  std::vector<std::int64_t> confusion;         // [9 t + 3 target + predicted]
  std::vector<std::int64_t> stateConfusion;    // [4 t + 2 target + predicted]
  std::int64_t intentionConfusion[4] = {0, 0, 0, 0};  // [2 label + predicted]
  // Each crossing track's last P(crossing) and label, for the binary metrics: kept with
  // its group, so that a batch-mean's dropped partial batch drops them too.
  std::vector<double> scores, labels;

  explicit MetricSums(Eigen::Index horizon = 0) { resize(horizon); }
  void resize(Eigen::Index horizon) {
    const auto t = static_cast<std::size_t>(horizon);
    displacement.assign(t, {});
    iou.assign(t, {});
    sizeError.assign(3 * t, {});
    confusion.assign(9 * t, 0);
    stateConfusion.assign(4 * t, 0);
  }
  void add(const MetricSums& o) {
    samples += o.samples;
    attributeSamples += o.attributeSamples;
    crossingSamples += o.crossingSamples;
    degenerate += o.degenerate;
    degeneratePredicted += o.degeneratePredicted;
    degenerateTruth += o.degenerateTruth;
    for (std::size_t i = 0; i < displacement.size(); ++i) displacement[i].add(o.displacement[i]);
    for (std::size_t i = 0; i < iou.size(); ++i) iou[i].add(o.iou[i]);
    for (std::size_t i = 0; i < sizeError.size(); ++i) sizeError[i].add(o.sizeError[i]);
    for (std::size_t i = 0; i < confusion.size(); ++i) confusion[i] += o.confusion[i];
    for (std::size_t i = 0; i < stateConfusion.size(); ++i) stateConfusion[i] += o.stateConfusion[i];
    for (int i = 0; i < 4; ++i) intentionConfusion[i] += o.intentionConfusion[i];
    scores.insert(scores.end(), o.scores.begin(), o.scores.end());
    labels.insert(labels.end(), o.labels.begin(), o.labels.end());
  }
};

/// The per-pair operations of boxes of dimension D: 6 (3D, iou.hpp's centerDistance3,
/// iou3) or 4 (2D, centerDistance2, iou2). Sizes are the entries D/2 .. D-1.
template <int D>
struct BoxOps;

template <>
struct BoxOps<6> {
  static constexpr int kSizeAxes = 3;
  template <typename A, typename B>
  static auto distance(const Eigen::MatrixBase<A>& a, const Eigen::MatrixBase<B>& b) { return centerDistance3(a, b); }
  template <typename A, typename B>
  static auto iou(const Eigen::MatrixBase<A>& a, const Eigen::MatrixBase<B>& b) { return iou3(a, b); }
  template <typename A>
  static bool degenerate(const Eigen::MatrixBase<A>& a) { return isDegenerateBox3(a); }
};

template <>
struct BoxOps<4> {
  static constexpr int kSizeAxes = 2;
  template <typename A, typename B>
  static auto distance(const Eigen::MatrixBase<A>& a, const Eigen::MatrixBase<B>& b) { return centerDistance2(a, b); }
  template <typename A, typename B>
  static auto iou(const Eigen::MatrixBase<A>& a, const Eigen::MatrixBase<B>& b) { return iou2(a, b); }
  template <typename A>
  static bool degenerate(const Eigen::MatrixBase<A>& a) { return isDegenerateBox2(a); }
};

inline std::string boxDimName(Eigen::Index d) {
  return std::to_string(d) + (d == 4 ? " (2D boxes x, y, w, h)" : d == 6 ? " (3D boxes x, y, z, w, h, d)" : "");
}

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

/// Checks predicted and ground-truth box batches of the same dimension (4 or 6 rows)
/// and shape; returns the dimension.
template <typename DP, typename DT>
int checkBoxPair(const Eigen::MatrixBase<DP>& pred, const Eigen::MatrixBase<DT>& truth, Eigen::Index horizon) {
  for (const auto& [rows, what] : {std::make_pair(pred.rows(), "predicted boxes"),
                                   std::make_pair(truth.rows(), "ground-truth boxes")})
    if (rows != 4 && rows != 6)
      throw Error(std::string(what) + ": expected 6 rows (3D boxes x, y, z, w, h, d) or 4 (2D boxes x, y, w, h), got " +
                  std::to_string(rows));
  if (pred.rows() != truth.rows())
    throw Error("predicted boxes have dimension " + boxDimName(pred.rows()) + " but ground-truth boxes " +
                boxDimName(truth.rows()));
  checkBatchShape(pred, pred.rows(), horizon, "predicted boxes");
  checkBatchShape(truth, truth.rows(), horizon, "ground-truth boxes");
  if (pred.cols() != truth.cols())
    throw Error("predicted and ground-truth boxes differ in size: " + std::to_string(pred.cols()) + " vs " +
                std::to_string(truth.cols()) + " columns");
  return static_cast<int>(pred.rows());
}

/// True when the centre distance and the size errors of two finite boxes of dimension
/// D are finite (false only for coordinates near the scalar type's range).
template <int D, typename DP, typename DT>
bool finitePair(const Eigen::MatrixBase<DP>& p, const Eigen::MatrixBase<DT>& g) {
  using Scalar = typename DP::Scalar;
  // Below a quarter of sqrt(max) no difference, square or sum of squares overflows.
  static const Scalar safe = std::sqrt(std::numeric_limits<Scalar>::max()) / 4;
  if (p.cwiseAbs().maxCoeff() < safe && g.cwiseAbs().maxCoeff() < safe) return true;
  if (!std::isfinite(BoxOps<D>::distance(p, g))) return false;
  for (int a = D / 2; a < D; ++a)
    if (!std::isfinite(p(a) - g(a))) return false;
  return true;
}

/// Entry i of a row or column vector expression, as double.
template <typename Derived>
double vectorEntry(const Eigen::MatrixBase<Derived>& v, Eigen::Index i) {
  return static_cast<double>(v.rows() == 1 ? v(0, i) : v(i, 0));
}

/// Throws unless v is a 1 x size row (or size x 1 column) vector.
template <typename Derived>
void checkVectorShape(const Eigen::MatrixBase<Derived>& v, Eigen::Index size, const char* what) {
  if (v.size() == size && (size == 0 || v.rows() == 1 || v.cols() == 1)) return;
  throw Error(std::string(what) + ": expected 1 x " + std::to_string(size) + " values, got " +
              std::to_string(v.rows()) + " x " + std::to_string(v.cols()));
}

/// A value in a message, all its digits ("0.5", "1.0000000000000002", "nan").
inline std::string numberText(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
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
/// f(BoxOps<D>(), p, g) with D the boxes' dimension (4 or 6).
template <typename DP, typename DT, typename F>
double meanOverPairs(const Eigen::MatrixBase<DP>& pred, const Eigen::MatrixBase<DT>& truth,
                     Eigen::Index horizon, bool finalOnly, F f) {
  const int dim = checkBoxPair(pred, truth, horizon);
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
      const double v = static_cast<double>(dim == 4 ? f(BoxOps<4>(), pred.col(c), truth.col(c))
                                                    : f(BoxOps<6>(), pred.col(c), truth.col(c)));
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

namespace detail {

/// The box figures of Metrics from the sums of s.samples tracks of T steps (> 0).
inline void finalizeBoxes(Metrics& m, const MetricSums& s, Eigen::Index T) {
  const double n = static_cast<double>(s.samples);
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
}

/// The attribute task's accuracies and confusions, when s holds attribute tracks.
inline void finalizeAttributes(Metrics& m, const MetricSums& s, Eigen::Index T) {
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
}

/// The 2D task's crossing state and intention figures, when s holds crossing tracks.
inline void finalizeCrossing(Metrics& m, const MetricSums& s, Eigen::Index T) {
  m.crossingCount = s.crossingSamples;
  m.perStepStateAccuracy = Eigen::VectorXd::Zero(T);
  if (s.crossingSamples > 0) {
    const double nc = static_cast<double>(s.crossingSamples);
    for (Eigen::Index t = 0; t < T; ++t) {
      std::int64_t ct = 0;
      for (int i = 0; i < 2; ++i)
        for (int j = 0; j < 2; ++j) {
          const std::int64_t c = s.stateConfusion[4 * static_cast<std::size_t>(t) + 2 * i + j];
          m.stateConfusion(i, j) += static_cast<Eigen::Index>(c);
          if (i == j) ct += c;
        }
      m.perStepStateAccuracy(t) = static_cast<double>(ct) / nc;
    }
    const auto& c = m.stateConfusion;
    const Eigen::Index tp = c(1, 1), fp = c(0, 1), fn = c(1, 0), tn = c(0, 0);
    m.stateAccuracy = static_cast<double>(tp + tn) / (nc * static_cast<double>(T));
    // sklearn's recall_score / precision_score (average='binary', zero_division=1).
    m.stateRecall = tp + fn == 0 ? 1.0 : static_cast<double>(tp) / static_cast<double>(tp + fn);
    m.statePrecision = tp + fp == 0 ? 1.0 : static_cast<double>(tp) / static_cast<double>(tp + fp);
    for (int i = 0; i < 2; ++i)
      for (int j = 0; j < 2; ++j) m.intentionConfusion(i, j) = static_cast<Eigen::Index>(s.intentionConfusion[2 * i + j]);
    m.intentionAccuracy =
        static_cast<double>(m.intentionConfusion(0, 0) + m.intentionConfusion(1, 1)) / nc;
  }
}

}  // namespace detail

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
      addImpl(predicted, truth, none(), none(), none(), none(), none(), firstSample);
    });
  }

  /// Adds boxes and 3 x (n * horizon) attribute probabilities (predicted) and targets
  /// (one-hot or probabilities; the argmax is the class).
  template <typename DP, typename DT, typename DPA, typename DTA>
  void add(const Eigen::MatrixBase<DP>& predicted, const Eigen::MatrixBase<DT>& truth,
           const Eigen::MatrixBase<DPA>& predictedAttributes,
           const Eigen::MatrixBase<DTA>& truthAttributes, Eigen::Index firstSample = -1) {
    detail::asError("MetricsAccumulator::add", [&] {
      addImpl(predicted, truth, &predictedAttributes.derived(), &truthAttributes.derived(), none(), none(),
              none(), firstSample);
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
      addImpl(predicted, truth, none(), none(), &predictedCrossing.derived(), &truthCrossing.derived(),
              &labels.derived(), firstSample);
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
  static constexpr const TrackBatch<Scalar>* none() { return nullptr; }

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
    // Checked before anything changes, so that a throw leaves this accumulator as it was.
    if (options_.aggregation == Aggregation::BatchMean) {
      auto ranges = ranges_;
      for (const auto& r : other.ranges_) insertRange(ranges, r.first, r.second);
      std::map<Eigen::Index, detail::MetricSums> open = open_;
      detail::MetricSums sums = sums_;
      sums.add(other.sums_);
      for (const auto& kv : other.open_) {
        auto it = open.find(kv.first);
        if (it == open.end()) it = open.emplace(kv.first, detail::MetricSums(horizon_)).first;
        it->second.add(kv.second);
        closeIfComplete(open, sums, it);
      }
      ranges_ = std::move(ranges);
      open_ = std::move(open);
      sums_ = std::move(sums);
    } else {
      sums_.add(other.sums_);
    }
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
    detail::finalizeBoxes(m, sums_, horizon_);
    detail::finalizeAttributes(m, sums_, horizon_);
    detail::finalizeCrossing(m, sums_, horizon_);
    const auto& scores = sums_.scores;
    if (!scores.empty())
      m.intentionScores = binaryMetrics(Eigen::Map<const Eigen::VectorXd>(scores.data(), Eigen::Index(scores.size())),
                                        Eigen::Map<const Eigen::VectorXd>(sums_.labels.data(), Eigen::Index(scores.size())),
                                        options_.crossingThreshold);
    return m;
  }

  template <typename DP, typename DT, typename DPA, typename DTA, typename DPC, typename DTC, typename DL>
  void addImpl(const Eigen::MatrixBase<DP>& pred, const Eigen::MatrixBase<DT>& truth,
               const DPA* predAttr, const DTA* truthAttr, const DPC* predCross, const DTC* truthCross,
               const DL* labels, Eigen::Index firstSample) {
    static_assert(std::is_same<typename DP::Scalar, Scalar>::value &&
                      std::is_same<typename DT::Scalar, Scalar>::value,
                  "boxes must have the accumulator's scalar type");
    const Eigen::Index T = horizon_;
    const int D = detail::checkBoxPair(pred, truth, T);
    if (dim_ != 0 && D != dim_)
      throw Error("boxes of dimension " + detail::boxDimName(D) + " in an accumulator of dimension " +
                  detail::boxDimName(dim_));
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
    const bool crossing = predCross != nullptr;
    if (crossing) {
      detail::checkBatchShape(*predCross, 2, T, "predicted crossing probabilities");
      if (predCross->cols() != pred.cols())
        throw Error("predicted crossing probabilities must have one column per box (" + std::to_string(pred.cols()) +
                    "), got " + std::to_string(predCross->cols()));
      detail::checkVectorShape(*truthCross, pred.cols(), "crossing targets (one state per track and step)");
      detail::checkVectorShape(*labels, n, "intention labels (one per track)");
    }
    const Eigen::Index first = firstSample >= 0 ? firstSample : next_;
    if (first > Eigen::NumTraits<Eigen::Index>::highest() - n)
      throw Error("firstSample = " + std::to_string(first) + ": the batch's " + std::to_string(n) +
                  " tracks would number past the largest index");
    // Validate everything before touching the sums, so that a throw leaves the
    // accumulator unchanged.
    checkValues(D, pred, truth, attrs ? predAttr : nullptr, attrs ? truthAttr : nullptr, predCross, truthCross, labels,
                first);
    if (n == 0) return;
    // Nothing below throws but std::bad_alloc (a new batch's sums), which leaves the
    // sums of earlier batches intact; the indices are recorded first.
    if (options_.aggregation == Aggregation::BatchMean) insertRange(ranges_, first, first + n);
    dim_ = D;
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
      for (; k < end; ++k) {
        if (D == 4) accumulateTrack<4>(*s, pred, truth, k);
        else accumulateTrack<6>(*s, pred, truth, k);
        if (attrs) accumulateAttributes(*s, *predAttr, *truthAttr, k);
        if (crossing) {
          accumulateCrossing(*s, *predCross, *truthCross, *labels, k);
          s->scores.push_back(double((*predCross)(1, k * T + T - 1)));
          s->labels.push_back(detail::vectorEntry(*labels, k) == 1.0 ? 1.0 : 0.0);
        }
      }
      if (batched) closeIfComplete(open_, sums_, it);
    }
  }

  // Every box finite (and their distances and size errors), every probability finite,
  // every crossing target and label 0 or 1: an Error naming the track and step.
  template <typename DP, typename DT, typename DPA, typename DTA, typename DPC, typename DTC, typename DL>
  void checkValues(int D, const Eigen::MatrixBase<DP>& pred, const Eigen::MatrixBase<DT>& truth, const DPA* predAttr,
                   const DTA* truthAttr, const DPC* predCross, const DTC* truthCross, const DL* labels,
                   Eigen::Index first) const {
    const Eigen::Index T = horizon_, n = pred.cols() / T;
    const bool attrs = predAttr != nullptr, crossing = predCross != nullptr;
    for (Eigen::Index k = 0; k < n; ++k) {
      for (Eigen::Index t = 0; t < T; ++t) {
        const Eigen::Index c = k * T + t;
        if (detail::firstNonFinite(pred.col(c)) >= 0)
          throw Error("non-finite value in the predicted box of " +
                      detail::trackStep(first + k, t));
        if (detail::firstNonFinite(truth.col(c)) >= 0)
          throw Error("non-finite value in the ground-truth box of " +
                      detail::trackStep(first + k, t));
        if (!(D == 4 ? detail::finitePair<4>(pred.col(c), truth.col(c))
                     : detail::finitePair<6>(pred.col(c), truth.col(c))))
          throw Error("the distance or size error of " + detail::trackStep(first + k, t) +
                      " overflows: coordinates too large");
        if (attrs) {
          if (detail::firstNonFinite(predAttr->col(c)) >= 0)
            throw Error("non-finite predicted attribute probability at " +
                        detail::trackStep(first + k, t));
          if (detail::firstNonFinite(truthAttr->col(c)) >= 0)
            throw Error("non-finite target attribute at " + detail::trackStep(first + k, t));
        }
        if (crossing) {
          if (detail::firstNonFinite(predCross->col(c)) >= 0)
            throw Error("non-finite predicted crossing probability at " + detail::trackStep(first + k, t));
          const double v = detail::vectorEntry(*truthCross, c);
          if (v != 0.0 && v != 1.0)
            throw Error("crossing target " + detail::numberText(v) + " at " + detail::trackStep(first + k, t) +
                        ": must be 0 (not crossing) or 1 (crossing)");
        }
      }
      if (crossing) {
        const double v = detail::vectorEntry(*labels, k);
        if (v != 0.0 && v != 1.0)
          throw Error("intention label " + detail::numberText(v) + " of track " + std::to_string(first + k) +
                      " (0-based): must be 0 (not crossing) or 1 (crossing)");
      }
    }
  }

  template <int D, typename DP, typename DT>
  void accumulateTrack(detail::MetricSums& s, const Eigen::MatrixBase<DP>& pred,
                       const Eigen::MatrixBase<DT>& truth, Eigen::Index k) const {
    using Ops = detail::BoxOps<D>;
    const Eigen::Index T = horizon_;
    for (Eigen::Index t = 0; t < T; ++t) {
      const Eigen::Index c = k * T + t;
      const auto p = pred.col(c);
      const auto g = truth.col(c);
      const auto ut = static_cast<std::size_t>(t);
      s.displacement[ut].add(static_cast<double>(Ops::distance(p, g)));
      const bool dp = Ops::degenerate(p), dg = Ops::degenerate(g);
      s.degeneratePredicted += dp;
      s.degenerateTruth += dg;
      s.degenerate += (dp || dg);
      s.iou[ut].add(static_cast<double>(Ops::iou(p, g)));
      for (int a = 0; a < Ops::kSizeAxes; ++a)
        s.sizeError[3 * ut + a].add(static_cast<double>(std::abs(p(D / 2 + a) - g(D / 2 + a))));
    }
    ++s.samples;
  }

  template <typename DPA, typename DTA>
  void accumulateAttributes(detail::MetricSums& s, const DPA& predAttr, const DTA& truthAttr,
                            Eigen::Index k) const {
    const Eigen::Index T = horizon_;
    for (Eigen::Index t = 0; t < T; ++t) {
      const Eigen::Index c = k * T + t;
      const int target = detail::argmax3(truthAttr.col(c));
      const int predicted = detail::argmax3(predAttr.col(c));
      ++s.confusion[9 * static_cast<std::size_t>(t) + 3 * target + predicted];
    }
    ++s.attributeSamples;
  }

  template <typename DPC, typename DTC, typename DL>
  void accumulateCrossing(detail::MetricSums& s, const DPC& predCross, const DTC& truthCross, const DL& labels,
                          Eigen::Index k) const {
    const Eigen::Index T = horizon_;
    int intention = 0;
    for (Eigen::Index t = 0; t < T; ++t) {
      const Eigen::Index c = k * T + t;
      // At 0.5 the argmax over (not crossing, crossing), the first on a tie (numpy / torch).
      const int predicted = crossingState(predCross.col(c), options_.crossingThreshold);
      const int target = detail::vectorEntry(truthCross, c) == 1.0 ? 1 : 0;
      ++s.stateConfusion[4 * static_cast<std::size_t>(t) + 2 * target + predicted];
      intention = predicted;  // the last step's
    }
    const int label = detail::vectorEntry(labels, k) == 1.0 ? 1 : 0;
    ++s.intentionConfusion[2 * label + intention];
    ++s.crossingSamples;
  }

  void closeIfComplete(std::map<Eigen::Index, detail::MetricSums>& open, detail::MetricSums& sums,
                       typename std::map<Eigen::Index, detail::MetricSums>::iterator it) const {
    if (it->second.samples > options_.batchSize)
      throw Error("batch-mean aggregation: batch " + std::to_string(it->first) + " has " +
                  std::to_string(it->second.samples) + " tracks, more than the batch size");
    if (it->second.samples == options_.batchSize) {
      sums.add(it->second);
      open.erase(it);
    }
  }

  /// Records the sample indices [b, e) in `ranges`; throws if any was already recorded.
  static void insertRange(std::vector<std::pair<Eigen::Index, Eigen::Index>>& ranges, Eigen::Index b,
                          Eigen::Index e) {
    auto pos = std::lower_bound(ranges.begin(), ranges.end(), std::make_pair(b, e));
    if ((pos != ranges.end() && pos->first < e) ||
        (pos != ranges.begin() && std::prev(pos)->second > b))
      throw Error("batch-mean aggregation: sample indices " + std::to_string(b) + " .. " +
                  std::to_string(e - 1) + " were already added");
    pos = ranges.insert(pos, {b, e});
    // Coalesce with the neighbours.
    if (pos != ranges.begin() && std::prev(pos)->second == pos->first) {
      std::prev(pos)->second = pos->second;
      pos = std::prev(ranges.erase(pos));
    }
    if (std::next(pos) != ranges.end() && std::next(pos)->first == pos->second) {
      pos->second = std::next(pos)->second;
      ranges.erase(std::next(pos));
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
