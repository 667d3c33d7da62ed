// bboxpred — 3D and 2D pedestrian boxes.
#pragma once

#include <bboxpred/detail/sizes.hpp>
#include <bboxpred/detail/warnings.hpp>
#include <bboxpred/error.hpp>

#include <Eigen/Core>

#include <cmath>

BBOXPRED_WARNINGS_PUSH

namespace bboxpred {

/// Axis-aligned 3D box in the camera frame (x right, y down, z forward), metres:
/// centre (x, y, z) and size (w, h, d) along x, y, z. The vector form is the
/// paper's p = (x, y, z, w, h, d).
template <typename Scalar_>
struct Box3 {
  using Scalar = Scalar_;
  using Vector3 = Eigen::Matrix<Scalar, 3, 1>;
  using Vector6 = Eigen::Matrix<Scalar, 6, 1>;
  using Corners = Eigen::Matrix<Scalar, 3, 8>;

  Vector3 center = Vector3::Zero();
  Vector3 size = Vector3::Zero();

  Box3() = default;
  Box3(const Vector3& c, const Vector3& s) : center(c), size(s) {}

  /// From the paper's 6-vector (x, y, z, w, h, d).
  template <typename Derived>
  static Box3 fromVector(const Eigen::MatrixBase<Derived>& p) {
    detail::requireSize<6>(p, "Box3::fromVector");
    return Box3(p.template head<3>(), p.template tail<3>());
  }

  static Box3 fromMinMax(const Vector3& lo, const Vector3& hi) {
    return Box3((lo + hi) / Scalar(2), hi - lo);
  }

  /// Box of a set of 3D points (3 x N, N >= 1) with the JTA rule: the min/max box
  /// padded by `padding` of each extent (default 10 % w, 15 % h, 10 % d; half on
  /// each side), then size and centre rounded to `decimals` places the way numpy's
  /// np.round does (round half to even). decimals < 0 disables the rounding.
  template <typename Derived>
  static Box3 fromPoints(const Eigen::MatrixBase<Derived>& points,
                         const Vector3& padding = jtaPadding(), int decimals = 4) {
    static_assert(Derived::RowsAtCompileTime == 3, "points are the columns of a 3 x N matrix");
    if (points.cols() < 1) throw Error("Box3::fromPoints: no points");
    Vector3 lo = points.rowwise().minCoeff();
    Vector3 hi = points.rowwise().maxCoeff();
    const Vector3 inc = (hi - lo).cwiseProduct(padding) / Scalar(2);
    lo -= inc;
    hi += inc;
    if (decimals < 0) return fromMinMax(lo, hi);
    const Vector3 s = roundTo(hi - lo, decimals);
    return Box3(roundTo(lo + s / Scalar(2), decimals), s);
  }

  static Vector3 jtaPadding() { return Vector3(Scalar(0.1), Scalar(0.15), Scalar(0.1)); }

  Vector6 toVector() const {
    Vector6 p;
    p << center, size;
    return p;
  }
  Vector3 min() const { return center - size / Scalar(2); }
  Vector3 max() const { return center + size / Scalar(2); }
  Scalar volume() const { return size.prod(); }
  /// Finite centre and strictly positive finite size.
  bool isValid() const {
    return center.allFinite() && size.allFinite() && (size.array() > Scalar(0)).all();
  }

  /// Corner k has bit 0 -> x, bit 1 -> y, bit 2 -> z set to the max side.
  Corners corners() const {
    Corners c;
    const Vector3 lo = min(), hi = max();
    for (int k = 0; k < 8; ++k)
      for (int a = 0; a < 3; ++a) c(a, k) = ((k >> a) & 1) ? hi(a) : lo(a);
    return c;
  }

  template <typename Other>
  Box3<Other> cast() const {
    return Box3<Other>(center.template cast<Other>(), size.template cast<Other>());
  }

 private:
  static Vector3 roundTo(const Vector3& v, int decimals) {
    const Scalar f = std::pow(Scalar(10), Scalar(decimals));
    return v.unaryExpr([f](Scalar x) { return std::nearbyint(x * f) / f; });
  }
};

/// Axis-aligned 2D image box, pixels: centre (x, y) and size (w, h), the 2D task's
/// p = (x, y, w, h).
template <typename Scalar_>
struct Box2 {
  using Scalar = Scalar_;
  using Vector2 = Eigen::Matrix<Scalar, 2, 1>;
  using Vector4 = Eigen::Matrix<Scalar, 4, 1>;

  Vector2 center = Vector2::Zero();
  Vector2 size = Vector2::Zero();

  Box2() = default;
  Box2(const Vector2& c, const Vector2& s) : center(c), size(s) {}

  template <typename Derived>
  static Box2 fromVector(const Eigen::MatrixBase<Derived>& p) {
    detail::requireSize<4>(p, "Box2::fromVector");
    return Box2(p.template head<2>(), p.template tail<2>());
  }
  static Box2 fromMinMax(const Vector2& lo, const Vector2& hi) {
    return Box2((lo + hi) / Scalar(2), hi - lo);
  }

  Vector4 toVector() const {
    Vector4 p;
    p << center, size;
    return p;
  }
  Vector2 min() const { return center - size / Scalar(2); }
  Vector2 max() const { return center + size / Scalar(2); }
  Scalar area() const { return size.prod(); }
  bool isValid() const {
    return center.allFinite() && size.allFinite() && (size.array() > Scalar(0)).all();
  }
};

using Box3f = Box3<float>;
using Box3d = Box3<double>;
using Box2f = Box2<float>;
using Box2d = Box2<double>;

}  // namespace bboxpred

BBOXPRED_WARNINGS_POP
