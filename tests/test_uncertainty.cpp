// The "uncertainty" metadata: σ = a + b · observed speed per step and coordinate, in
// Prediction::std; a file without it predicts no std; hostile values are refused
// naming the file and key.
#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <doctest/doctest.h>

#include "crafted.hpp"

#include <bboxpred/pvlstm.hpp>
#include <bboxpred/tracker.hpp>
#include <bboxpred/uncertainty_metrics.hpp>

#include <random>

using namespace bboxpred;
using crafted::RawFile;
using crafted::TempFile;
using nlohmann::json;

namespace {

// Coefficients [H][D] with distinct entries, so that a transposed read shows.
json coefficients(Eigen::Index h, Eigen::Index d, double base) {
  json m = json::array();
  for (Eigen::Index s = 0; s < h; ++s) {
    json row = json::array();
    for (Eigen::Index c = 0; c < d; ++c) row.push_back(base * (1 + double(s)) + 0.01 * double(c));
    m.push_back(row);
  }
  return m;
}

json uncertainty(Eigen::Index h, Eigen::Index d) {
  return {{"version", 1}, {"model", "affine_speed"}, {"distribution", "laplace"},
          {"a", coefficients(h, d, 0.1)}, {"b", coefficients(h, d, 0.5)}};
}

std::string withUncertainty(const std::string& fixture, const json& u) {
  RawFile f = RawFile::read(fixture);
  f.meta()["uncertainty"] = u.is_string() ? u.get<std::string>() : u.dump();
  return f.bytes();
}

TrackBatch<float> walking(Eigen::Index n, Eigen::Index observe, int dim, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1, 1);
  TrackBatch<float> obs(dim, n * observe);
  for (Eigen::Index k = 0; k < n; ++k) {
    Eigen::VectorXf v = Eigen::VectorXf::Zero(dim), at = Eigen::VectorXf::Zero(dim);
    for (int a = 0; a < dim / 2; ++a) v(a) = (dim == 4 ? 10.f : 0.5f) * u(rng), at(a) = (dim == 4 ? 500.f : 2.f) + u(rng);
    for (int a = dim / 2; a < dim; ++a) at(a) = dim == 4 ? 80.f : 1.f;
    for (Eigen::Index t = 0; t < observe; ++t) obs.col(k * observe + t) = at + float(t) * v;
  }
  return obs;
}

}  // namespace

TEST_CASE("std = a + b * the last observed centre displacement, per step and coordinate") {
  for (const std::string& fixture : {crafted::kFixture, crafted::kFixture2D}) {
    CAPTURE(fixture);
    const auto plain = PVLSTM<float>::load(fixture);
    const Eigen::Index H = plain.config().horizon, D = plain.config().boxDim(), T = std::max<Eigen::Index>(plain.config().observe, 2);
    const TempFile file(withUncertainty(fixture, uncertainty(H, D)));
    const auto model = PVLSTM<float>::load(file.path);
    REQUIRE(model.uncertainty().has_value());
    CHECK(model.uncertainty()->distribution == "laplace");
    const TrackBatch<float> obs = walking(5, T, int(D), 3);
    const Prediction<float> p = model.predict(obs, T), q = plain.predict(obs, T);
    CHECK(q.std.size() == 0);  // no "uncertainty": no std
    CHECK(p.boxes == q.boxes);  // and the boxes are the same
    REQUIRE(p.std.rows() == D);
    REQUIRE(p.std.cols() == 5 * H);
    for (Eigen::Index k = 0; k < 5; ++k) {
      const auto last = obs.col(k * T + T - 1).head(D / 2), before = obs.col(k * T + T - 2).head(D / 2);
      const double speed = (last - before).cast<double>().norm();
      for (Eigen::Index h = 0; h < H; ++h)
        for (Eigen::Index d = 0; d < D; ++d) {
          const double want = (0.1 * double(1 + h) + 0.01 * double(d)) + (0.5 * double(1 + h) + 0.01 * double(d)) * speed;
          CHECK(p.std(d, k * H + h) == doctest::Approx(want).epsilon(1e-6));
        }
    }
    // A shorter horizon takes the first steps; a longer one than fitted gives no std.
    const Prediction<float> shortP = model.predict(obs, T, H - 1);
    CHECK(shortP.std.cols() == 5 * (H - 1));
    CHECK(shortP.std(0, H - 2) == p.std(0, H - 2));
    CHECK(model.predict(obs, T, H + 1).std.size() == 0);
    // A reused Prediction is refilled in place (the hot path allocates nothing).
    Prediction<float> reused = p;
    auto ws = model.makeWorkspace(5);
    const float* data = reused.std.data();
    model.predict(obs, T, H, ws, reused);
    CHECK(reused.std.data() == data);
    CHECK(reused.std == p.std);
  }
}

