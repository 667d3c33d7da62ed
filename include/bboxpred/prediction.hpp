// bboxpred — the batch layout shared by the model, the baselines and the metrics.
#pragma once

#include <bboxpred/error.hpp>

#include <Eigen/Core>

#include <string>

namespace bboxpred {

/// A batch of N box tracks of T steps each is a D x (N * T) matrix, pedestrian-major:
/// column n * T + t is pedestrian n at step t, so `m.middleCols(n * T, T)` is one
/// track. D = 6 for 3D boxes (x, y, z, w, h, d), metres, camera frame; D = 4 for 2D
/// boxes (x, y, w, h), centre and size in pixels of the image.
template <typename Scalar>
using TrackBatch = Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic>;

/// The crossing state of one (not crossing, crossing) pair: 1 when P(crossing) exceeds
/// `threshold`. At 0.5 it is the argmax itself, p1 > p0 (the same when the pair sums to
/// 1, and the public code's rule when it does not quite).
template <typename Pair>
int crossingState(const Pair& p, double threshold) {
  if (threshold == 0.5) return p(1) > p(0) ? 1 : 0;
  return double(p(1)) > threshold ? 1 : 0;
}

/// What a predictor returns for N pedestrians and a horizon of T_pred steps.
template <typename Scalar>
struct Prediction {
  /// D x (N * T_pred) absolute future boxes, pedestrian-major.
  TrackBatch<Scalar> boxes;
  /// 3 x (N * T_pred) probabilities of (standing, moving, sitting_lying_down), or
  /// empty when the predictor has no attribute head.
  TrackBatch<Scalar> attributes;
  /// 2 x (N * T_pred) probabilities of (not crossing, crossing) per future step, the
  /// 2D task's crossing head, or empty.
  TrackBatch<Scalar> crossing;
  /// D x (N * T_pred) standard deviations of the boxes' coordinates (uncertainty.hpp),
  /// from a model whose file carries "uncertainty", for horizons up to its fitted
  /// steps; else empty. PVLSTM::predict into a PredictionRef does not give it.
  TrackBatch<Scalar> std;

  /// The crossing intention of pedestrian n of a prediction of `horizon` steps: 1
  /// (crossing) when P(crossing) at its last step exceeds `threshold` (the model's
  /// config().crossingThreshold); at 0.5, the most probable state (0 on a tie, as
  /// torch.argmax). Throws Error without `crossing` (a 3D prediction), or for n or
  /// horizon outside it.
  int intention(Eigen::Index n, Eigen::Index horizon, double threshold = 0.5) const {
    // n < cols / horizon, not (n + 1) * horizon <= cols: that product can wrap.
    if (crossing.rows() != 2 || horizon < 1 || n < 0 || n >= crossing.cols() / horizon)
      throw Error("Prediction::intention: no crossing probabilities for pedestrian " + std::to_string(n) +
                  " of horizon " + std::to_string(horizon) + " (" + std::to_string(crossing.cols()) + " columns)");
    return crossingState(crossing.col(n * horizon + horizon - 1), threshold);
  }
};

/// A Prediction's three blocks in the caller's memory, for PVLSTM::predict into
/// preallocated storage (the Tracker's): each must have the shape predict() would give
/// it (boxes D x N * T_pred; attributes 3 x N * T_pred or 0 columns; crossing 2 x
/// N * T_pred or 0 columns), and nothing is resized.
template <typename Scalar>
struct PredictionRef {
  Eigen::Ref<TrackBatch<Scalar>> boxes, attributes, crossing;
};

/// Attribute classes in the order of the attribute head's outputs and of the
/// public CSV's one-hot `label` columns.
enum class Attribute : int { Standing = 0, Moving = 1, SittingLyingDown = 2 };

inline const char* attributeName(Attribute a) {
  switch (a) {
    case Attribute::Standing: return "standing";
    case Attribute::Moving: return "moving";
    case Attribute::SittingLyingDown: return "sitting_lying_down";
  }
  return "?";
}

}  // namespace bboxpred
