// bboxpred — exact IoU of 3D boxes rotated about the vertical axis (yaw): convex
// polygon intersection of the footprints times the vertical overlap.
#pragma once

#include <bboxpred/box.hpp>
#include <bboxpred/detail/warnings.hpp>
#include <bboxpred/iou.hpp>

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <string>
#include <utility>

BBOXPRED_WARNINGS_PUSH

namespace bboxpred {

/// A 3D box rotated by `yaw` (radians) about the vertical axis k (a function argument
/// below; 1 = the camera frame's y axis, pointing down). Centre in metres; size(a) is
/// the extent along the box's own axis a, i.e. along world axis a before the rotation.
/// The rotation is the right-handed one about +e_k: for k = 1 the world directions of
/// the box axes are the columns of R_y(yaw) = [[c, 0, s], [0, 1, 0], [-s, 0, c]], the
/// convention of KITTI's rotation_y. With yaw = 0 the box is the axis-aligned Box3.
template <typename Scalar_>
struct OrientedBox3 {
  using Scalar = Scalar_;
  using Vector3 = Eigen::Matrix<Scalar, 3, 1>;
  using Vector7 = Eigen::Matrix<Scalar, 7, 1>;

  Vector3 center = Vector3::Zero();
  Vector3 size = Vector3::Zero();
  Scalar yaw = Scalar(0);

  OrientedBox3() = default;
  OrientedBox3(const Vector3& c, const Vector3& s, Scalar y) : center(c), size(s), yaw(y) {}
  explicit OrientedBox3(const Box3<Scalar>& b, Scalar y = Scalar(0))
      : center(b.center), size(b.size), yaw(y) {}

