// bboxpred — metrics of K-mode predictions (docs/metrics.md, "Multimodal metrics"):
// minADE_k, minFDE_k, the ADE of the min-FDE mode, the miss rates of nuScenes and
// Argoverse, brier-minFDE. Displacements are of the box centre: (x, y, z) in 3D,
// metres; (x, y) in 2D, pixels.
#pragma once

#include <bboxpred/detail/warnings.hpp>
#include <bboxpred/error.hpp>
#include <bboxpred/limits.hpp>
#include <bboxpred/prediction.hpp>

#include <Eigen/Core>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <numeric>
#include <optional>
#include <string>
#include <vector>

BBOXPRED_WARNINGS_PUSH

namespace bboxpred {

namespace detail {
struct AccumulatorCodec;  // metrics_state.hpp
}

struct MultimodalOptions {
  /// Modes scored: the k most probable (probabilities needed, 1 <= k <= K; ties keep
  /// the lower mode index); empty: all K.
  std::optional<Eigen::Index> k;
  /// Metres (3D) or pixels (2D); a displacement strictly above it misses.
  double missThreshold = 2.0;
};

/// Means over tracks; per-step curves (horizon entries) are the displacement at each
/// step of the min-ADE mode (mean: minAde) and of the min-FDE mode (mean: adeOfMinFde).
struct MultimodalMetrics {
  double minAde = 0, minFde = 0, adeOfMinFde = 0;
  double missRate = 0;     ///< nuScenes MissRateTopK: every mode has a step beyond the threshold
  double missRateFde = 0;  ///< Argoverse: the min FDE is beyond the threshold
  std::optional<double> brierMinFde;  ///< with probabilities: minFDE + (1 - p of that mode)^2
  std::int64_t count = 0;
  Eigen::Index modes = 0, horizon = 0;
  Eigen::VectorXd perStepMinAde, perStepMinFde;
};

/// A streaming, mergeable accumulator of multimodal metrics.
template <typename Scalar>
class MultimodalAccumulator {
 public:
  MultimodalAccumulator(Eigen::Index modes, Eigen::Index horizon, MultimodalOptions options = {})
      : K_(modes), T_(horizon), options_(options) {
    detail::checkLimit("MultimodalAccumulator: modes", modes, Limits().maxBatch, "maxBatch");
    detail::checkLimit("MultimodalAccumulator: horizon", horizon, Limits().maxSteps, "maxSteps");
    if (!(std::isfinite(options.missThreshold) && options.missThreshold >= 0))
      throw Error("multimodal metrics: miss_threshold must be finite and >= 0");
    if (options.k && (*options.k < 1 || *options.k > modes))
      throw Error("multimodal metrics: k = " + std::to_string(*options.k) + " outside 1 .. K = " + std::to_string(modes));
    minAdeStep_.assign(std::size_t(T_), 0);
    minFdeStep_.assign(std::size_t(T_), 0);
  }

  /// `pred`: D x (N * K * T), track-major then mode-major (column (n K + k) T + t);
  /// `truth`: D x (N * T); `probabilities`: K x N, or nullptr. D = 6 or 4.
  void add(const Eigen::Ref<const TrackBatch<Scalar>>& pred, const Eigen::Ref<const TrackBatch<Scalar>>& truth,
           const Eigen::Ref<const TrackBatch<Scalar>>* probabilities = nullptr);

  void merge(const MultimodalAccumulator& o) {
    // An accumulator without tracks yet (probabilities_ -1) takes the other's kind.
    if (o.K_ != K_ || o.T_ != T_ || o.options_.k != options_.k || o.options_.missThreshold != options_.missThreshold ||
        (o.probabilities_ >= 0 && probabilities_ >= 0 && o.probabilities_ != probabilities_))
      throw Error("MultimodalAccumulator::merge: modes, horizon, options or probabilities differ");
    if (o.dim_ != 0 && dim_ != 0 && o.dim_ != dim_)
      throw Error("MultimodalAccumulator::merge: boxes of " + std::to_string(dim_) + " and of " + std::to_string(o.dim_) +
                  " numbers (3D metres and 2D pixels do not average)");
    if (probabilities_ < 0) probabilities_ = o.probabilities_;
    if (dim_ == 0) dim_ = o.dim_;
    for (std::size_t i = 0; i < sums_.size(); ++i) sums_[i] += o.sums_[i];
    for (std::size_t t = 0; t < minAdeStep_.size(); ++t) minAdeStep_[t] += o.minAdeStep_[t], minFdeStep_[t] += o.minFdeStep_[t];
    count_ += o.count_;
  }

