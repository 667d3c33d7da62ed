// bboxpred — box tracks <-> velocities, the representation PV-LSTM works in.
#pragma once

#include <bboxpred/detail/warnings.hpp>
#include <bboxpred/error.hpp>

#include <Eigen/Core>

#include <string>

BBOXPRED_WARNINGS_PUSH

namespace bboxpred {

/// The public code's clamp of integrated positions. Reference3D: x and y (not z) to
/// [-100, 100] m; Image2D: x to [0, width], y to [0, height] px of the image (its 2D
/// branch, 1920 x 1080 by default).
enum class PositionClamp { None, Reference3D, Image2D };

/// The image the 2D task's clamp keeps box centres in, pixels.
struct ImageSize {
  double width = 1920, height = 1080;
};

/// Clamps the centre of one box vector (3D: 6 rows, 2D: 4 rows) in place.
template <typename Derived>
void clampPosition(Eigen::MatrixBase<Derived>&& box, PositionClamp mode, const ImageSize& image = {}) {
  using S = typename Derived::Scalar;
  constexpr int n = Derived::SizeAtCompileTime;
  static_assert(n == Eigen::Dynamic || n >= 2, "a box has its centre first: at least 2 entries");
  if (mode != PositionClamp::None && box.size() != (mode == PositionClamp::Image2D ? 4 : 6))
    throw Error(mode == PositionClamp::Image2D ? "clampPosition: the image clamp takes a 4-entry box"
                                               : "clampPosition: the 3D clamp takes a 6-entry box");
  if (mode == PositionClamp::Reference3D) {
    box.template head<2>() = box.template head<2>().cwiseMax(S(-100)).cwiseMin(S(100));
  } else if (mode == PositionClamp::Image2D) {
    box(0) = std::min(std::max(box(0), S(0)), S(image.width));
    box(1) = std::min(std::max(box(1), S(0)), S(image.height));
  }
}
template <typename Derived>
void clampPosition(Eigen::MatrixBase<Derived>& box, PositionClamp mode, const ImageSize& image = {}) {
  clampPosition(std::move(box), mode, image);
}

/// Velocities of a track: D x T boxes -> D x (T - 1), v_t = p_t - p_{t-1} for every
/// component (sizes too), as the speed encoder sees them.
template <typename Derived>
Eigen::Matrix<typename Derived::Scalar, Derived::RowsAtCompileTime, Eigen::Dynamic> velocities(
    const Eigen::MatrixBase<Derived>& boxes) {
  if (boxes.cols() < 2) throw Error("velocities: a track needs at least 2 boxes");
  return boxes.rightCols(boxes.cols() - 1) - boxes.leftCols(boxes.cols() - 1);
}

/// Boxes from velocities, integrated from the last observed box: p_{t+1} = p_t + v_{t+1},
/// accumulated unclamped, each result then clamped by `mode` (the public code's order).
/// `boxes` must have the shape of `vel`.
template <typename Last, typename Vel, typename Out>
void integrate(const Eigen::MatrixBase<Last>& last, const Eigen::MatrixBase<Vel>& vel, PositionClamp mode,
               Eigen::MatrixBase<Out>& boxes) {
  if (boxes.rows() != vel.rows() || boxes.cols() != vel.cols() || last.size() != vel.rows())
    throw Error("integrate: boxes must have the velocities' shape, " + std::to_string(vel.rows()) + " x " +
                std::to_string(vel.cols()) + ", and the last box their rows; got " + std::to_string(boxes.rows()) +
                " x " + std::to_string(boxes.cols()) + " and " + std::to_string(last.size()));
  typename Last::PlainObject p = last;
  for (Eigen::Index t = 0; t < vel.cols(); ++t) {
    p += vel.col(t);
    boxes.col(t) = p;
    clampPosition(boxes.col(t), mode);
  }
}

/// integrate() returning a new matrix.
template <typename Last, typename Vel>
Eigen::Matrix<typename Vel::Scalar, Vel::RowsAtCompileTime, Eigen::Dynamic> integrate(
    const Eigen::MatrixBase<Last>& last, const Eigen::MatrixBase<Vel>& vel, PositionClamp mode = PositionClamp::None) {
  Eigen::Matrix<typename Vel::Scalar, Vel::RowsAtCompileTime, Eigen::Dynamic> out(vel.rows(), vel.cols());
  integrate(last, vel, mode, out);
  return out;
}

}  // namespace bboxpred

BBOXPRED_WARNINGS_POP