TEST_CASE("hostile 'uncertainty' metadata is refused, naming the file and key") {
  const auto plain = PVLSTM<float>::load(crafted::kFixture);
  const Eigen::Index H = plain.config().horizon, D = 6;
  const auto refused = [&](const json& u, const char* why) {
    const std::string msg = crafted::loadError(withUncertainty(crafted::kFixture, u));
    CHECK_MESSAGE(msg.find("metadata 'uncertainty'") != std::string::npos, msg);
    CHECK_MESSAGE(msg.find(why) != std::string::npos, msg);
  };
  json u = uncertainty(H, D);
  u["a"][0][0] = -1.0;
  refused(u, "is not a finite number > 0");
  u = uncertainty(H, D);
  u["a"][1][2] = 0.0;
  refused(u, "step 1 coordinate 2");
  u = uncertainty(H, D);
  u["b"][0][0] = -0.5;
  refused(u, "is not a finite number >= 0");
  u = uncertainty(H, D);
  u["b"][0][0] = 1e300;
  refused(u, "at most 1e12");
  u = uncertainty(H, D);
  u["b"][0][0] = "NaN";
  refused(u, "coordinate 0");
  refused(json("{\"version\": 1, \"model\": \"affine_speed\", \"distribution\": \"laplace\", \"a\": [[NaN]]}"), "JSON");
  u = uncertainty(H, 4);  // 2D coefficients for 3D boxes
  refused(u, "is not 6 numbers");
  u = uncertainty(H, D);
  u["b"] = coefficients(H + 1, D, 0.5);
  refused(u, "steps and 'b'");
  u = uncertainty(H, D);
  u["a"] = json::array();
  refused(u, "is not [H][6]");
  u = uncertainty(H, D);
  u["a"] = coefficients(2000, D, 0.1);  // beyond Limits::maxSteps
  refused(u, "maxSteps");
  u = uncertainty(H, D);
  u["version"] = 2;
  refused(u, "version");
  u = uncertainty(H, D);
  u["model"] = "gaussian_process";
  refused(u, "unknown");
  u = uncertainty(H, D);
  u.erase("distribution");
  refused(u, "'distribution'");
  refused(json("[1, 2]"), "not a JSON object");
  refused(json(""), "metadata 'uncertainty'");
}

TEST_CASE("predictStd refuses shapes it was not fitted for") {
  Uncertainty u;
  u.a = Eigen::MatrixXd::Constant(6, 3, 0.1);
  u.b = Eigen::MatrixXd::Constant(6, 3, 0.2);
  const TrackBatch<float> obs = walking(2, 4, 6, 1);
  TrackBatch<float> out(6, 2 * 3);
  predictStd<float>(u, obs, 4, 3, out);
  CHECK(out.minCoeff() >= 0.1f);
  TrackBatch<float> wrong(6, 2 * 4);
  CHECK_THROWS_AS(predictStd<float>(u, obs, 4, 4, wrong), Error);
  CHECK_THROWS_AS(predictStd<float>(u, obs, 1, 3, out), Error);
  // A σ beyond float's range is clamped to its largest value, not converted.
  u.b.setConstant(1e12);
  TrackBatch<float> huge = walking(2, 4, 6, 1) * 1e30f;
  predictStd<float>(u, huge, 4, 3, out);
  CHECK(out.allFinite());
}

TEST_CASE("a Tracker carries the std of its predictions") {
  const auto plain = PVLSTM<float>::load(crafted::kFixture2D);
  const Eigen::Index H = plain.config().horizon, D = 4, T = plain.config().observe;
  const TempFile file(withUncertainty(crafted::kFixture2D, uncertainty(H, D)));
  auto model = std::make_shared<const PVLSTM<float>>(PVLSTM<float>::load(file.path));
  TrackerOptions o;
  o.fps = 30;
  Tracker<float> tracker(model, o);
  const TrackBatch<float> obs = walking(3, T, 4, 9);
  const std::vector<std::int64_t> ids{7, 8, 9};
  for (Eigen::Index t = 0; t < T; ++t) {
    TrackBatch<float> boxes(4, 3);
    for (int k = 0; k < 3; ++k) boxes.col(k) = obs.col(k * T + t);
    const TrackerFrame<float>& f = tracker.update(double(t) / 30, ids, boxes);
    if (t + 1 < T) CHECK(f.size() == 0);
  }
  const TrackerFrame<float>& f = tracker.frame();
  REQUIRE(f.size() == 3);
  const Prediction<float> p = model->predict(f.observed(), T);
  REQUIRE(f.std().cols() == 3 * H);
  CHECK(TrackBatch<float>(f.std()) == p.std);
  // Without "uncertainty", no std.
  Tracker<float> bare(std::make_shared<const PVLSTM<float>>(PVLSTM<float>::load(crafted::kFixture2D)), o);
  CHECK(bare.frame().std().cols() == 0);
}