  /// Tracks added so far.
  std::int64_t count() const { return count_; }

  MultimodalMetrics finalize() const {
    if (count_ == 0) throw Error("multimodal metrics: no tracks");
    for (const double s : sums_)
      if (!std::isfinite(s))
        throw Error("multimodal metrics overflow: the distances sum beyond the range of double (coordinates too large)");
    const double n = double(count_);
    MultimodalMetrics m;
    m.minAde = sums_[0] / n, m.minFde = sums_[1] / n, m.adeOfMinFde = sums_[2] / n;
    m.missRate = sums_[3] / n, m.missRateFde = sums_[4] / n;
    if (probabilities_ == 1) m.brierMinFde = sums_[5] / n;
    m.count = count_, m.modes = K_, m.horizon = T_;
    m.perStepMinAde = Eigen::Map<const Eigen::VectorXd>(minAdeStep_.data(), T_) / n;
    m.perStepMinFde = Eigen::Map<const Eigen::VectorXd>(minFdeStep_.data(), T_) / n;
    return m;
  }

 private:
  friend struct detail::AccumulatorCodec;
  void check(const Eigen::Ref<const TrackBatch<Scalar>>& pred,
             const Eigen::Ref<const TrackBatch<Scalar>>& truth, const Eigen::Ref<const TrackBatch<Scalar>>* probs) const;
  void track(const Eigen::Ref<const TrackBatch<Scalar>>& pred, const Eigen::Ref<const TrackBatch<Scalar>>& truth,
             const Eigen::Ref<const TrackBatch<Scalar>>* probs, Eigen::Index n);