  /// From (x, y, z, w, h, d, yaw).
  template <typename Derived>
  static OrientedBox3 fromVector(const Eigen::MatrixBase<Derived>& p) {
    detail::requireSize<7>(p, "OrientedBox3::fromVector");
    return OrientedBox3(p.template head<3>(), p.template segment<3>(3), p(6));
  }
  Vector7 toVector() const {
    Vector7 p;
    p << center, size, yaw;
    return p;
  }
  Scalar volume() const { return size.prod(); }
  bool isValid() const {
    return center.allFinite() && size.allFinite() && std::isfinite(yaw) &&
           (size.array() > Scalar(0)).all();
  }
};

namespace detail {

inline void requireAxis(int k) {
  if (k < 0 || k > 2) throw Error("oriented IoU: vertical axis " + std::to_string(k) + " (0 = x, 1 = y, 2 = z)");
}

// `a` and `b` moved so that their centres' midpoint is the origin (symmetric in a and b)
// and scaled by a power of two (exact)
// so that the largest extent is about 1: the IoU does not change, and the corners'
// products neither overflow (sizes near 1e103 in double) nor underflow (near 1e-110).
template <typename Scalar>
std::pair<OrientedBox3<Scalar>, OrientedBox3<Scalar>> normalized(const OrientedBox3<Scalar>& a,
                                                                 const OrientedBox3<Scalar>& b) {
  const Scalar extent = std::max({a.size.maxCoeff(), b.size.maxCoeff(), (b.center - a.center).cwiseAbs().maxCoeff()});
  int e = 0;
  std::frexp(extent, &e);
  if (!std::isfinite(extent) || !(extent > Scalar(0))) return {a, b};  // centres too far apart to scale
  const typename OrientedBox3<Scalar>::Vector3 mid = a.center / Scalar(2) + b.center / Scalar(2);
  const auto scaled = [&](const OrientedBox3<Scalar>& x) {
    return OrientedBox3<Scalar>((x.center - mid).unaryExpr([e](Scalar v) { return std::ldexp(v, -e); }),
                                x.size.unaryExpr([e](Scalar v) { return std::ldexp(v, -e); }), x.yaw);
  };
  return {scaled(a), scaled(b)};
}

template <typename Scalar>
using Point2 = Eigen::Matrix<Scalar, 2, 1>;

template <typename Scalar>
inline Scalar cross2(const Point2<Scalar>& a, const Point2<Scalar>& b) {
  return a.x() * b.y() - a.y() * b.x();
}

/// The 4 footprint corners of `b`, counter-clockwise in the plane (u, v) =
/// (axis (k+1) % 3, axis (k+2) % 3), relative to `origin`.
template <typename Scalar>
void footprintCorners(const OrientedBox3<Scalar>& b, int k, const Point2<Scalar>& origin,
                      Point2<Scalar> out[4]) {
  const int u = (k + 1) % 3, v = (k + 2) % 3;
  const Scalar c = std::cos(b.yaw), s = std::sin(b.yaw);
  const Scalar hu = b.size(u) / Scalar(2), hv = b.size(v) / Scalar(2);
  const Point2<Scalar> centre(b.center(u) - origin.x(), b.center(v) - origin.y());
  const Scalar su[4] = {-1, 1, 1, -1}, sv[4] = {-1, -1, 1, 1};
  for (int i = 0; i < 4; ++i) {
    const Scalar lu = su[i] * hu, lv = sv[i] * hv;
    out[i] = centre + Point2<Scalar>(c * lu - s * lv, s * lu + c * lv);
  }
}

/// Sutherland–Hodgman step: the part of the polygon `in` (n vertices) on the left of
/// (or on) the directed line e0 -> e1, into `out`; returns its vertex count (<= 2n).
template <typename Scalar>
int clipToHalfPlane(const Point2<Scalar>* in, int n, const Point2<Scalar>& e0,
                    const Point2<Scalar>& e1, Point2<Scalar>* out) {
  const Point2<Scalar> e = e1 - e0;
  int m = 0;
  for (int i = 0; i < n; ++i) {
    const Point2<Scalar>& p = in[i];
    const Point2<Scalar>& q = in[(i + 1) % n];
    const Scalar dp = cross2<Scalar>(e, p - e0), dq = cross2<Scalar>(e, q - e0);
    const bool pin = dp >= Scalar(0), qin = dq >= Scalar(0);
    // dp and dq have strictly opposite signs when an edge crosses, so dp - dq != 0 and
    // the crossing parameter is in [0, 1].
    if (pin != qin) out[m++] = p + (q - p) * (dp / (dp - dq));
    if (qin) out[m++] = q;
  }
  return m;
}

/// Area of the intersection of two convex counter-clockwise quadrilaterals.
template <typename Scalar>
Scalar convexQuadIntersectionArea(const Point2<Scalar> a[4], const Point2<Scalar> b[4]) {
  // Each clip at most doubles the count: 4 -> 8 -> 16 -> 32 -> 64 (a convex polygon
  // and a line give at most n + 1; the bound covers rounding-level non-convexity).
  Point2<Scalar> buf0[64], buf1[64];
  Point2<Scalar>* cur = buf0;
  Point2<Scalar>* nxt = buf1;
  for (int i = 0; i < 4; ++i) cur[i] = a[i];
  int n = 4;
  for (int j = 0; j < 4 && n > 0; ++j) {
    n = clipToHalfPlane<Scalar>(cur, n, b[j], b[(j + 1) % 4], nxt);
    std::swap(cur, nxt);
  }
  if (n < 3) return Scalar(0);
  Scalar twice = 0;
  for (int i = 0; i < n; ++i) twice += cross2<Scalar>(cur[i], cur[(i + 1) % n]);
  return std::max(Scalar(0), twice / Scalar(2));
}

}  // namespace detail

/// Area of the intersection of the footprints of `a` and `b` on the plane orthogonal
/// to the vertical axis k, m^2. Exact up to rounding; 0 for sizes <= 0.
template <typename Scalar>
Scalar footprintIntersectionArea(const OrientedBox3<Scalar>& a, const OrientedBox3<Scalar>& b,
                                 int verticalAxis = 1) {
  detail::requireAxis(verticalAxis);
  const int k = verticalAxis, u = (k + 1) % 3, v = (k + 2) % 3;
  if (!(a.size(u) > Scalar(0) && a.size(v) > Scalar(0) && b.size(u) > Scalar(0) &&
        b.size(v) > Scalar(0)))
    return Scalar(0);
  // Coordinates relative to a's centre keep the corners' rounding independent of
  // where the boxes are.
  const detail::Point2<Scalar> origin(a.center(u), a.center(v));
  detail::Point2<Scalar> pa[4], pb[4];
  detail::footprintCorners(a, k, origin, pa);
  detail::footprintCorners(b, k, origin, pb);
  return detail::convexQuadIntersectionArea<Scalar>(pa, pb);
}

/// Volume of the intersection of two yaw-rotated boxes, m^3: footprint intersection
/// area times the overlap along the vertical axis. 0 for sizes <= 0.
template <typename Scalar>
Scalar orientedIntersectionVolume(const OrientedBox3<Scalar>& a, const OrientedBox3<Scalar>& b,
                                  int verticalAxis = 1) {
  detail::requireAxis(verticalAxis);
  const int k = verticalAxis;
  if (!(a.size(k) > Scalar(0) && b.size(k) > Scalar(0))) return Scalar(0);
  const Scalar h = detail::intervalOverlap(a.center(k), a.size(k), b.center(k), b.size(k));
  if (!(h > Scalar(0))) return Scalar(0);
  return footprintIntersectionArea(a, b, verticalAxis) * h;
}

/// IoU of two boxes rotated about the vertical axis `verticalAxis` (0 = x, 1 = y, the
/// camera frame's default, 2 = z for z-up frames), in [0, 1]; a size <= 0 gives 0.
/// With yaw = 0 on both it equals iou3 of the axis-aligned boxes.
template <typename Scalar>
Scalar orientedIou(const OrientedBox3<Scalar>& a, const OrientedBox3<Scalar>& b,
                   int verticalAxis = 1) {
  detail::requireAxis(verticalAxis);
  if (!((a.size.array() > Scalar(0)).all() && (b.size.array() > Scalar(0)).all()))
    return Scalar(0);
  if (!(a.center.allFinite() && b.center.allFinite() && a.size.allFinite() && b.size.allFinite()))
    return Scalar(0);
  const auto [na, nb] = detail::normalized(a, b);
  const Scalar inter = orientedIntersectionVolume(na, nb, verticalAxis);
  return detail::iouFromVolumes(inter, na.volume(), nb.volume());
}

}  // namespace bboxpred

BBOXPRED_WARNINGS_POP
