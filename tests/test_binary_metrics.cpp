// Binary (intention) metrics against their definitions written plainly: AUC as the
// pairwise win rate, AP by a sweep of thresholds, the threshold metrics from counts.
// tests/test_python.py checks the same against scikit-learn.
#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <bboxpred/binary_metrics.hpp>

#include <doctest/doctest.h>

#include <random>
#include <set>

using namespace bboxpred;

namespace {

double pairwiseAuc(const Eigen::VectorXd& s, const Eigen::VectorXd& l) {
  double wins = 0, pairs = 0;
  for (Eigen::Index i = 0; i < s.size(); ++i)
    for (Eigen::Index j = 0; j < s.size(); ++j)
      if (l[i] == 1 && l[j] == 0) {
        wins += s[i] > s[j] ? 1 : s[i] == s[j] ? 0.5 : 0;
        pairs += 1;
      }
  return wins / pairs;
}

double sweptAp(const Eigen::VectorXd& s, const Eigen::VectorXd& l) {
  std::set<double, std::greater<double>> thresholds(s.data(), s.data() + s.size());
  const double positives = l.sum();
  double ap = 0, previousRecall = 0;
  for (const double t : thresholds) {
    double tp = 0, predicted = 0;
    for (Eigen::Index i = 0; i < s.size(); ++i)
      if (s[i] >= t) predicted += 1, tp += l[i];
    const double recall = tp / positives;
    ap += (recall - previousRecall) * tp / predicted;
    previousRecall = recall;
  }
  return ap;
}

}  // namespace

TEST_CASE("AUC and AP equal their plain definitions, with ties") {
  std::mt19937 rng(7);
  for (int rep = 0; rep < 40; ++rep) {
    const int n = 5 + rep * 7, levels = 2 + rep % 9;
    Eigen::VectorXd s(n), l(n);
    for (int i = 0; i < n; ++i) {
      s[i] = double(rng() % unsigned(levels)) / levels;
      l[i] = rng() % 4 == 0 || i == 0 ? 1 : 0;
    }
    l[1] = 0;
    const auto m = binaryMetrics(s, l);
    REQUIRE(m.auc);
    CHECK(*m.auc == doctest::Approx(pairwiseAuc(s, l)).epsilon(1e-12));
    CHECK(*m.averagePrecision == doctest::Approx(sweptAp(s, l)).epsilon(1e-12));
  }
}

TEST_CASE("threshold metrics: score > threshold is positive, zero_division = 1") {
  const Eigen::VectorXd s = (Eigen::VectorXd(6) << 0.9, 0.5, 0.6, 0.1, 0.7, 0.2).finished();
  const Eigen::VectorXd l = (Eigen::VectorXd(6) << 1, 1, 0, 0, 1, 0).finished();
  const auto m = binaryMetrics(s, l);  // predicted 1, 0, 1, 0, 1, 0: tp 2, fp 1, fn 1, tn 2
  CHECK(m.truePositives == 2);
  CHECK(m.falsePositives == 1);
  CHECK(m.precision == doctest::Approx(2.0 / 3));
  CHECK(m.recall == doctest::Approx(2.0 / 3));
  CHECK(m.f1 == doctest::Approx(2.0 / 3));
  CHECK(m.balancedAccuracy == doctest::Approx(2.0 / 3));
  CHECK(m.accuracy == doctest::Approx(4.0 / 6));
  const auto none = binaryMetrics(s, l, 0.95);  // nothing predicted positive
  CHECK(none.precision == 1.0);
  CHECK(none.recall == 0.0);
  CHECK(none.f1 == 0.0);
  const Eigen::VectorXd zeros = Eigen::VectorXd::Zero(6);
  const auto negatives = binaryMetrics(s, zeros);
  CHECK_FALSE(negatives.auc);
  CHECK_FALSE(negatives.averagePrecision);
  CHECK(negatives.recall == 1.0);
  CHECK(negatives.balancedAccuracy == doctest::Approx(0.5));  // the negatives' recall alone
}

TEST_CASE("bad binary input is an Error naming the sample") {
  Eigen::VectorXd s = Eigen::VectorXd::Constant(3, 0.5), l = Eigen::VectorXd::Zero(3);
  CHECK_THROWS_WITH_AS(binaryMetrics(s, Eigen::VectorXd::Zero(2)), doctest::Contains("3 scores but 2 labels"), Error);
  CHECK_THROWS_WITH_AS(binaryMetrics(Eigen::VectorXd(0), Eigen::VectorXd(0)), doctest::Contains("no samples"), Error);
  l[2] = 2;
  CHECK_THROWS_WITH_AS(binaryMetrics(s, l), doctest::Contains("label 2 is 2"), Error);
  l[2] = 1;
  s[1] = NAN;
  CHECK_THROWS_WITH_AS(binaryMetrics(s, l), doctest::Contains("score 1 is not finite"), Error);
}
