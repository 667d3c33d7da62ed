// bboxpred — metrics of a binary decision from scores (the 2D task's crossing
// intention): ROC AUC, average precision, and the threshold metrics, with
// scikit-learn's definitions (docs/metrics.md).
#pragma once

#include <bboxpred/detail/warnings.hpp>
#include <bboxpred/error.hpp>

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numeric>
#include <optional>
#include <string>
#include <vector>

BBOXPRED_WARNINGS_PUSH

namespace bboxpred {

/// Binary metrics of N scores against labels in {0, 1}. A sample is predicted positive
/// when its score exceeds the threshold (score > threshold: 0.5 on P(crossing) is the
/// public code's argmax, a tie going to 0).
struct BinaryMetrics {
  /// roc_auc_score: the probability that a positive outscores a negative, a tie
  /// counting half (the trapezoidal ROC area). Undefined (empty) with one class only,
  /// where scikit-learn raises.
  std::optional<double> auc;
  /// average_precision_score: sum over the distinct scores, descending, of
  /// (R_k - R_{k-1}) P_k, no interpolation. Undefined (empty) without positives, where
  /// scikit-learn warns and returns 0.
  std::optional<double> averagePrecision;
  /// precision_score, recall_score, f1_score at the threshold, zero_division = 1.
  double precision = 0, recall = 0, f1 = 0;
  /// balanced_accuracy_score: the mean recall of the classes present in the labels.
  double balancedAccuracy = 0;
  double accuracy = 0;
  std::int64_t count = 0, positives = 0;
  std::int64_t truePositives = 0, falsePositives = 0, trueNegatives = 0, falseNegatives = 0;
};

namespace detail {

inline void checkBinaryInput(const double* scores, const double* labels, Eigen::Index n) {
  if (n == 0) throw Error("binaryMetrics: no samples");
  for (Eigen::Index i = 0; i < n; ++i) {
    if (!std::isfinite(scores[i])) throw Error("binaryMetrics: score " + std::to_string(i) + " is not finite");
    if (labels[i] != 0 && labels[i] != 1)
      throw Error("binaryMetrics: label " + std::to_string(i) + " is " + std::to_string(labels[i]) + ", not 0 or 1");
  }
}

// The samples' indices by score, descending (ties adjacent).
inline std::vector<Eigen::Index> byScore(const double* scores, Eigen::Index n) {
  std::vector<Eigen::Index> order(static_cast<std::size_t>(n));
  std::iota(order.begin(), order.end(), Eigen::Index(0));
  std::stable_sort(order.begin(), order.end(), [&](Eigen::Index a, Eigen::Index b) { return scores[a] > scores[b]; });
  return order;
}

// AUC and AP from one pass over the groups of equal scores, highest first.
inline void rankMetrics(const double* scores, const double* labels, Eigen::Index n, BinaryMetrics& m) {
  const auto order = byScore(scores, n);
  const double pos = double(m.positives), neg = double(n - m.positives);
  double tp = 0, fp = 0, area = 0, ap = 0;
  for (std::size_t i = 0; i < order.size();) {
    double gp = 0, gn = 0;
    std::size_t j = i;
    for (; j < order.size() && scores[order[j]] == scores[order[i]]; ++j) (labels[order[j]] == 1 ? gp : gn) += 1;
    area += gn * (tp + gp / 2);  // pairs a positive wins: those above the group, half the ties in it
    tp += gp;
    fp += gn;
    if (gp > 0) ap += gp / pos * (tp / (tp + fp));
    i = j;
  }
  if (pos > 0 && neg > 0) m.auc = area / (pos * neg);
  if (pos > 0) m.averagePrecision = ap;
}

}  // namespace detail

/// The metrics of `scores` (any real numbers, finite) against `labels` (0 or 1), N
/// each. Throws Error for no samples, a non-finite score or another label.
inline BinaryMetrics binaryMetrics(const Eigen::Ref<const Eigen::VectorXd>& scores,
                                   const Eigen::Ref<const Eigen::VectorXd>& labels, double threshold = 0.5) {
  if (scores.size() != labels.size())
    throw Error("binaryMetrics: " + std::to_string(scores.size()) + " scores but " + std::to_string(labels.size()) + " labels");
  if (!std::isfinite(threshold)) throw Error("binaryMetrics: the threshold is not finite");
  const Eigen::Index n = scores.size();
  detail::checkBinaryInput(scores.data(), labels.data(), n);
  BinaryMetrics m;
  m.count = n;
  for (Eigen::Index i = 0; i < n; ++i) {
    const bool truth = labels[i] == 1, predicted = scores[i] > threshold;
    m.positives += truth;
    m.truePositives += truth && predicted;
    m.falsePositives += !truth && predicted;
    m.trueNegatives += !truth && !predicted;
    m.falseNegatives += truth && !predicted;
  }
  const auto ratio = [](std::int64_t a, std::int64_t b) { return b ? double(a) / double(b) : 1.0; };  // zero_division=1
  m.precision = ratio(m.truePositives, m.truePositives + m.falsePositives);
  m.recall = ratio(m.truePositives, m.positives);
  const std::int64_t f1Den = 2 * m.truePositives + m.falsePositives + m.falseNegatives;
  m.f1 = f1Den ? 2.0 * double(m.truePositives) / double(f1Den) : 1.0;
  const std::int64_t negatives = n - m.positives;
  const double tnr = ratio(m.trueNegatives, negatives);
  m.balancedAccuracy = m.positives && negatives ? (m.recall + tnr) / 2 : m.positives ? m.recall : tnr;
  m.accuracy = double(m.truePositives + m.trueNegatives) / double(n);
  detail::rankMetrics(scores.data(), labels.data(), n, m);
  return m;
}

}  // namespace bboxpred

BBOXPRED_WARNINGS_POP
