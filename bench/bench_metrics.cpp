// Throughput of the metrics over 10^6 (prediction, ground truth) box pairs, reported as
// items (pairs) per second. tools/bench_metrics_numpy.py times the NumPy port of the
// public code on the same count; scripts/bench_metrics.sh runs both.
#include <bboxpred/metrics.hpp>
#include <bboxpred/oriented_iou.hpp>

#include <benchmark/benchmark.h>

#include <random>

namespace {

constexpr Eigen::Index kTracks = 62500, kHorizon = 16, kPairs = kTracks * kHorizon;  // 10^6

template <typename Scalar>
struct Data {
  bboxpred::TrackBatch<Scalar> pred, truth;
  Eigen::Matrix<Scalar, 1, Eigen::Dynamic> yawPred, yawTruth;
};

/// Pedestrian-like boxes and predictions near them (most IoUs positive), fixed seed.
template <typename Scalar>
const Data<Scalar>& data() {
  static const Data<Scalar> d = [] {
    Data<Scalar> r;
    std::mt19937_64 rng(42);
    std::uniform_real_distribution<double> x(-10, 10), z(5, 40), w(0.4, 0.9), h(1.4, 1.9), yaw(-3.14, 3.14);
    std::normal_distribution<double> noise(0, 0.2);
    r.pred.resize(6, kPairs);
    r.truth.resize(6, kPairs);
    r.yawPred.resize(kPairs);
    r.yawTruth.resize(kPairs);
    for (Eigen::Index i = 0; i < kPairs; ++i) {
      const double t[6] = {x(rng), noise(rng), z(rng), w(rng), h(rng), w(rng)};
      for (int a = 0; a < 6; ++a) {
        r.truth(a, i) = static_cast<Scalar>(t[a]);
        r.pred(a, i) = static_cast<Scalar>(a < 3 ? t[a] + noise(rng) : t[a] * (1 + 0.3 * noise(rng)));
      }
      r.yawTruth(i) = static_cast<Scalar>(yaw(rng));
      r.yawPred(i) = static_cast<Scalar>(r.yawTruth(i) + noise(rng));
    }
    return r;
  }();
  return d;
}

template <typename Scalar>
void BM_CenterDistance(benchmark::State& state) {
  const auto& d = data<Scalar>();
  for (auto _ : state) {
    Scalar s = 0;
    for (Eigen::Index i = 0; i < kPairs; ++i) s += bboxpred::centerDistance(d.pred.col(i), d.truth.col(i));
    benchmark::DoNotOptimize(s);
  }
  state.SetItemsProcessed(state.iterations() * kPairs);
}

template <typename Scalar>
void BM_Iou3(benchmark::State& state) {
  const auto& d = data<Scalar>();
  for (auto _ : state) {
    Scalar s = 0;
    for (Eigen::Index i = 0; i < kPairs; ++i) s += bboxpred::iou3(d.pred.col(i), d.truth.col(i));
    benchmark::DoNotOptimize(s);
  }
  state.SetItemsProcessed(state.iterations() * kPairs);
}

/// ADE, FDE, AIOU and FIOU with the batch functions (compensated pooled means).
template <typename Scalar>
void BM_AdeFdeAiouFiou(benchmark::State& state) {
  const auto& d = data<Scalar>();
  for (auto _ : state) {
    double r = bboxpred::ade(d.pred, d.truth, kHorizon) + bboxpred::fde(d.pred, d.truth, kHorizon) +
               bboxpred::aiou(d.pred, d.truth, kHorizon) + bboxpred::fiou(d.pred, d.truth, kHorizon);
    benchmark::DoNotOptimize(r);
  }
  state.SetItemsProcessed(state.iterations() * kPairs);
}

/// Everything (ADE, FDE, AIOU, FIOU, per-step curves, size errors, degenerate counts)
/// through the streaming accumulator; arg 0 = pooled, B > 0 = batch mean of B tracks.
template <typename Scalar>
void BM_Accumulator(benchmark::State& state) {
  const auto& d = data<Scalar>();
  const bboxpred::MetricsOptions opt = state.range(0) > 0
                                           ? bboxpred::MetricsOptions::reference(state.range(0))
                                           : bboxpred::MetricsOptions{};
  for (auto _ : state) {
    bboxpred::MetricsAccumulator<Scalar> acc(kHorizon, opt);
    acc.add(d.pred, d.truth);
    const bboxpred::Metrics m = acc.finalize();
    benchmark::DoNotOptimize(m.ade);
  }
  state.SetItemsProcessed(state.iterations() * kPairs);
}

template <typename Scalar>
void BM_OrientedIou(benchmark::State& state) {
  const auto& d = data<Scalar>();
  for (auto _ : state) {
    Scalar s = 0;
    for (Eigen::Index i = 0; i < kPairs; ++i) {
      const bboxpred::OrientedBox3<Scalar> a(d.pred.col(i).template head<3>(),
                                             d.pred.col(i).template tail<3>(), d.yawPred(i));
      const bboxpred::OrientedBox3<Scalar> b(d.truth.col(i).template head<3>(),
                                             d.truth.col(i).template tail<3>(), d.yawTruth(i));
      s += bboxpred::orientedIou(a, b);
    }
    benchmark::DoNotOptimize(s);
  }
  state.SetItemsProcessed(state.iterations() * kPairs);
}

}  // namespace

BENCHMARK_TEMPLATE(BM_CenterDistance, double)->Unit(benchmark::kMillisecond);
BENCHMARK_TEMPLATE(BM_CenterDistance, float)->Unit(benchmark::kMillisecond);
BENCHMARK_TEMPLATE(BM_Iou3, double)->Unit(benchmark::kMillisecond);
BENCHMARK_TEMPLATE(BM_Iou3, float)->Unit(benchmark::kMillisecond);
BENCHMARK_TEMPLATE(BM_AdeFdeAiouFiou, double)->Unit(benchmark::kMillisecond);
BENCHMARK_TEMPLATE(BM_Accumulator, double)->Arg(0)->Arg(100)->Unit(benchmark::kMillisecond);
BENCHMARK_TEMPLATE(BM_Accumulator, float)->Arg(0)->Unit(benchmark::kMillisecond);
BENCHMARK_TEMPLATE(BM_OrientedIou, double)->Unit(benchmark::kMillisecond);
