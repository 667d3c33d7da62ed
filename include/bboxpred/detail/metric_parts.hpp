// bboxpred — internals: the parts of a MetricsAccumulator batch. Each part (the boxes,
// the attribute task's probabilities, the 2D task's crossing figures) checks its
// shapes, validates its values (an Error naming the track and step), accumulates a
// track into MetricSums, and finalizes its figures of Metrics; the accumulator
// composes them. Included by metrics.hpp once Metrics is defined.
#pragma once

#include <bboxpred/binary_metrics.hpp>
#include <bboxpred/detail/metric_sums.hpp>
#include <bboxpred/error.hpp>
#include <bboxpred/prediction.hpp>

#include <Eigen/Core>

#include <cmath>
#include <cstdint>
#include <string>

namespace bboxpred {
namespace detail {

/// The boxes: centre distances, IoUs, size errors and degenerate boxes.
template <typename DP, typename DT>
struct BoxPart {
  const Eigen::MatrixBase<DP>& pred;
  const Eigen::MatrixBase<DT>& truth;
  Eigen::Index cols() const { return pred.cols(); }
  /// The shapes (checkBoxPair()); returns the box dimension, 4 or 6. `open` is the
  /// accumulator's dimension, 0 while open.
  int check(Eigen::Index T, int open) const {
    const int dim = checkBoxPair(pred, truth, T);
    if (open != 0 && dim != open)
      throw Error("boxes of dimension " + boxDimName(dim) + " in an accumulator of dimension " + boxDimName(open));
    return dim;
  }
  void validate(Eigen::Index T, Eigen::Index first) const {
    for (Eigen::Index c = 0; c < pred.cols(); ++c) {
      const auto where = [&] { return trackStep(first + c / T, c % T); };
      if (firstNonFinite(pred.col(c)) >= 0) throw Error("non-finite value in the predicted box of " + where());
      if (firstNonFinite(truth.col(c)) >= 0) throw Error("non-finite value in the ground-truth box of " + where());
      if (!(pred.rows() == 4 ? finitePair<4>(pred.col(c), truth.col(c)) : finitePair<6>(pred.col(c), truth.col(c))))
        throw Error("the distance or size error of " + where() + " overflows: coordinates too large");
    }
  }
  void accumulate(MetricSums& s, Eigen::Index T, Eigen::Index k) const {
    if (pred.rows() == 4) accumulateBoxes<4>(s, T, k);
    else accumulateBoxes<6>(s, T, k);
    ++s.samples;
  }
  template <int D>
  void accumulateBoxes(MetricSums& s, Eigen::Index T, Eigen::Index k) const {
    using Ops = BoxOps<D>;
    for (Eigen::Index t = 0; t < T; ++t) {
      const auto p = pred.col(k * T + t);
      const auto g = truth.col(k * T + t);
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
  }
};

/// The box figures of Metrics from the sums of s.samples tracks of T steps (> 0).
inline void finalizeBoxes(Metrics& m, const MetricSums& s, Eigen::Index T) {
  const double n = static_cast<double>(s.samples);
  m.count = s.samples;
  m.perStepDisplacement.resize(T);
  m.perStepIou.resize(T);
  m.perStepSizeError.resize(3, T);
  CompensatedSum disp, iou, size[3];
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
  if (!std::isfinite(m.ade) || !m.perStepDisplacement.allFinite() ||
      !std::isfinite(size[0].value() + size[1].value() + size[2].value()))
    throw Error("the metrics overflow: the distances or size errors sum beyond the range of double");
  m.aiou = iou.value() / pairs;
  m.fde = m.perStepDisplacement(T - 1);
  m.fiou = m.perStepIou(T - 1);
  for (int a = 0; a < 3; ++a) m.sizeError(a) = size[a].value() / pairs;
  m.degenerate = s.degenerate;
  m.degeneratePredicted = s.degeneratePredicted;
  m.degenerateTruth = s.degenerateTruth;
}

/// The attribute task: 3 x (n T) predicted probabilities and targets, whose argmax is
/// the class.
template <typename DPA, typename DTA>
struct AttributePart {
  const DPA& pred;
  const DTA& truth;

