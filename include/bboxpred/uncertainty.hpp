// bboxpred — calibrated per-track uncertainty: the standard deviation of each predicted
// box coordinate, σ[h, d] = a[h, d] + b[h, d] · speed, fitted on validation residuals by
// tools/calibrate_uncertainty.py and stored in the weights metadata "uncertainty"
// (docs/weights-format.md). speed is the track's observed speed: the norm of the
// difference of the box centres (x, y, z in 3D; x, y in 2D) of its last two observed
// steps, in the boxes' units (metres or pixels) per frame.
#pragma once

#include <bboxpred/detail/mode.hpp>
#include <bboxpred/error.hpp>
#include <bboxpred/limits.hpp>
#include <bboxpred/prediction.hpp>

#include <Eigen/Core>

#include <cmath>
#include <limits>
#include <string>

namespace bboxpred {

struct Uncertainty {
  /// D x H coefficients (D the box dimension, H the fitted steps): a > 0, b >= 0.
  Eigen::MatrixXd a, b;
  /// The distribution σ is the standard deviation of (e.g. "laplace"), as the file says.
  std::string distribution;

  Eigen::Index steps() const { return a.cols(); }
  Eigen::Index dim() const { return a.rows(); }
};

namespace detail {
/// The metadata value "uncertainty" (JSON text) of a file whose boxes are `boxDim` wide.
BBOXPRED_INLINE Uncertainty parseUncertainty(const std::string& text, const std::string& path, Eigen::Index boxDim,
                                             const Limits& limits);
}  // namespace detail

/// The observed speed of track k of `observed` (D x (n * observe)): see the top.
template <typename Derived>
double observedSpeed(const Eigen::MatrixBase<Derived>& observed, Eigen::Index observe, Eigen::Index k) {
  const Eigen::Index c = k * observe + observe - 1, axes = observed.rows() / 2;
  return (observed.col(c).head(axes) - observed.col(c - 1).head(axes)).template cast<double>().norm();
}

/// Writes σ of `horizon` steps for the n tracks of `observed` into `out` (D x
/// (n * horizon), pedestrian-major like Prediction::boxes). Needs observe >= 2 and
/// horizon <= u.steps(); allocates nothing.
template <typename Scalar, typename Derived>
void predictStd(const Uncertainty& u, const Eigen::MatrixBase<Derived>& observed, Eigen::Index observe,
                Eigen::Index horizon, Eigen::Ref<TrackBatch<Scalar>> out) {
  const Eigen::Index n = observe > 0 ? observed.cols() / observe : 0;
  if (observe < 2 || horizon > u.steps() || observed.rows() != u.dim() || out.rows() != u.dim() ||
      out.cols() != n * horizon)
    throw Error("predictStd: " + std::to_string(u.dim()) + " x " + std::to_string(u.steps()) +
                " coefficients for a batch of " + std::to_string(observed.rows()) + " x " + std::to_string(observed.cols()) +
                " boxes (observe " + std::to_string(observe) + ", horizon " + std::to_string(horizon) + ")");
  // Clamped to Scalar's range: a float of a larger double is undefined behaviour.
  const double top = double(std::numeric_limits<Scalar>::max());
  for (Eigen::Index k = 0; k < n; ++k) {
    const double speed = observedSpeed(observed, observe, k);
    for (Eigen::Index h = 0; h < horizon; ++h)
      for (Eigen::Index d = 0; d < u.dim(); ++d)
        out(d, k * horizon + h) = Scalar(std::fmin(u.a(d, h) + u.b(d, h) * speed, top));
  }
}

}  // namespace bboxpred

#ifndef BBOXPRED_COMPILED
#include <bboxpred/detail/uncertainty_impl.hpp>
#endif
