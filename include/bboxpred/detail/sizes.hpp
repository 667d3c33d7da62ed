// bboxpred — internals: the size checks of the single-box functions. A vector of a
// fixed wrong size does not compile; a run-time one throws Error, in every build
// (eigen_assert is gone under NDEBUG, and an index past the end is no assertion).
#pragma once

#include <bboxpred/error.hpp>

#include <Eigen/Core>

#include <string>

namespace bboxpred::detail {

template <int N, typename Derived>
void requireSize(const Eigen::MatrixBase<Derived>& v, const char* who) {
  static_assert(Derived::SizeAtCompileTime == Eigen::Dynamic || Derived::SizeAtCompileTime == N,
                "a box vector of the wrong fixed size");
  if (v.size() != N)
    throw Error(std::string(who) + ": a vector of " + std::to_string(N) + " entries expected, got " +
                std::to_string(v.size()));
}

/// 4 (2D) or 6 (3D) entries: the box sizes the functions taking either accept.
template <typename Derived>
void requireBoxSize(const Eigen::MatrixBase<Derived>& v, const char* who) {
  constexpr int n = Derived::SizeAtCompileTime;
  static_assert(n == Eigen::Dynamic || n == 4 || n == 6, "a box vector has 4 (2D) or 6 (3D) entries");
  if (v.size() != 4 && v.size() != 6)
    throw Error(std::string(who) + ": a box of 4 (2D) or 6 (3D) entries expected, got " + std::to_string(v.size()));
}

}  // namespace bboxpred::detail