  void check(Eigen::Index T, Eigen::Index cols) const {
    checkBatchShape(pred, 3, T, "predicted attributes");
    checkBatchShape(truth, 3, T, "target attributes");
    if (pred.cols() != cols || truth.cols() != cols)
      throw Error("attributes must have one column per box (" + std::to_string(cols) + "), got " +
                  std::to_string(pred.cols()) + " predicted and " + std::to_string(truth.cols()) + " target columns");
  }
  void validate(Eigen::Index T, Eigen::Index first) const {
    for (Eigen::Index c = 0; c < pred.cols(); ++c) {
      if (firstNonFinite(pred.col(c)) >= 0)
        throw Error("non-finite predicted attribute probability at " + trackStep(first + c / T, c % T));
      if (firstNonFinite(truth.col(c)) >= 0)
        throw Error("non-finite target attribute at " + trackStep(first + c / T, c % T));
    }
  }
  void accumulate(MetricSums& s, Eigen::Index T, Eigen::Index k) const {
    for (Eigen::Index t = 0; t < T; ++t) {
      const Eigen::Index c = k * T + t;
      ++s.confusion[9 * static_cast<std::size_t>(t) + 3 * argmax3(truth.col(c)) + argmax3(pred.col(c))];
    }
    ++s.attributeSamples;
  }
};

/// The attribute task's accuracies and confusions, when s holds attribute tracks.
inline void finalizeAttributes(Metrics& m, const MetricSums& s, Eigen::Index T) {
  m.attributeCount = s.attributeSamples;
  m.perStepAccuracy = Eigen::VectorXd::Zero(T);
  if (s.attributeSamples == 0) return;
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

/// The 2D task: 2 x (n T) predicted (not crossing, crossing) probabilities, the true
/// state of each step and each track's intention label (0 or 1), and the threshold of
/// the predicted state (crossingState()).
template <typename DPC, typename DTC, typename DL>
struct CrossingPart {
  const DPC& pred;
  const DTC& truth;
  const DL& labels;
  double threshold;

  void check(Eigen::Index T, Eigen::Index cols) const {
    checkBatchShape(pred, 2, T, "predicted crossing probabilities");
    if (pred.cols() != cols)
      throw Error("predicted crossing probabilities must have one column per box (" + std::to_string(cols) +
                  "), got " + std::to_string(pred.cols()));
    checkVectorShape(truth, cols, "crossing targets (one state per track and step)");
    checkVectorShape(labels, cols / T, "intention labels (one per track)");
  }
  void validate(Eigen::Index T, Eigen::Index first) const {
    for (Eigen::Index c = 0; c < pred.cols(); ++c) {
      if (firstNonFinite(pred.col(c)) >= 0)
        throw Error("non-finite predicted crossing probability at " + trackStep(first + c / T, c % T));
      const double v = vectorEntry(truth, c);
      if (v != 0.0 && v != 1.0)
        throw Error("crossing target " + numberText(v) + " at " + trackStep(first + c / T, c % T) +
                    ": must be 0 (not crossing) or 1 (crossing)");
    }
    for (Eigen::Index k = 0; k < pred.cols() / T; ++k) {
      const double v = vectorEntry(labels, k);
      if (v != 0.0 && v != 1.0)
        throw Error("intention label " + numberText(v) + " of track " + std::to_string(first + k) +
                    " (0-based): must be 0 (not crossing) or 1 (crossing)");
    }
  }
  void accumulate(MetricSums& s, Eigen::Index T, Eigen::Index k) const {
    int intention = 0;
    for (Eigen::Index t = 0; t < T; ++t) {
      const Eigen::Index c = k * T + t;
      // At 0.5 the argmax over (not crossing, crossing), the first on a tie (numpy / torch).
      const int predicted = crossingState(pred.col(c), threshold);
      const int target = vectorEntry(truth, c) == 1.0 ? 1 : 0;
      ++s.stateConfusion[4 * static_cast<std::size_t>(t) + 2 * target + predicted];
      intention = predicted;  // the last step's
    }
    const int label = vectorEntry(labels, k) == 1.0 ? 1 : 0;
    ++s.intentionConfusion[2 * label + intention];
    ++s.crossingSamples;
    s.scores.push_back(double(pred(1, k * T + T - 1)));
    s.labels.push_back(label);
  }
};

/// The 2D task's crossing state and intention figures, when s holds crossing tracks.
inline void finalizeCrossing(Metrics& m, const MetricSums& s, Eigen::Index T, double threshold) {
  m.crossingCount = s.crossingSamples;
  m.perStepStateAccuracy = Eigen::VectorXd::Zero(T);
  if (s.crossingSamples == 0) return;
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
  m.intentionAccuracy = static_cast<double>(m.intentionConfusion(0, 0) + m.intentionConfusion(1, 1)) / nc;
  const Eigen::Index n = Eigen::Index(s.scores.size());
  if (n > 0)
    m.intentionScores = binaryMetrics(Eigen::Map<const Eigen::VectorXd>(s.scores.data(), n),
                                      Eigen::Map<const Eigen::VectorXd>(s.labels.data(), n), threshold);
}

}  // namespace detail
}  // namespace bboxpred
