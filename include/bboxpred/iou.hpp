// bboxpred — single pairs of boxes: centre distance and the axis-aligned 3D / 2D IoU
// of the paper, with no allocation, for any scalar. Batches: metrics.hpp; yawed boxes:
// oriented_iou.hpp.
//
// 3D boxes are 6-vectors (x, y, z, w, h, d), centre and size in metres in the camera
// frame; 2D boxes 4-vectors (x, y, w, h), centre and size in pixels.
#pragma once

#include <bboxpred/box.hpp>
#include <bboxpred/detail/warnings.hpp>

#include <Eigen/Core>

#include <algorithm>
#include <cmath>

BBOXPRED_WARNINGS_PUSH

namespace bboxpred {

namespace detail {

/// Length of the overlap of the intervals [ca - sa/2, ca + sa/2] and [cb - sb/2, cb + sb/2],
/// computed with the public code's operation order; 0 when they are disjoint.
template <typename Scalar>
inline Scalar intervalOverlap(Scalar ca, Scalar sa, Scalar cb, Scalar sb) {
  const Scalar lo = std::max(ca - sa / Scalar(2), cb - sb / Scalar(2));
  const Scalar hi = std::min(ca + sa / Scalar(2), cb + sb / Scalar(2));
  return std::max(Scalar(0), hi - lo);
}

/// r clamped to [0, 1]; NaN gives 0.
template <typename Scalar>
inline Scalar clampUnit(Scalar r) {
  return r > Scalar(0) ? (r < Scalar(1) ? r : Scalar(1)) : Scalar(0);
}

/// IoU from the intersection and the two volumes (or areas); 0 when the union is not
/// positive and finite.
template <typename Scalar>
inline Scalar iouFromVolumes(Scalar inter, Scalar va, Scalar vb) {
  // Operands in a canonical order so that IoU(a, b) == IoU(b, a) bit for bit even when
  // the compiler contracts a product into the sum (FMA).
  const Scalar lo = std::min(va, vb), hi = std::max(va, vb);
  const Scalar u = lo + hi - inter;
  if (!(u > Scalar(0)) || !std::isfinite(u)) return Scalar(0);
  return clampUnit(inter / u);
}

/// IoU of boxes whose per-axis overlaps are o and sizes sa, sb (N axes). The products
/// are the paper's; where they overflow or underflow (sizes beyond ~1e100 or below
/// ~1e-100 in double, ~1e12 / 1e-12 in float) the IoU is recomputed with every axis
/// divided by max(sa_i, sb_i), which leaves it unchanged and keeps every factor <= 1.
template <int N, typename Scalar>
inline Scalar iouOfAxes(const Scalar (&o)[N], const Scalar (&sa)[N], const Scalar (&sb)[N]) {
  Scalar inter = o[0], va = sa[0], vb = sb[0];
  bool disjoint = !(o[0] > Scalar(0));
  for (int i = 1; i < N; ++i) {
    inter *= o[i];
    va *= sa[i];
    vb *= sb[i];
    disjoint = disjoint || !(o[i] > Scalar(0));
  }
  if (disjoint) return Scalar(0);
  const Scalar fast = iouFromVolumes(inter, va, vb);
  if (inter > Scalar(0) && va > Scalar(0) && vb > Scalar(0) && std::isfinite(va) && std::isfinite(vb)) return fast;
  Scalar r = 1, ra = 1, rb = 1;
  for (int i = 0; i < N; ++i) {
    const Scalar m = std::max(sa[i], sb[i]);
    r *= o[i] / m;
    ra *= sa[i] / m;
    rb *= sb[i] / m;
  }
  return iouFromVolumes(r, ra, rb);
}

}  // namespace detail

/// True when a size entry (w, h, d) of the 6-vector box p is <= 0 (or NaN).
template <typename Derived>
bool isDegenerateBox3(const Eigen::MatrixBase<Derived>& p) {
  using Scalar = typename Derived::Scalar;
  detail::requireSize<6>(p, "isDegenerateBox3");
  return !(p(3) > Scalar(0) && p(4) > Scalar(0) && p(5) > Scalar(0));
}

/// True when a size entry (w, h) of the 4-vector image box p is <= 0 (or NaN).
template <typename Derived>
bool isDegenerateBox2(const Eigen::MatrixBase<Derived>& p) {
  using Scalar = typename Derived::Scalar;
  detail::requireSize<4>(p, "isDegenerateBox2");
  return !(p(2) > Scalar(0) && p(3) > Scalar(0));
}

/// isDegenerateBox2 for a 4-vector (2D box), isDegenerateBox3 otherwise (a 6-vector).
template <typename Derived>
bool isDegenerateBox(const Eigen::MatrixBase<Derived>& p) {
  detail::requireBoxSize(p, "isDegenerateBox");
  constexpr int n = Derived::SizeAtCompileTime;
  if constexpr (n == 4) return isDegenerateBox2(p);
  else if constexpr (n == 6) return isDegenerateBox3(p);
  else return p.size() == 4 ? isDegenerateBox2(p) : isDegenerateBox3(p);
}

/// Euclidean distance of the centres (x, y, z) of two 6-vector boxes, metres.
template <typename DerivedA, typename DerivedB>
typename DerivedA::Scalar centerDistance3(const Eigen::MatrixBase<DerivedA>& a,
                                          const Eigen::MatrixBase<DerivedB>& b) {
  using Scalar = typename DerivedA::Scalar;
  using std::sqrt;
  detail::requireSize<6>(a, "centerDistance3");
  detail::requireSize<6>(b, "centerDistance3");
  const auto dx = a(0) - b(0), dy = a(1) - b(1), dz = a(2) - b(2);
  const Scalar d = sqrt(dx * dx + dy * dy + dz * dz);
  if (std::isfinite(d) || !std::isfinite(dx) || !std::isfinite(dy) || !std::isfinite(dz)) return d;
  // The squares overflowed (coordinates beyond ~1e154 in double): hypot does not.
  return static_cast<Scalar>(std::hypot(double(a(0)) - double(b(0)), double(a(1)) - double(b(1)),
                                        double(a(2)) - double(b(2))));
}

/// Euclidean distance of the centres (x, y) of two 4-vector image boxes, pixels (the
/// 2D task's ADE / FDE term).
template <typename DerivedA, typename DerivedB>
typename DerivedA::Scalar centerDistance2(const Eigen::MatrixBase<DerivedA>& a,
                                          const Eigen::MatrixBase<DerivedB>& b) {
  using Scalar = typename DerivedA::Scalar;
  using std::sqrt;
  detail::requireSize<4>(a, "centerDistance2");
  detail::requireSize<4>(b, "centerDistance2");
  const auto dx = a(0) - b(0), dy = a(1) - b(1);
  const Scalar d = sqrt(dx * dx + dy * dy);
  if (std::isfinite(d) || !std::isfinite(dx) || !std::isfinite(dy)) return d;
  return static_cast<Scalar>(std::hypot(double(a(0)) - double(b(0)), double(a(1)) - double(b(1))));
}

/// The centre distance of two boxes of the same dimension: centerDistance2 for
/// 4-vectors (2D, pixels), centerDistance3 otherwise (6-vectors, metres).
template <typename DerivedA, typename DerivedB>
typename DerivedA::Scalar centerDistance(const Eigen::MatrixBase<DerivedA>& a,
                                         const Eigen::MatrixBase<DerivedB>& b) {
  detail::requireBoxSize(a, "centerDistance");
  if (a.size() != b.size())
    throw Error("centerDistance: boxes of " + std::to_string(a.size()) + " and " + std::to_string(b.size()) + " entries");
  constexpr int n = DerivedA::SizeAtCompileTime;
  if constexpr (n == 4) return centerDistance2(a, b);
  else if constexpr (n == 6) return centerDistance3(a, b);
  else return a.size() == 4 ? centerDistance2(a, b) : centerDistance3(a, b);
}

/// Axis-aligned 3D IoU of two 6-vector boxes (centre, size), the paper's formula:
/// intersection = prod_axes max(0, min(max_a, max_b) - max(min_a, min_b)),
/// union = w_a h_a d_a + w_b h_b d_b - intersection. Dimensionless, in [0, 1].
/// A box with a size <= 0 gives 0 (the public code gives a negative value or NaN).
template <typename DerivedA, typename DerivedB>
typename DerivedA::Scalar iou3(const Eigen::MatrixBase<DerivedA>& a,
                               const Eigen::MatrixBase<DerivedB>& b) {
  using Scalar = typename DerivedA::Scalar;
  if (isDegenerateBox3(a) || isDegenerateBox3(b)) return Scalar(0);
  const Scalar o[3] = {detail::intervalOverlap<Scalar>(a(0), a(3), b(0), b(3)),
                       detail::intervalOverlap<Scalar>(a(1), a(4), b(1), b(4)),
                       detail::intervalOverlap<Scalar>(a(2), a(5), b(2), b(5))};
  const Scalar sa[3] = {a(3), a(4), a(5)}, sb[3] = {b(3), b(4), b(5)};
  return detail::iouOfAxes(o, sa, sb);
}

template <typename Scalar>
Scalar iou3(const Box3<Scalar>& a, const Box3<Scalar>& b) {
  return iou3(a.toVector(), b.toVector());
}

/// Axis-aligned 2D IoU of two 4-vector image boxes (x, y, w, h), centre and size in
/// pixels (the 2D task's boxes). A size <= 0 gives 0.
template <typename DerivedA, typename DerivedB>
typename DerivedA::Scalar iou2(const Eigen::MatrixBase<DerivedA>& a,
                               const Eigen::MatrixBase<DerivedB>& b) {
  using Scalar = typename DerivedA::Scalar;
  if (isDegenerateBox2(a) || isDegenerateBox2(b)) return Scalar(0);
  const Scalar o[2] = {detail::intervalOverlap<Scalar>(a(0), a(2), b(0), b(2)),
                       detail::intervalOverlap<Scalar>(a(1), a(3), b(1), b(3))};
  const Scalar sa[2] = {a(2), a(3)}, sb[2] = {b(2), b(3)};
  return detail::iouOfAxes(o, sa, sb);
}

template <typename Scalar>
Scalar iou2(const Box2<Scalar>& a, const Box2<Scalar>& b) {
  return iou2(a.toVector(), b.toVector());
}

}  // namespace bboxpred

BBOXPRED_WARNINGS_POP
