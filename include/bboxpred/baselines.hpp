// bboxpred — the non-learned baselines: Zero-Vel (the paper's) and constant velocity.
//
// Both take a 6 x (N * observe) batch of observed boxes (x, y, z, w, h, d), metres,
// camera frame, pedestrian-major (prediction.hpp), and write 6 x (N * horizon) absolute
// future boxes; future step 0 is the frame after the last observed one.
#pragma once

#include <bboxpred/detail/warnings.hpp>
#include <bboxpred/error.hpp>
#include <bboxpred/limits.hpp>
#include <bboxpred/prediction.hpp>

#include <Eigen/Core>

#include <algorithm>
#include <string>

BBOXPRED_WARNINGS_PUSH

namespace bboxpred {

namespace detail {

inline void checkBaselineShapes(Eigen::Index rows, Eigen::Index cols, Eigen::Index observe,
                                Eigen::Index horizon, Eigen::Index outRows, Eigen::Index outCols,
                                const char* who) {
  const std::string w(who);
  if (rows != 6) throw Error(w + ": observed boxes must have 6 rows, got " + std::to_string(rows));
  if (observe < 1) throw Error(w + ": observe must be >= 1");
  if (horizon < 1) throw Error(w + ": horizon must be >= 1");
  if (cols % observe != 0)
    throw Error(w + ": " + std::to_string(cols) + " observed columns are not a multiple of observe " +
                std::to_string(observe));
  const Eigen::Index n = cols / observe;
  if (outRows != 6 || outCols != n * horizon)
    throw Error(w + ": output must be 6 x " + std::to_string(n * horizon) + ", got " +
                std::to_string(outRows) + " x " + std::to_string(outCols));
}

/// Clamps x and y of every column to [-limit, limit] (the public code's 3D clamp).
template <typename Scalar>
void clampXY(Eigen::Ref<TrackBatch<Scalar>> boxes, Scalar limit) {
  boxes.template topRows<2>() = boxes.template topRows<2>().cwiseMax(-limit).cwiseMin(limit);
}

/// The allocating predict() shared by the baselines: the model's convenience form.
template <typename Derived, typename Scalar>
struct Baseline {
  /// The future boxes of every track; no attributes.
  Prediction<Scalar> predict(const TrackBatch<Scalar>& observed, Eigen::Index observe,
                             Eigen::Index horizon) const {
    Prediction<Scalar> p;
    if (observe < 1) throw Error("baseline predict: observe must be >= 1");
    detail::checkLimit("baseline predict: horizon", horizon, Limits().maxSteps, "maxSteps");
    asError("baseline predict", [&] { p.boxes.resize(6, observed.cols() / observe * horizon); });
    static_cast<const Derived&>(*this).predict(observed, observe, horizon, p.boxes);
    return p;
  }
};

}  // namespace detail

/// Zero-Vel: every future box equals the last observed box (paper, Sec. 4.3).
template <typename Scalar_>
class ZeroVelocity : public detail::Baseline<ZeroVelocity<Scalar_>, Scalar_> {
 public:
  using Scalar = Scalar_;

  struct Options {
    /// Clamp predicted x and y to [-clampLimit, clampLimit] m as the public model does.
    bool clampXY = false;
    Scalar clampLimit = Scalar(100);
  };

  ZeroVelocity() = default;
  explicit ZeroVelocity(Options options) : options_(options) {}
  const Options& options() const { return options_; }

  /// Allocation-free: writes into `boxes`, 6 x (N * horizon).
  void predict(const Eigen::Ref<const TrackBatch<Scalar>>& observed, Eigen::Index observe,
               Eigen::Index horizon, Eigen::Ref<TrackBatch<Scalar>> boxes) const {
    detail::checkBaselineShapes(observed.rows(), observed.cols(), observe, horizon, boxes.rows(),
                                boxes.cols(), "ZeroVelocity::predict");
    const Eigen::Index n = observed.cols() / observe;
    for (Eigen::Index k = 0; k < n; ++k)
      boxes.middleCols(k * horizon, horizon).colwise() = observed.col(k * observe + observe - 1);
    if (options_.clampXY) detail::clampXY<Scalar>(boxes, options_.clampLimit);
  }

  using detail::Baseline<ZeroVelocity<Scalar_>, Scalar_>::predict;

 private:
  Options options_;
};

/// Constant velocity: the centre moves on with the last observed velocity, or with the
/// mean of the last `window` velocities, (p_{T-1} - p_{T-1-window}) / window, per frame.
/// The size is kept from the last observed box unless `extrapolateSize` is set, in
/// which case (w, h, d) are extrapolated too (they can then reach <= 0: the metrics
/// count such boxes as degenerate).
template <typename Scalar_>
class ConstantVelocity : public detail::Baseline<ConstantVelocity<Scalar_>, Scalar_> {
 public:
  using Scalar = Scalar_;

  struct Options {
    /// Velocities averaged, 1 .. observe - 1.
    Eigen::Index window = 1;
    bool extrapolateSize = false;
    bool clampXY = false;
    Scalar clampLimit = Scalar(100);
  };

  ConstantVelocity() = default;
  explicit ConstantVelocity(Options options) : options_(options) {
    if (options.window < 1) throw Error("ConstantVelocity: window must be >= 1");
  }
  const Options& options() const { return options_; }

  /// Allocation-free: writes into `boxes`, 6 x (N * horizon). Needs observe > window.
  void predict(const Eigen::Ref<const TrackBatch<Scalar>>& observed, Eigen::Index observe,
               Eigen::Index horizon, Eigen::Ref<TrackBatch<Scalar>> boxes) const {
    detail::checkBaselineShapes(observed.rows(), observed.cols(), observe, horizon, boxes.rows(),
                                boxes.cols(), "ConstantVelocity::predict");
    const Eigen::Index w = options_.window;
    if (observe <= w)
      throw Error("ConstantVelocity::predict: a window of " + std::to_string(w) +
                  " velocities needs at least " + std::to_string(w + 1) +
                  " observed steps, got " + std::to_string(observe));
    const Eigen::Index n = observed.cols() / observe;
    const int moving = options_.extrapolateSize ? 6 : 3;
    for (Eigen::Index k = 0; k < n; ++k) {
      const auto last = observed.col(k * observe + observe - 1);
      const auto earlier = observed.col(k * observe + observe - 1 - w);
      for (Eigen::Index t = 0; t < horizon; ++t) {
        const Scalar steps = Scalar(t + 1);
        for (int a = 0; a < 6; ++a) {
          const Scalar v = a < moving ? (last(a) - earlier(a)) / Scalar(w) : Scalar(0);
          boxes(a, k * horizon + t) = last(a) + steps * v;
        }
      }
    }
    if (options_.clampXY) detail::clampXY<Scalar>(boxes, options_.clampLimit);
  }

  using detail::Baseline<ConstantVelocity<Scalar_>, Scalar_>::predict;

 private:
  Options options_;
};

}  // namespace bboxpred

BBOXPRED_WARNINGS_POP
