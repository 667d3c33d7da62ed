// bboxpred — internals of the metrics: compensated sums, the sums of a group of tracks
// (MetricSums), the per-pair box operations of 3D and 2D boxes (BoxOps), and the shape
// and value checks that name the track and step.
#pragma once

#include <bboxpred/box.hpp>
#include <bboxpred/detail/warnings.hpp>
#include <bboxpred/error.hpp>
#include <bboxpred/iou.hpp>

#include <Eigen/Core>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <string>
#include <utility>
#include <vector>

BBOXPRED_WARNINGS_PUSH

namespace bboxpred {
namespace detail {

/// Neumaier's compensated sum in double: the result does not depend on the order of
/// the terms to ~1e-16 relative (for sums without heavy cancellation).
struct CompensatedSum {
  double sum = 0.0;
  double compensation = 0.0;

  void add(double x) {
    const double t = sum + x;
    if (std::abs(sum) >= std::abs(x))
      compensation += (sum - t) + x;
    else
      compensation += (x - t) + sum;
    sum = t;
  }
  void add(const CompensatedSum& o) {
    add(o.sum);
    add(o.compensation);
  }
  double value() const { return sum + compensation; }
};

/// Sums of per-sample values for one group of tracks (all of them, or one batch).
struct MetricSums {
  std::int64_t samples = 0;
  std::int64_t attributeSamples = 0;
  std::int64_t crossingSamples = 0;
  std::int64_t degenerate = 0, degeneratePredicted = 0, degenerateTruth = 0;
  std::vector<CompensatedSum> displacement;    // [t]
  std::vector<CompensatedSum> iou;             // [t]
  std::vector<CompensatedSum> sizeError;       // [3 t + axis]
  std::vector<std::int64_t> confusion;         // [9 t + 3 target + predicted]
  std::vector<std::int64_t> stateConfusion;    // [4 t + 2 target + predicted]
  std::int64_t intentionConfusion[4] = {0, 0, 0, 0};  // [2 label + predicted]
  // Each crossing track's last P(crossing) and label, for the binary metrics: kept with
  // its group, so that a batch-mean's dropped partial batch drops them too.
  std::vector<double> scores, labels;

