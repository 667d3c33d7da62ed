// bboxpred — the batch layout shared by the model, the baselines and the metrics.
#pragma once

#include <Eigen/Core>

namespace bboxpred {

/// A batch of N box tracks of T steps each is a D x (N * T) matrix, pedestrian-major:
/// column n * T + t is pedestrian n at step t, so `m.middleCols(n * T, T)` is one
/// track. D = 6 for 3D boxes (x, y, z, w, h, d), metres, camera frame.
template <typename Scalar>
using TrackBatch = Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic>;

/// What a predictor returns for N pedestrians and a horizon of T_pred steps.
template <typename Scalar>
struct Prediction {
  /// 6 x (N * T_pred) absolute future boxes, pedestrian-major.
  TrackBatch<Scalar> boxes;
  /// 3 x (N * T_pred) probabilities of (standing, moving, sitting_lying_down), or
  /// empty when the predictor has no attribute head.
  TrackBatch<Scalar> attributes;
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