TEST_CASE("uncertainty metrics: coverage, sharpness and Gaussian NLL, mergeable") {
  std::mt19937 rng(11);
  std::normal_distribution<double> g(0, 1);
  std::uniform_real_distribution<double> u(0.2, 2);
  const Eigen::Index T = 4, n = 50, D = 6;
  TrackBatch<double> pred(D, n * T), sd(D, n * T), truth(D, n * T);
  for (Eigen::Index c = 0; c < n * T; ++c)
    for (Eigen::Index d = 0; d < D; ++d) pred(d, c) = g(rng), sd(d, c) = u(rng), truth(d, c) = pred(d, c) + sd(d, c) * 1.3 * g(rng);
  UncertaintyAccumulator whole(T), a(T), b(T);
  whole.add(pred, sd, truth);
  a.add(pred.leftCols(20 * T), sd.leftCols(20 * T), truth.leftCols(20 * T));
  b.add(pred.rightCols(30 * T), sd.rightCols(30 * T), truth.rightCols(30 * T), 20);
  b.merge(a);
  const UncertaintyMetrics m = whole.finalize(), merged = b.finalize();
  // The definitions, written out.
  double in1 = 0, in2 = 0, nll = 0, mean = 0, laplace = 0;
  std::vector<double> step1(T, 0);
  for (Eigen::Index c = 0; c < n * T; ++c)
    for (Eigen::Index d = 0; d < D; ++d) {
      const double r = truth(d, c) - pred(d, c), s = sd(d, c);
      in1 += std::abs(r) <= s, in2 += std::abs(r) <= 2 * s, mean += s;
      step1[std::size_t(c % T)] += std::abs(r) <= s;
      nll += 0.5 * std::log(2 * M_PI * s * s) + r * r / (2 * s * s);
      const double beta = s / std::sqrt(2.0);
      laplace += std::log(2 * beta) + std::abs(r) / beta;
    }
  const double count = double(n * T * D);
  CHECK(m.count == n * T * D);
  CHECK(m.within1 == doctest::Approx(in1 / count).epsilon(1e-12));
  CHECK(m.within2 == doctest::Approx(in2 / count).epsilon(1e-12));
  CHECK(m.meanStd == doctest::Approx(mean / count).epsilon(1e-12));
  CHECK(m.gaussianNll == doctest::Approx(nll / count).epsilon(1e-12));
  CHECK(m.laplaceNll == doctest::Approx(laplace / count).epsilon(1e-12));
  CHECK(m.perStepWithin1(2) == doctest::Approx(step1[2] / double(n * D)).epsilon(1e-12));
  CHECK(merged.within1 == m.within1);
  CHECK(merged.gaussianNll == doctest::Approx(m.gaussianNll).epsilon(1e-13));
  // σ must be finite and > 0; an error names the track, and adds nothing.
  TrackBatch<double> bad = sd.leftCols(2 * T);
  bad(3, T + 1) = 0;
  UncertaintyAccumulator c(T);
  CHECK_THROWS_WITH_AS(c.add(pred.leftCols(2 * T), bad, truth.leftCols(2 * T), 7),
                       doctest::Contains("track 8, step 1, coordinate 3: σ is not finite and > 0"), Error);
  bad(3, T + 1) = std::nan("");
  CHECK_THROWS_AS(c.add(pred.leftCols(2 * T), bad, truth.leftCols(2 * T)), Error);
  // A finite residual whose standardized square overflows is named as that, not as a
  // non-finite residual: a 1e308 box, or a 1e-308 σ.
  TrackBatch<double> far = truth.leftCols(T), tiny = sd.leftCols(T);
  far(0, 1) = pred(0, 1) + 1e308;
  CHECK_THROWS_WITH_AS(c.add(pred.leftCols(T), sd.leftCols(T), far),
                       doctest::Contains("step 1, coordinate 0: the squared standardized residual, (residual / σ)², "
                                         "overflows (residual 1e+308"), Error);
  tiny(2, 0) = 1e-308;
  far = truth.leftCols(T);
  far(2, 0) = pred(2, 0) + 1;
  CHECK_THROWS_WITH_AS(c.add(pred.leftCols(T), tiny, far),
                       doctest::Contains("step 0, coordinate 2: the squared standardized residual, (residual / σ)², "
                                         "overflows (residual 1, σ 1e-308)"), Error);
  far(2, 0) = -1e308, far(1, 0) = 1e308;
  TrackBatch<double> opposite = pred.leftCols(T);
  opposite(1, 0) = -1e308;
  CHECK_THROWS_WITH_AS(c.add(opposite, sd.leftCols(T), far),
                       doctest::Contains("step 0, coordinate 1: the residual (true - predicted) is not finite"), Error);
  CHECK_THROWS_WITH_AS(c.finalize(), doctest::Contains("no tracks"), Error);
  CHECK_THROWS_AS(c.add(pred.leftCols(2 * T), sd.leftCols(T), truth.leftCols(2 * T)), Error);
  CHECK_THROWS_AS(UncertaintyAccumulator(3).merge(c), Error);
}