  explicit MetricSums(Eigen::Index horizon = 0) { resize(horizon); }
  void resize(Eigen::Index horizon) {
    const auto t = static_cast<std::size_t>(horizon);
    displacement.assign(t, {});
    iou.assign(t, {});
    sizeError.assign(3 * t, {});
    confusion.assign(9 * t, 0);
    stateConfusion.assign(4 * t, 0);
  }
  void add(const MetricSums& o) {
    samples += o.samples;
    attributeSamples += o.attributeSamples;
    crossingSamples += o.crossingSamples;
    degenerate += o.degenerate;
    degeneratePredicted += o.degeneratePredicted;
    degenerateTruth += o.degenerateTruth;
    for (std::size_t i = 0; i < displacement.size(); ++i) displacement[i].add(o.displacement[i]);
    for (std::size_t i = 0; i < iou.size(); ++i) iou[i].add(o.iou[i]);
    for (std::size_t i = 0; i < sizeError.size(); ++i) sizeError[i].add(o.sizeError[i]);
    for (std::size_t i = 0; i < confusion.size(); ++i) confusion[i] += o.confusion[i];
    for (std::size_t i = 0; i < stateConfusion.size(); ++i) stateConfusion[i] += o.stateConfusion[i];
    for (int i = 0; i < 4; ++i) intentionConfusion[i] += o.intentionConfusion[i];
    scores.insert(scores.end(), o.scores.begin(), o.scores.end());
    labels.insert(labels.end(), o.labels.begin(), o.labels.end());
  }
};

/// The per-pair operations of boxes of dimension D: 6 (3D, iou.hpp's centerDistance3,
/// iou3) or 4 (2D, centerDistance2, iou2). Sizes are the entries D/2 .. D-1.
template <int D>
struct BoxOps;

template <>
struct BoxOps<6> {
  static constexpr int kSizeAxes = 3;
  template <typename A, typename B>
  static auto distance(const Eigen::MatrixBase<A>& a, const Eigen::MatrixBase<B>& b) { return centerDistance3(a, b); }
  template <typename A, typename B>
  static auto iou(const Eigen::MatrixBase<A>& a, const Eigen::MatrixBase<B>& b) { return iou3(a, b); }
  template <typename A>
  static bool degenerate(const Eigen::MatrixBase<A>& a) { return isDegenerateBox3(a); }
};

template <>
struct BoxOps<4> {
  static constexpr int kSizeAxes = 2;
  template <typename A, typename B>
  static auto distance(const Eigen::MatrixBase<A>& a, const Eigen::MatrixBase<B>& b) { return centerDistance2(a, b); }
  template <typename A, typename B>
  static auto iou(const Eigen::MatrixBase<A>& a, const Eigen::MatrixBase<B>& b) { return iou2(a, b); }
  template <typename A>
  static bool degenerate(const Eigen::MatrixBase<A>& a) { return isDegenerateBox2(a); }
};

inline std::string boxDimName(Eigen::Index d) {
  return std::to_string(d) + (d == 4 ? " (2D boxes x, y, w, h)" : d == 6 ? " (3D boxes x, y, z, w, h, d)" : "");
}

inline std::string trackStep(Eigen::Index track, Eigen::Index step) {
  return "track " + std::to_string(track) + ", step " + std::to_string(step) + " (0-based)";
}

template <typename Derived>
void checkBatchShape(const Eigen::MatrixBase<Derived>& m, Eigen::Index rows, Eigen::Index horizon,
                     const char* what) {
  if (m.rows() != rows)
    throw Error(std::string(what) + ": expected " + std::to_string(rows) + " rows, got " +
                std::to_string(m.rows()));
  if (horizon < 1) throw Error(std::string(what) + ": horizon must be >= 1");
  if (m.cols() % horizon != 0)
    throw Error(std::string(what) + ": " + std::to_string(m.cols()) +
                " columns are not a multiple of the horizon " + std::to_string(horizon));
}

template <typename Derived>
Eigen::Index firstNonFinite(const Eigen::MatrixBase<Derived>& col) {
  for (Eigen::Index i = 0; i < col.size(); ++i)
    if (!std::isfinite(col(i))) return i;
  return -1;
}

/// Checks predicted and ground-truth box batches of the same dimension (4 or 6 rows)
/// and shape; returns the dimension.
template <typename DP, typename DT>
int checkBoxPair(const Eigen::MatrixBase<DP>& pred, const Eigen::MatrixBase<DT>& truth, Eigen::Index horizon) {
  for (const auto& [rows, what] : {std::make_pair(pred.rows(), "predicted boxes"),
                                   std::make_pair(truth.rows(), "ground-truth boxes")})
    if (rows != 4 && rows != 6)
      throw Error(std::string(what) + ": expected 6 rows (3D boxes x, y, z, w, h, d) or 4 (2D boxes x, y, w, h), got " +
                  std::to_string(rows));
  if (pred.rows() != truth.rows())
    throw Error("predicted boxes have dimension " + boxDimName(pred.rows()) + " but ground-truth boxes " +
                boxDimName(truth.rows()));
  checkBatchShape(pred, pred.rows(), horizon, "predicted boxes");
  checkBatchShape(truth, truth.rows(), horizon, "ground-truth boxes");
  if (pred.cols() != truth.cols())
    throw Error("predicted and ground-truth boxes differ in size: " + std::to_string(pred.cols()) + " vs " +
                std::to_string(truth.cols()) + " columns");
  return static_cast<int>(pred.rows());
}

/// True when the centre distance and the size errors of two finite boxes of dimension
/// D are finite (false only for coordinates near the scalar type's range).
template <int D, typename DP, typename DT>
bool finitePair(const Eigen::MatrixBase<DP>& p, const Eigen::MatrixBase<DT>& g) {
  using Scalar = typename DP::Scalar;
  // Below a quarter of sqrt(max) no difference, square or sum of squares overflows.
  static const Scalar safe = std::sqrt(std::numeric_limits<Scalar>::max()) / 4;
  if (p.cwiseAbs().maxCoeff() < safe && g.cwiseAbs().maxCoeff() < safe) return true;
  if (!std::isfinite(BoxOps<D>::distance(p, g))) return false;
  for (int a = D / 2; a < D; ++a)
    if (!std::isfinite(p(a) - g(a))) return false;
  return true;
}

/// Entry i of a row or column vector expression, as double.
template <typename Derived>
double vectorEntry(const Eigen::MatrixBase<Derived>& v, Eigen::Index i) {
  return static_cast<double>(v.rows() == 1 ? v(0, i) : v(i, 0));
}

/// Throws unless v is a 1 x size row (or size x 1 column) vector.
template <typename Derived>
void checkVectorShape(const Eigen::MatrixBase<Derived>& v, Eigen::Index size, const char* what) {
  if (v.size() == size && (size == 0 || v.rows() == 1 || v.cols() == 1)) return;
  throw Error(std::string(what) + ": expected 1 x " + std::to_string(size) + " values, got " +
              std::to_string(v.rows()) + " x " + std::to_string(v.cols()));
}

/// A value in a message, all its digits ("0.5", "1.0000000000000002", "nan").
inline std::string numberText(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

/// Index of the largest entry of a 3-vector; the first on ties, like numpy.argmax.
template <typename Derived>
int argmax3(const Eigen::MatrixBase<Derived>& v) {
  int k = 0;
  if (v(1) > v(k)) k = 1;
  if (v(2) > v(k)) k = 2;
  return k;
}

/// Mean of f(pred column, truth column) over all columns (finalOnly: the last step of
/// every track), compensated; throws on non-finite input naming the track and step.
/// f(BoxOps<D>(), p, g) with D the boxes' dimension (4 or 6).
template <typename DP, typename DT, typename F>
double meanOverPairs(const Eigen::MatrixBase<DP>& pred, const Eigen::MatrixBase<DT>& truth,
                     Eigen::Index horizon, bool finalOnly, F f) {
  const int dim = checkBoxPair(pred, truth, horizon);
  const Eigen::Index n = pred.cols() / horizon;
  if (n == 0) throw Error("no tracks to average over");
  CompensatedSum s;
  for (Eigen::Index k = 0; k < n; ++k) {
    for (Eigen::Index t = finalOnly ? horizon - 1 : 0; t < horizon; ++t) {
      const Eigen::Index c = k * horizon + t;
      if (firstNonFinite(pred.col(c)) >= 0)
        throw Error("non-finite value in the predicted box of " + trackStep(k, t));
      if (firstNonFinite(truth.col(c)) >= 0)
        throw Error("non-finite value in the ground-truth box of " + trackStep(k, t));
      const double v = static_cast<double>(dim == 4 ? f(BoxOps<4>(), pred.col(c), truth.col(c))
                                                    : f(BoxOps<6>(), pred.col(c), truth.col(c)));
      if (!std::isfinite(v)) throw Error("the metric overflows at " + trackStep(k, t) + ": coordinates too large");
      s.add(v);
    }
  }
  const double mean = s.value() / static_cast<double>(finalOnly ? n : n * horizon);
  if (!std::isfinite(mean)) throw Error("the metric's sum overflows: coordinates too large");
  return mean;
}

}  // namespace detail
}  // namespace bboxpred

BBOXPRED_WARNINGS_POP
