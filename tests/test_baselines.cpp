#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <doctest/doctest.h>

#include <bboxpred/baselines.hpp>
#include <bboxpred/metrics.hpp>

#include <cmath>
#include <random>

using namespace bboxpred;
using Batch = TrackBatch<double>;

namespace {

/// Two tracks of 3 observed steps; track 0 moves +1 m/frame in x and grows 0.1 m/frame
/// in w, track 1 moves -0.5 m/frame in z.
Batch observed() {
  Batch o(6, 6);
  for (int t = 0; t < 3; ++t) {
    o.col(t) << 1.0 + t, 2, 10, 0.5 + 0.1 * t, 1.7, 0.4;
    o.col(3 + t) << -3, 1, 20 - 0.5 * t, 0.6, 1.8, 0.5;
  }
  return o;
}

}  // namespace

TEST_CASE("Zero-Vel repeats the last observed box") {
  const Batch o = observed();
  const Prediction<double> p = ZeroVelocity<double>().predict(o, 3, 4);
  REQUIRE(p.boxes.rows() == 6);
  REQUIRE(p.boxes.cols() == 8);
  CHECK(p.attributes.size() == 0);
  for (int t = 0; t < 4; ++t) {
    CHECK(p.boxes.col(t) == o.col(2));
    CHECK(p.boxes.col(4 + t) == o.col(5));
  }
  // Perfect when the pedestrian stands still.
  Batch still(6, 3);
  still.colwise() = o.col(5);
  const Prediction<double> q = ZeroVelocity<double>().predict(still, 3, 5);
  Batch truth(6, 5);
  truth.colwise() = o.col(5);
  CHECK(ade(q.boxes, truth, 5) == 0.0);
  CHECK(aiou(q.boxes, truth, 5) == doctest::Approx(1.0));
}

TEST_CASE("constant velocity: last velocity, window mean, sizes, clamp") {
  const Batch o = observed();
  const Prediction<double> p = ConstantVelocity<double>().predict(o, 3, 2);
  REQUIRE(p.boxes.cols() == 4);
  Eigen::Matrix<double, 6, 1> e;
  e << 4, 2, 10, 0.7, 1.7, 0.4;  // x 3 + 1, size kept
  CHECK(p.boxes.col(0).isApprox(e));
  e << 5, 2, 10, 0.7, 1.7, 0.4;
  CHECK(p.boxes.col(1).isApprox(e));
  e << -3, 1, 18.5, 0.6, 1.8, 0.5;
  CHECK(p.boxes.col(2).isApprox(e));
  e << -3, 1, 18.0, 0.6, 1.8, 0.5;
  CHECK(p.boxes.col(3).isApprox(e));

  ConstantVelocity<double>::Options opt;
  opt.extrapolateSize = true;
  opt.window = 2;
  const Prediction<double> s = ConstantVelocity<double>(opt).predict(o, 3, 1);
  e << 4, 2, 10, 0.8, 1.7, 0.4;
  CHECK(s.boxes.col(0).isApprox(e));

  // Non-uniform motion: the window mean differs from the last velocity.
  Batch acc(6, 3);
  for (int t = 0; t < 3; ++t) acc.col(t) << t * t, 0, 0, 1, 1, 1;  // x = 0, 1, 4
  opt = {};
  opt.window = 2;
  CHECK(ConstantVelocity<double>(opt).predict(acc, 3, 1).boxes(0, 0) == doctest::Approx(6.0));
  CHECK(ConstantVelocity<double>().predict(acc, 3, 1).boxes(0, 0) == doctest::Approx(7.0));

  // Clamp of x, y to [-100, 100], off by default.
  Batch far(6, 2);
  far.col(0) << 90, -90, 50, 1, 1, 1;
  far.col(1) << 99, -99, 60, 1, 1, 1;
  CHECK(ConstantVelocity<double>().predict(far, 2, 3).boxes(0, 2) == doctest::Approx(126.0));
  opt = {};
  opt.clampXY = true;
  const Batch c = ConstantVelocity<double>(opt).predict(far, 2, 3).boxes;
  CHECK(c(0, 2) == 100.0);
  CHECK(c(1, 2) == -100.0);
  CHECK(c(2, 2) == doctest::Approx(90.0));  // z is not clamped
  ZeroVelocity<double>::Options zo;
  zo.clampXY = true;
  zo.clampLimit = 95;
  CHECK(ZeroVelocity<double>(zo).predict(far, 2, 1).boxes(0, 0) == 95.0);
}

