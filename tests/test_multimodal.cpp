// Multimodal metrics on hand-made cases (tests/test_python.py checks them against the
// NumPy port tools/multimodal_ref.py).
#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <bboxpred/multimodal_metrics.hpp>

#include <doctest/doctest.h>

using namespace bboxpred;

namespace {
// One 3D track of T = 2 steps at the origin; K = 3 modes offset along x by the given
// distances at each step.
struct Case {
  TrackBatch<double> pred = TrackBatch<double>::Zero(6, 3 * 2), truth = TrackBatch<double>::Zero(6, 2);
  Case(std::initializer_list<std::pair<double, double>> offsets) {
    Eigen::Index m = 0;
    for (const auto& [a, b] : offsets) pred(0, m * 2) = a, pred(0, m * 2 + 1) = b, ++m;
  }
};
}  // namespace

TEST_CASE("min over modes, the min-FDE mode's ADE, and both miss rates") {
  const Case c({{1, 5}, {3, 3}, {4, 1}});  // ADEs 3, 3, 2.5; FDEs 5, 3, 1
  const auto m = multimodalMetrics<double>(c.pred, c.truth, 3, 2);
  CHECK(m.minAde == doctest::Approx(2.5));
  CHECK(m.minFde == doctest::Approx(1));
  CHECK(m.adeOfMinFde == doctest::Approx(2.5));
  CHECK(m.missRate == 1.0);      // every mode has a step beyond 2 m
  CHECK(m.missRateFde == 0.0);   // the min FDE, 1 m, is within
  CHECK_FALSE(m.brierMinFde);
  CHECK(m.perStepMinFde(1) == doctest::Approx(1));
}

TEST_CASE("top-k by probability, brier-minFDE, ties keep the more probable mode") {
  const Case c({{1, 5}, {3, 3}, {4, 1}});
  const TrackBatch<double> p = (TrackBatch<double>(3, 1) << 0.5, 0.3, 0.2).finished();
  const Eigen::Ref<const TrackBatch<double>> pr = p;
  MultimodalOptions o;
  o.k = 2;  // modes 0 and 1
  const auto m = multimodalMetrics<double>(c.pred, c.truth, 3, 2, &pr, o);
  CHECK(m.minFde == doctest::Approx(3));
  CHECK(m.minAde == doctest::Approx(3));
  REQUIRE(m.brierMinFde);
  CHECK(*m.brierMinFde == doctest::Approx(3 + 0.7 * 0.7));
  const Case tie({{2, 2}, {2, 2}, {9, 9}});
  const TrackBatch<double> q = (TrackBatch<double>(3, 1) << 0.1, 0.6, 0.3).finished();
  const Eigen::Ref<const TrackBatch<double>> qr = q;
  const auto t = multimodalMetrics<double>(tie.pred, tie.truth, 3, 2, &qr);
  CHECK(*t.brierMinFde == doctest::Approx(2 + 0.4 * 0.4));  // mode 1, the more probable of the tie
}

TEST_CASE("multimodal refusals and merging") {
  const Case c({{1, 5}, {3, 3}, {4, 1}});
  MultimodalOptions o;
  o.k = 2;
  MultimodalAccumulator<double> needs(3, 2, o);
  CHECK_THROWS_WITH_AS(needs.add(c.pred, c.truth), doctest::Contains("needs probabilities"), Error);
  o.k = 4;
  CHECK_THROWS_AS(MultimodalAccumulator<double>(3, 2, o), Error);
  MultimodalAccumulator<double> a(3, 2), b(3, 2);
  CHECK_THROWS_WITH_AS(a.finalize(), doctest::Contains("no tracks"), Error);
  a.add(c.pred, c.truth);
  b.add(c.pred, c.truth);
  a.merge(b);
  CHECK(a.finalize().count == 2);
  CHECK(a.finalize().minFde == doctest::Approx(1));
  // An empty accumulator merges with either kind, and takes it: then the other is refused.
  TrackBatch<double> probs(3, 1);
  probs << 0.5, 0.3, 0.2;
  const Eigen::Ref<const TrackBatch<double>> p = probs;
  MultimodalAccumulator<double> withProbs(3, 2), fresh(3, 2), plain(3, 2);
  withProbs.add(c.pred, c.truth, &p);
  fresh.merge(withProbs);
  CHECK(fresh.finalize().brierMinFde.has_value());
  plain.add(c.pred, c.truth);
  CHECK_THROWS_WITH_AS(fresh.merge(plain), doctest::Contains("probabilities differ"), Error);
  CHECK_THROWS_WITH_AS(fresh.add(c.pred, c.truth), doctest::Contains("some batches only"), Error);
  TrackBatch<double> bad = c.pred;
  bad(1, 0) = NAN;
  CHECK_THROWS_WITH_AS(b.add(bad, c.truth), doctest::Contains("non-finite"), Error);
  CHECK_THROWS_AS(b.add(c.pred.leftCols(4), c.truth), Error);
}