  Eigen::Index K_, T_;
  MultimodalOptions options_;
  int probabilities_ = -1;  // unknown until the first add: 1 with, 0 without
  int dim_ = 0;             // the box dimension, 6 or 4; 0 until the first add
  std::array<double, 6> sums_{};  // minADE, minFDE, ADE of min-FDE, miss, miss FDE, brier
  std::vector<double> minAdeStep_, minFdeStep_;
  std::int64_t count_ = 0;
  std::vector<Eigen::Index> order_;
  std::vector<double> dist_;  // K x T of the current track
};

template <typename Scalar>
void MultimodalAccumulator<Scalar>::add(const Eigen::Ref<const TrackBatch<Scalar>>& pred,
                                        const Eigen::Ref<const TrackBatch<Scalar>>& truth,
                                        const Eigen::Ref<const TrackBatch<Scalar>>* probabilities) {
  check(pred, truth, probabilities);
  const Eigen::Index n = truth.cols() / T_;
  if (n == 0) return;
  probabilities_ = probabilities ? 1 : 0;
  dim_ = int(truth.rows());
  detail::asError("multimodal metrics", [&] {
    order_.resize(std::size_t(K_));
    dist_.resize(std::size_t(K_ * T_));
  });
  for (Eigen::Index i = 0; i < n; ++i) track(pred, truth, probabilities, i);
  count_ += n;
}

template <typename Scalar>
void MultimodalAccumulator<Scalar>::check(const Eigen::Ref<const TrackBatch<Scalar>>& pred,
                                          const Eigen::Ref<const TrackBatch<Scalar>>& truth,
                                          const Eigen::Ref<const TrackBatch<Scalar>>* probs) const {
  const Eigen::Index D = truth.rows();
  if (D != 6 && D != 4) throw Error("multimodal metrics: boxes of 6 (3D) or 4 (2D) numbers, got " + std::to_string(D));
  if (pred.rows() != D) throw Error("multimodal metrics: predicted and true boxes differ in width");
  if (dim_ != 0 && D != dim_ && truth.cols() > 0)
    throw Error("multimodal metrics: boxes of " + std::to_string(D) + " numbers in an accumulator of " +
                std::to_string(dim_) + "-number boxes (3D metres and 2D pixels do not average)");
  if (truth.cols() % T_) throw Error("multimodal metrics: the true boxes are not tracks of the horizon");
  const Eigen::Index n = truth.cols() / T_;
  if (pred.cols() != n * K_ * T_)
    throw Error("multimodal metrics: " + std::to_string(pred.cols()) + " predicted boxes, expected N x K x T = " +
                std::to_string(n * K_ * T_));
  if (options_.k && *options_.k < K_ && !probs)
    throw Error("multimodal metrics: k = " + std::to_string(*options_.k) + " < K needs probabilities to rank the modes");
  if (probabilities_ >= 0 && n > 0 && probabilities_ != (probs ? 1 : 0))
    throw Error("multimodal metrics: probabilities given for some batches only");
  if (!pred.allFinite() || !truth.allFinite()) throw Error("multimodal metrics: a non-finite box");
  if (probs) {
    if (probs->rows() != K_ || probs->cols() != n)
      throw Error("multimodal metrics: probabilities must be K x N = " + std::to_string(K_) + " x " + std::to_string(n));
    for (Eigen::Index i = 0; i < probs->size(); ++i) {
      const double p = double(probs->data()[i]);
      if (!(p >= 0 && p <= 1))
        throw Error("multimodal metrics: track " + std::to_string(i / K_) + ", mode " + std::to_string(i % K_) +
                    ": probability outside [0, 1]");
    }
  }
}

template <typename Scalar>
void MultimodalAccumulator<Scalar>::track(const Eigen::Ref<const TrackBatch<Scalar>>& pred,
                                          const Eigen::Ref<const TrackBatch<Scalar>>& truth,
                                          const Eigen::Ref<const TrackBatch<Scalar>>* probs, Eigen::Index n) {
  const Eigen::Index centre = truth.rows() / 2;  // 3 in 3D, 2 in 2D
  std::iota(order_.begin(), order_.end(), Eigen::Index(0));
  Eigen::Index k = K_;
  if (probs) {
    const auto p = probs->col(n);
    std::stable_sort(order_.begin(), order_.end(), [&](Eigen::Index a, Eigen::Index b) { return p(a) > p(b); });
    if (options_.k) k = *options_.k;
  }
  Eigen::Index bestAde = order_[0], bestFde = order_[0];
  double minAde = INFINITY, minFde = INFINITY, missAll = 1;
  for (Eigen::Index j = 0; j < k; ++j) {
    const Eigen::Index m = order_[std::size_t(j)];
    double sum = 0, worst = 0;
    for (Eigen::Index t = 0; t < T_; ++t) {
      const auto d = (pred.col((n * K_ + m) * T_ + t).head(centre) - truth.col(n * T_ + t).head(centre))
                         .template cast<double>()
                         .norm();
      dist_[std::size_t(m * T_ + t)] = d;
      sum += d;
      worst = std::max(worst, d);
    }
    const double ade = sum / double(T_), fde = dist_[std::size_t(m * T_ + T_ - 1)];
    if (ade < minAde) minAde = ade, bestAde = m;  // strict: a tie keeps the earlier (more probable) mode
    if (fde < minFde) minFde = fde, bestFde = m;
    if (!(worst > options_.missThreshold)) missAll = 0;
  }
  double adeOfMinFde = 0;
  for (Eigen::Index t = 0; t < T_; ++t) {
    minAdeStep_[std::size_t(t)] += dist_[std::size_t(bestAde * T_ + t)];
    minFdeStep_[std::size_t(t)] += dist_[std::size_t(bestFde * T_ + t)];
    adeOfMinFde += dist_[std::size_t(bestFde * T_ + t)];
  }
  sums_[0] += minAde;
  sums_[1] += minFde;
  sums_[2] += adeOfMinFde / double(T_);
  sums_[3] += missAll;
  sums_[4] += minFde > options_.missThreshold ? 1 : 0;
  if (probs) {
    const double p = double((*probs)(bestFde, n));
    sums_[5] += minFde + (1 - p) * (1 - p);
  }
}

/// The metrics of one batch (an accumulator's add() then finalize()).
template <typename Scalar>
MultimodalMetrics multimodalMetrics(const Eigen::Ref<const TrackBatch<Scalar>>& pred,
                                    const Eigen::Ref<const TrackBatch<Scalar>>& truth, Eigen::Index modes,
                                    Eigen::Index horizon, const Eigen::Ref<const TrackBatch<Scalar>>* probabilities = nullptr,
                                    MultimodalOptions options = {}) {
  MultimodalAccumulator<Scalar> acc(modes, horizon, options);
  acc.add(pred, truth, probabilities);
  return acc.finalize();
}

}  // namespace bboxpred

BBOXPRED_WARNINGS_POP