TEST_CASE("allocation-free overload writes into a caller's block") {
  const Batch o = observed();
  Batch big = Batch::Constant(6, 20, -1.0);
  ZeroVelocity<double>().predict(o, 3, 4, big.middleCols(5, 8));
  CHECK(big.col(4) == Batch::Constant(6, 1, -1.0));
  CHECK(big.col(5) == o.col(2));
  CHECK(big.col(12) == o.col(5));
  CHECK(big.col(13) == Batch::Constant(6, 1, -1.0));
  // Float instantiation, map input.
  const Eigen::MatrixXf of = o.cast<float>();
  Eigen::MatrixXf out(6, 4);
  ConstantVelocity<float>().predict(of, 3, 2, out);
  CHECK(out(0, 1) == doctest::Approx(5.0f));
}

TEST_CASE("bad shapes are rejected with an Error") {
  const Batch o = observed();
  Batch out(6, 7);
  CHECK_THROWS_AS(ZeroVelocity<double>().predict(o, 3, 4, out), Error);
  CHECK_THROWS_AS(ZeroVelocity<double>().predict(o, 4, 4), Error);
  CHECK_THROWS_AS(ZeroVelocity<double>().predict(o, 3, 0), Error);
  CHECK_THROWS_AS(ZeroVelocity<double>().predict(Batch(5, 6), 3, 1), Error);
  ConstantVelocity<double>::Options opt;
  opt.window = 3;
  CHECK_THROWS_WITH_AS(ConstantVelocity<double>(opt).predict(o, 3, 1),
                       doctest::Contains("at least 4 observed steps"), Error);
  opt.window = 0;
  CHECK_THROWS_AS(ConstantVelocity<double>{opt}, Error);
  CHECK_THROWS_AS(ConstantVelocity<double>().predict(Batch(6, 2), 1, 1), Error);
}

TEST_CASE("constant velocity refuses an extrapolation that overflows, naming the pedestrian") {
  // Two pedestrians: the first ordinary, the second finite but moving by 1.5e308 a step.
  Batch o = Batch::Zero(6, 4);
  o.block(3, 0, 3, 4).setOnes();
  o(0, 2) = -0.75e308;
  o(0, 3) = 0.75e308;
  CHECK_THROWS_WITH_AS(ConstantVelocity<double>().predict(o, 2, 2),
                       doctest::Contains("pedestrian 1: the extrapolation overflows"), Error);
  // float: the same in its own range; one step still fits, two do not.
  TrackBatch<float> f = TrackBatch<float>::Ones(6, 2);
  f(1, 0) = 0.0f;
  f(1, 1) = 1.5e38f;
  CHECK(std::isfinite(ConstantVelocity<float>().predict(f, 2, 1).boxes(1, 0)));
  CHECK_THROWS_WITH_AS(ConstantVelocity<float>().predict(f, 2, 2), doctest::Contains("pedestrian 0"), Error);
}

TEST_CASE("constant velocity is exact on uniformly moving pedestrians") {
  std::mt19937 rng(3);
  std::normal_distribution<double> g(0, 1);
  const int n = 50, obs = 4, hor = 6;
  Batch o(6, n * obs), truth(6, n * hor);
  for (int k = 0; k < n; ++k) {
    Eigen::VectorXd p0(6), v(6);  // dynamic: GCC 12 warns falsely on 6-vector packets
    p0 << g(rng), g(rng), 10 + g(rng), 0.6, 1.7, 0.5;
    v << 0.1 * g(rng), 0, 0.1 * g(rng), 0, 0, 0;
    for (int t = 0; t < obs; ++t) o.col(k * obs + t) = p0 + t * v;
    for (int t = 0; t < hor; ++t) truth.col(k * hor + t) = p0 + (obs + t) * v;
  }
  const Batch p = ConstantVelocity<double>().predict(o, obs, hor).boxes;
  CHECK(ade(p, truth, hor) < 1e-12);
  CHECK(fiou(p, truth, hor) == doctest::Approx(1.0).epsilon(1e-9));
  // Zero-Vel is worse on the same data.
  CHECK(ade(ZeroVelocity<double>().predict(o, obs, hor).boxes, truth, hor) > 0.01);
}
