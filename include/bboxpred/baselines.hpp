// bboxpred — the non-learned baselines: Zero-Vel (the paper's) and constant velocity.
//
// Both take a D x (N * observe) batch of observed boxes, pedestrian-major
// (prediction.hpp): D = 6, (x, y, z, w, h, d) in metres, camera frame, or D = 4,
// (x, y, w, h) in image pixels; they write D x (N * horizon) absolute future boxes.
// Future step 0 is the frame after the last observed one.
#pragma once

#include <bboxpred/detail/warnings.hpp>
#include <bboxpred/error.hpp>
#include <bboxpred/limits.hpp>
#include <bboxpred/prediction.hpp>
#include <bboxpred/velocity.hpp>

#include <Eigen/Core>

#include <algorithm>
#include <string>

BBOXPRED_WARNINGS_PUSH

namespace bboxpred {

namespace detail {

inline void checkBaselineShapes(Eigen::Index rows, Eigen::Index cols, Eigen::Index observe,
                                Eigen::Index horizon, Eigen::Index outRows, Eigen::Index outCols,
                                const char* who) {
  // Messages built on failure only: predict() into a caller's block allocates nothing.
  if (rows == 6 || rows == 4) {
    if (observe >= 1 && horizon >= 1 && cols % observe == 0 && outRows == rows && outCols == cols / observe * horizon)
      return;
  }
  const std::string w(who);
  if (rows != 6 && rows != 4)
    throw Error(w + ": observed boxes must have 6 rows (3D) or 4 (2D), got " + std::to_string(rows));
  if (observe < 1) throw Error(w + ": observe must be >= 1");
  if (horizon < 1) throw Error(w + ": horizon must be >= 1");
  if (cols % observe != 0)
    throw Error(w + ": " + std::to_string(cols) + " observed columns are not a multiple of observe " +
                std::to_string(observe));
  const Eigen::Index n = cols / observe;
  if (outRows != rows || outCols != n * horizon)
    throw Error(w + ": output must be " + std::to_string(rows) + " x " + std::to_string(n * horizon) + ", got " +
                std::to_string(outRows) + " x " + std::to_string(outCols));
}

/// Throws Error naming pedestrian `k` and its step `t` unless that observed box is finite.
template <typename Col>
void requireFiniteBox(const Col& box, Eigen::Index k, Eigen::Index t, const char* who) {
  if (!box.allFinite())
    throw Error(std::string(who) + ": pedestrian " + std::to_string(k) + ", step " + std::to_string(t) +
                ": non-finite observed box");
}

/// The public model's clamp of predicted centres: 3D (6 rows) x and y to
/// [-limit, limit] m, 2D (4 rows) x to [0, image.width] and y to [0, image.height] px.
template <typename Scalar>
void clampXY(Eigen::Ref<TrackBatch<Scalar>> boxes, Scalar limit, const ImageSize& image) {
  if (boxes.rows() == 4) {
    for (Eigen::Index c = 0; c < boxes.cols(); ++c) clampPosition(boxes.col(c), PositionClamp::Image2D, image);
    return;
  }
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
    asError("baseline predict", [&] { p.boxes.resize(observed.rows(), observed.cols() / observe * horizon); });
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
    /// Clamp predicted centres as the public model does: 3D x and y to
    /// [-clampLimit, clampLimit] m, 2D x and y to the image.
    bool clampXY = false;
    Scalar clampLimit = Scalar(100);
    ImageSize image;  ///< 2D: the clamp's image, pixels
  };

  ZeroVelocity() = default;
  explicit ZeroVelocity(Options options) : options_(options) {}
  const Options& options() const { return options_; }

  /// Allocation-free: writes into `boxes`, D x (N * horizon).
  void predict(const Eigen::Ref<const TrackBatch<Scalar>>& observed, Eigen::Index observe,
               Eigen::Index horizon, Eigen::Ref<TrackBatch<Scalar>> boxes) const {
    detail::checkBaselineShapes(observed.rows(), observed.cols(), observe, horizon, boxes.rows(),
                                boxes.cols(), "ZeroVelocity::predict");
    const Eigen::Index n = observed.cols() / observe;
    for (Eigen::Index k = 0; k < n; ++k) {
      detail::requireFiniteBox(observed.col(k * observe + observe - 1), k, observe - 1, "ZeroVelocity::predict");
      boxes.middleCols(k * horizon, horizon).colwise() = observed.col(k * observe + observe - 1);
    }
    if (options_.clampXY) detail::clampXY<Scalar>(boxes, options_.clampLimit, options_.image);
  }

  using detail::Baseline<ZeroVelocity<Scalar_>, Scalar_>::predict;

 private:
  Options options_;
};

/// Constant velocity: the centre moves on with the last observed velocity, or with the
/// mean of the last `window` velocities, (p_{T-1} - p_{T-1-window}) / window, per frame.
/// The size is kept from the last observed box unless `extrapolateSize` is set, in
/// which case the size ((w, h, d) or (w, h)) is extrapolated too (they can then reach <= 0: the metrics
/// count such boxes as degenerate).
template <typename Scalar_>
class ConstantVelocity : public detail::Baseline<ConstantVelocity<Scalar_>, Scalar_> {
 public:
  using Scalar = Scalar_;

  struct Options {
    /// Velocities averaged, 1 .. observe - 1.
    Eigen::Index window = 1;
    bool extrapolateSize = false;
    bool clampXY = false;  ///< as ZeroVelocity::Options
    Scalar clampLimit = Scalar(100);
    ImageSize image;
  };

  ConstantVelocity() = default;
  explicit ConstantVelocity(Options options) : options_(options) {
    if (options.window < 1) throw Error("ConstantVelocity: window must be >= 1");
  }
  const Options& options() const { return options_; }

  /// Allocation-free: writes into `boxes`, D x (N * horizon). Needs observe > window.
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
    const Eigen::Index dim = observed.rows();
    const Eigen::Index moving = options_.extrapolateSize ? dim : dim / 2;  // the centre, or all
    for (Eigen::Index k = 0; k < n; ++k) {
      const auto last = observed.col(k * observe + observe - 1);
      const auto earlier = observed.col(k * observe + observe - 1 - w);
      detail::requireFiniteBox(last, k, observe - 1, "ConstantVelocity::predict");
      detail::requireFiniteBox(earlier, k, observe - 1 - w, "ConstantVelocity::predict");
      for (Eigen::Index t = 0; t < horizon; ++t) {
        const Scalar steps = Scalar(t + 1);
        for (Eigen::Index a = 0; a < dim; ++a) {
          const Scalar v = a < moving ? (last(a) - earlier(a)) / Scalar(w) : Scalar(0);
          boxes(a, k * horizon + t) = last(a) + steps * v;
        }
      }
      // Finite boxes near the scalar's range can extrapolate past it: an error naming the
      // pedestrian, never inf in the output (the metrics would turn it into NaN).
      if (!boxes.middleCols(k * horizon, horizon).allFinite())
        throw Error("ConstantVelocity::predict: pedestrian " + std::to_string(k) +
                    ": the extrapolation overflows (non-finite); the boxes are too large for the scalar type");
    }
    if (options_.clampXY) detail::clampXY<Scalar>(boxes, options_.clampLimit, options_.image);
  }

  using detail::Baseline<ConstantVelocity<Scalar_>, Scalar_>::predict;

 private:
  Options options_;
};

}  // namespace bboxpred

BBOXPRED_WARNINGS_POP
