// bboxpred — how well predicted standard deviations fit the residuals: the share of true
// coordinates within ±1σ and ±2σ of the prediction (per step and overall), the mean σ
// (the sharpness) and the negative log-likelihoods of a Gaussian and of a Laplace of
// standard deviation σ. docs/metrics.md,
// "Uncertainty". Every coordinate of a box counts (x, y, z, w, h, d in 3D, metres;
// x, y, w, h in 2D, pixels).
#pragma once

#include <bboxpred/detail/shortest.hpp>
#include <bboxpred/detail/warnings.hpp>
#include <bboxpred/error.hpp>
#include <bboxpred/limits.hpp>
#include <bboxpred/prediction.hpp>

#include <Eigen/Core>

#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

BBOXPRED_WARNINGS_PUSH

namespace bboxpred {

namespace detail {
struct AccumulatorCodec;  // metrics_state.hpp
}

struct UncertaintyMetrics {
  double within1 = 0, within2 = 0;  ///< shares of coordinates with |true − predicted| <= σ, <= 2σ
  double meanStd = 0;               ///< mean σ over coordinates
  double gaussianNll = 0;           ///< mean of log σ + r² / (2σ²) + log(2π) / 2
  double laplaceNll = 0;            ///< mean of log(2β) + |r| / β, β = σ / √2 (the Laplace of std σ)
  std::int64_t count = 0;           ///< coordinates (tracks × steps × D)
  Eigen::Index horizon = 0;
  Eigen::VectorXd perStepWithin1, perStepWithin2, perStepMeanStd;  ///< [horizon]
};

/// A streaming, mergeable accumulator of UncertaintyMetrics over tracks of `horizon`
/// steps. The sums are in double, per step.
class UncertaintyAccumulator {
 public:
  explicit UncertaintyAccumulator(Eigen::Index horizon) : T_(horizon) {
    detail::checkLimit("UncertaintyAccumulator: horizon", horizon, Limits().maxSteps, "maxSteps");
    steps_.assign(std::size_t(horizon), {});
  }

  Eigen::Index horizon() const { return T_; }

  /// D x (n * horizon) predicted boxes, their σ and the true boxes; σ must be finite
  /// and > 0, the boxes finite. Throws Error naming the track and step; nothing is
  /// added then.
  template <typename DP, typename DS, typename DT>
  void add(const Eigen::MatrixBase<DP>& pred, const Eigen::MatrixBase<DS>& std, const Eigen::MatrixBase<DT>& truth,
           Eigen::Index firstTrack = 0) {
    if (pred.rows() != truth.rows() || std.rows() != truth.rows() || pred.cols() != truth.cols() ||
        std.cols() != truth.cols() || truth.cols() % T_)
      throw Error("uncertainty metrics: predicted boxes, σ and true boxes must all be D x (n * " + std::to_string(T_) +
                  ")");
    for (Eigen::Index c = 0; c < truth.cols(); ++c)
      for (Eigen::Index d = 0; d < truth.rows(); ++d) {
        const double s = double(std(d, c)), r = double(truth(d, c)) - double(pred(d, c));
        if (!(std::isfinite(s) && s > 0) || !std::isfinite(r) || !std::isfinite(r * r / (s * s)))
          throw Error("uncertainty metrics: track " + std::to_string(firstTrack + c / T_) + ", step " +
                      std::to_string(c % T_) + ", coordinate " + std::to_string(d) + ": " + whatOverflows(r, s));
      }
    for (Eigen::Index c = 0; c < truth.cols(); ++c) {
      Step& st = steps_[std::size_t(c % T_)];
      for (Eigen::Index d = 0; d < truth.rows(); ++d) {
        const double s = double(std(d, c)), r = std::abs(double(truth(d, c)) - double(pred(d, c)));
        st.count += 1;
        st.within1 += r <= s ? 1 : 0;
        st.within2 += r <= 2 * s ? 1 : 0;
        st.std += s;
        st.nll += std::log(s) + r * r / (2 * s * s);
        st.laplace += std::log(s) + std::sqrt(2.0) * r / s;
      }
    }
  }

  void merge(const UncertaintyAccumulator& o) {
    if (o.T_ != T_) throw Error("UncertaintyAccumulator::merge: horizons differ");
    for (std::size_t t = 0; t < steps_.size(); ++t) {
      Step& a = steps_[t];
      const Step& b = o.steps_[t];
      a.count += b.count, a.within1 += b.within1, a.within2 += b.within2, a.std += b.std, a.nll += b.nll;
      a.laplace += b.laplace;
    }
  }

  UncertaintyMetrics finalize() const {
    UncertaintyMetrics m;
    m.horizon = T_;
    m.perStepWithin1.resize(T_), m.perStepWithin2.resize(T_), m.perStepMeanStd.resize(T_);
    double within1 = 0, within2 = 0, std = 0, nll = 0, laplace = 0;
    for (Eigen::Index t = 0; t < T_; ++t) {
      const Step& s = steps_[std::size_t(t)];
      if (s.count == 0) throw Error("uncertainty metrics: no tracks");
      m.count += s.count;
      within1 += double(s.within1), within2 += double(s.within2), std += s.std, nll += s.nll, laplace += s.laplace;
      m.perStepWithin1(t) = double(s.within1) / double(s.count);
      m.perStepWithin2(t) = double(s.within2) / double(s.count);
      m.perStepMeanStd(t) = s.std / double(s.count);
    }
    const double n = double(m.count);
    m.within1 = within1 / n, m.within2 = within2 / n, m.meanStd = std / n;
    m.gaussianNll = nll / n + 0.5 * std::log(2 * 3.14159265358979323846);
    m.laplaceNll = laplace / n + 0.5 * std::log(2.0);  // log(2β) = log σ + log √2
    return m;
  }

 private:
  friend struct detail::AccumulatorCodec;

  // Why a residual r = true − predicted and its σ = s cannot be scored: σ, r itself, or
  // the squared standardized residual (r / σ)² of the likelihoods (r = 1e308, or σ =
  // 1e-308, with both finite).
  static std::string whatOverflows(double r, double s) {
    if (!(std::isfinite(s) && s > 0)) return "σ is not finite and > 0";
    if (!std::isfinite(r)) return "the residual (true - predicted) is not finite";
    return "the squared standardized residual, (residual / σ)², overflows (residual " + detail::shortest(r) + ", σ " +
           detail::shortest(s) + ")";
  }

  struct Step {
    std::int64_t count = 0, within1 = 0, within2 = 0;
    double std = 0, nll = 0, laplace = 0;
  };
  Eigen::Index T_;
  std::vector<Step> steps_;
};

}  // namespace bboxpred

BBOXPRED_WARNINGS_POP
