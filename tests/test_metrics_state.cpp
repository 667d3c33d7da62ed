// saveAccumulator / loadAccumulator: a state loaded elsewhere finalizes and merges as
// the accumulator it came from, and bytes that are not such a state give an Error.
#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <doctest/doctest.h>

#include <bboxpred/binary_metrics.hpp>
#include <bboxpred/metrics_state.hpp>

#include <cstring>
#include <random>
#include <string>
#include <vector>

using namespace bboxpred;
using Batch = TrackBatch<double>;

namespace {

constexpr Eigen::Index T = 5;

struct Set {
  Batch pred, truth, crossing, states, labels;
  Eigen::Index n;
};

// 2D boxes with crossing figures, or 3D boxes.
Set makeSet(Eigen::Index n, bool twoD, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> c(-5, 5), s(0.5, 2), u(0, 1);
  const int d = twoD ? 4 : 6;
  Set x{Batch(d, n * T), Batch(d, n * T), Batch(2, n * T), Batch(1, n * T), Batch(1, n), n};
  for (Eigen::Index i = 0; i < n * T; ++i) {
    for (int a = 0; a < d; ++a) x.truth(a, i) = a < d / 2 ? c(rng) : s(rng);
    x.pred.col(i) = x.truth.col(i) + 0.3 * Eigen::VectorXd::Random(d);
    x.pred.col(i).tail(d / 2) = x.pred.col(i).tail(d / 2).cwiseAbs();
    const double p = u(rng);
    x.crossing.col(i) << 1 - p, p;
    x.states(0, i) = u(rng) < 0.3 ? 1 : 0;
  }
  for (Eigen::Index k = 0; k < n; ++k) x.labels(0, k) = u(rng) < 0.4 ? 1 : 0;
  return x;
}

void add(MetricsAccumulator<double>& a, const Set& x, Eigen::Index b, Eigen::Index e, bool twoD) {
  const auto cols = [&](const Batch& m) { return m.middleCols(b * T, (e - b) * T); };
  if (twoD) a.add(cols(x.pred), cols(x.truth), cols(x.crossing), cols(x.states), x.labels.middleCols(b, e - b), b);
  else a.add(cols(x.pred), cols(x.truth), b);
}

// Bit for bit: the loaded sums are the saved ones.
void checkIdentical(const Metrics& a, const Metrics& b) {
  CHECK(a.count == b.count);
  CHECK(a.ade == b.ade);
  CHECK(a.fde == b.fde);
  CHECK(a.aiou == b.aiou);
  CHECK(a.fiou == b.fiou);
  CHECK(a.dropped == b.dropped);
  CHECK(a.perStepDisplacement == b.perStepDisplacement);
  CHECK(a.sizeError == b.sizeError);
  CHECK(a.stateConfusion == b.stateConfusion);
  CHECK(a.intentionConfusion == b.intentionConfusion);
  REQUIRE(a.intentionScores.has_value() == b.intentionScores.has_value());
  if (a.intentionScores) {
    CHECK(a.intentionScores->auc == b.intentionScores->auc);
    CHECK(a.intentionScores->f1 == b.intentionScores->f1);
  }
}

}  // namespace

TEST_CASE("a saved state loads to the same accumulator, and shards merge as one") {
  for (const bool twoD : {false, true})
    for (const bool batched : {false, true}) {
      CAPTURE(twoD);
      CAPTURE(batched);
      const Eigen::Index n = 347;
      const Set x = makeSet(n, twoD, 7 + twoD + 2 * batched);
      const MetricsOptions o = batched ? MetricsOptions::reference(20) : MetricsOptions{};
      MetricsAccumulator<double> whole(T, o);
      add(whole, x, 0, n, twoD);
      // Shards of uneven row ranges, each saved and loaded, merged in reverse.
      const std::vector<Eigen::Index> cuts{0, 13, 130, 131, 290, n};
      std::vector<std::string> states;
      for (std::size_t i = 0; i + 1 < cuts.size(); ++i) {
        MetricsAccumulator<double> part(T, o);
        add(part, x, cuts[i], cuts[i + 1], twoD);
        states.push_back(saveAccumulator(part));
        const MetricsAccumulator<double> back = loadAccumulator<double>(states.back());
        CHECK(back.samples() == part.samples());
        if (!batched) checkIdentical(back.finalize(), part.finalize());
      }
      MetricsAccumulator<double> merged(T, o);
      for (auto s = states.rbegin(); s != states.rend(); ++s) merged.merge(loadAccumulator<double>(*s));
      const Metrics a = merged.finalize(), b = whole.finalize();
      CHECK(a.count == b.count);
      CHECK(a.ade == doctest::Approx(b.ade).epsilon(1e-14));
      CHECK(a.fiou == doctest::Approx(b.fiou).epsilon(1e-14));
      CHECK(a.dropped == b.dropped);
      if (twoD) CHECK(*a.intentionScores->auc == doctest::Approx(*b.intentionScores->auc).epsilon(1e-14));
      // A state of the merge saves and loads as well.
      checkIdentical(loadAccumulator<double>(saveAccumulator(merged)).finalize(), a);
    }
}

TEST_CASE("an accumulator with nothing added round-trips with its options") {
  MetricsOptions o = MetricsOptions::reference(7);
  o.crossingThreshold = 0.3;
  o.boxDim = 4;
  const MetricsAccumulator<float> a(12, o);
  const MetricsAccumulator<float> b = loadAccumulator<float>(saveAccumulator(a));
  CHECK(b.horizon() == 12);
  CHECK(b.options().batchSize == 7);
  CHECK(b.options().crossingThreshold == 0.3);
  CHECK(b.boxDim() == 4);
  CHECK_THROWS_AS(b.finalize(), Error);
}

TEST_CASE("bytes that are not a state give an Error, never a crash") {
  const Set x = makeSet(45, true, 3);
  MetricsAccumulator<double> a(T, MetricsOptions::reference(20));
  add(a, x, 0, 45, true);
  const std::string good = saveAccumulator(a);
  SUBCASE("the other scalar, other bytes, a newer version, trailing bytes") {
    CHECK_THROWS_WITH_AS(loadAccumulator<float>(good), doctest::Contains("float64 boxes, loaded as float32"), Error);
    CHECK_THROWS_WITH_AS(loadAccumulator<double>("not a state at all"), doctest::Contains("not a bboxpred accumulator"),
                         Error);
    std::string v = good;
    v[8] = 2;
    CHECK_THROWS_WITH_AS(loadAccumulator<double>(v, "shard 3"), doctest::Contains("shard 3: version 2"), Error);
    CHECK_THROWS_WITH_AS(loadAccumulator<double>(good + "x"), doctest::Contains("1 bytes after the end"), Error);
  }
  SUBCASE("every truncation") {
    for (std::size_t len = 0; len < good.size(); ++len) {
      CAPTURE(len);
      CHECK_THROWS_AS(loadAccumulator<double>(std::string_view(good).substr(0, len)), Error);
    }
  }
  SUBCASE("a huge horizon or count is refused before it is allocated") {
    std::string h = good;
    const std::int64_t big = std::int64_t(1) << 40;
    std::memcpy(&h[13], &big, 8);  // after magic, version, scalar
    CHECK_THROWS_WITH_AS(loadAccumulator<double>(h), doctest::Contains("Limits::maxSteps"), Error);
  }
  SUBCASE("every byte changed: an Error or an accumulator that finalizes or throws an Error") {
    std::mt19937 rng(1);
    for (std::size_t i = 0; i < good.size(); ++i) {
      std::string bad = good;
      bad[i] = char(bad[i] ^ (1 + rng() % 255));
      try {
        const MetricsAccumulator<double> b = loadAccumulator<double>(bad);
        try {
          (void)b.finalize();
        } catch (const Error&) {
        }
      } catch (const Error&) {
      }
    }
  }
}

TEST_CASE("multimodal and uncertainty accumulators round-trip and refuse other bytes") {
  std::mt19937_64 rng(5);
  std::normal_distribution<double> g(0, 1);
  const Eigen::Index K = 3, n = 20;
  Batch truth(6, n * T), modes(6, n * K * T), probs(K, n), sd(6, n * T);
  for (Eigen::Index i = 0; i < truth.size(); ++i) truth.data()[i] = g(rng), sd.data()[i] = 0.5 + std::abs(g(rng));
  for (Eigen::Index i = 0; i < modes.size(); ++i) modes.data()[i] = g(rng);
  for (Eigen::Index i = 0; i < probs.size(); ++i) probs.data()[i] = 0.25 + 0.1 * std::abs(g(rng)) / 4;
  MultimodalOptions o;
  o.k = 2;
  o.missThreshold = 1.5;
  MultimodalAccumulator<double> mm(K, T, o);
  const Eigen::Ref<const Batch> p = probs;
  mm.add(modes, truth, &p);
  const std::string mmState = saveAccumulator(mm);
  const MultimodalMetrics a = loadMultimodalAccumulator<double>(mmState).finalize(), b = mm.finalize();
  CHECK(a.minAde == b.minAde);
  CHECK(a.missRate == b.missRate);
  CHECK(a.brierMinFde == b.brierMinFde);
  CHECK(a.perStepMinFde == b.perStepMinFde);
  CHECK(a.count == b.count);
  UncertaintyAccumulator ua(T);
  ua.add(truth + 0.3 * sd, sd, truth);
  const std::string uState = saveAccumulator(ua);
  const UncertaintyMetrics c = loadUncertaintyAccumulator(uState).finalize(), d = ua.finalize();
  CHECK(c.within1 == d.within1);
  CHECK(c.laplaceNll == d.laplaceNll);
  CHECK(c.perStepMeanStd == d.perStepMeanStd);
  // Each kind refuses the others' bytes, every truncation, and a byte changed gives an
  // accumulator or an Error.
  CHECK_THROWS_WITH_AS(loadUncertaintyAccumulator(mmState), doctest::Contains("not a bboxpred uncertainty"), Error);
  CHECK_THROWS_WITH_AS(loadMultimodalAccumulator<double>(uState), doctest::Contains("not a bboxpred multimodal"), Error);
  CHECK_THROWS_AS(loadMultimodalAccumulator<float>(mmState), Error);
  CHECK_THROWS_AS(loadAccumulator<double>(mmState), Error);
  for (const std::string* s : {&mmState, &uState}) {
    for (std::size_t len = 0; len < s->size(); ++len)
      CHECK_THROWS_AS(s == &mmState ? (void)loadMultimodalAccumulator<double>(s->substr(0, len))
                                    : (void)loadUncertaintyAccumulator(s->substr(0, len)),
                      Error);
    std::mt19937 flip(2);
    for (std::size_t i = 0; i < s->size(); ++i) {
      std::string bad = *s;
      bad[i] = char(bad[i] ^ (1 + flip() % 255));
      try {
        if (s == &mmState) (void)loadMultimodalAccumulator<double>(bad).finalize();
        else (void)loadUncertaintyAccumulator(bad).finalize();
      } catch (const Error&) {
      }
    }
  }
}

TEST_CASE("batch mean: the intention scores of a dropped partial batch are dropped too") {
  const Set x = makeSet(95, true, 12);
  MetricsAccumulator<double> a(T, MetricsOptions::reference(20));
  add(a, x, 0, 95, true);
  const Metrics m = a.finalize();
  REQUIRE(m.intentionScores.has_value());
  // The 80 tracks of the 4 complete batches, and only they.
  Eigen::VectorXd scores(80), labels(80);
  for (Eigen::Index k = 0; k < 80; ++k) scores(k) = x.crossing(1, k * T + T - 1), labels(k) = x.labels(0, k);
  const BinaryMetrics want = binaryMetrics(scores, labels, 0.5);
  CHECK(*m.intentionScores->auc == doctest::Approx(*want.auc).epsilon(1e-15));
  CHECK(m.intentionScores->f1 == doctest::Approx(want.f1).epsilon(1e-15));
  CHECK(m.crossingCount == 80);
  // The same after a round trip through the bytes, split where a batch is open.
  MetricsAccumulator<double> p(T, MetricsOptions::reference(20)), q(T, MetricsOptions::reference(20));
  add(p, x, 0, 50, true);
  add(q, x, 50, 95, true);
  MetricsAccumulator<double> r = loadAccumulator<double>(saveAccumulator(p));
  r.merge(loadAccumulator<double>(saveAccumulator(q)));
  CHECK(*r.finalize().intentionScores->auc == doctest::Approx(*want.auc).epsilon(1e-15));
}

TEST_CASE("multimodal: one box dimension, overflow refused, impossible states refused") {
  std::mt19937_64 rng(8);
  std::normal_distribution<double> g(0, 1);
  Batch t6(6, 2 * T), m6(6, 2 * 2 * T);
  for (Eigen::Index i = 0; i < t6.size(); ++i) t6.data()[i] = g(rng);
  for (Eigen::Index i = 0; i < m6.size(); ++i) m6.data()[i] = g(rng);
  MultimodalAccumulator<double> a(2, T), b(2, T);
  a.add(m6, t6);
  CHECK_THROWS_WITH_AS(a.add(m6.topRows(4), t6.topRows(4)), doctest::Contains("do not average"), Error);
  b.add(m6.topRows(4), t6.topRows(4));
  CHECK_THROWS_WITH_AS(a.merge(b), doctest::Contains("do not average"), Error);
  MultimodalAccumulator<double> huge(2, T);
  Batch far = m6;
  far.row(0).setConstant(1e308);
  Batch farTruth = t6;
  farTruth.row(0).setConstant(-1e308);
  huge.add(far, farTruth);
  CHECK_THROWS_WITH_AS(huge.finalize(), doctest::Contains("overflow"), Error);
  // A state with a negative sum or more misses than tracks is refused.
  std::string s = saveAccumulator(a);
  const std::size_t sums = s.size() - 8 - 16 * std::size_t(T) - 6 * 8;  // the six sums
  std::string neg = s;
  const double minus = -1.0;
  std::memcpy(&neg[sums], &minus, 8);
  CHECK_THROWS_WITH_AS(loadMultimodalAccumulator<double>(neg), doctest::Contains("negative sum"), Error);
  std::string misses = s;
  const double five = 5.0;
  std::memcpy(&misses[sums + 3 * 8], &five, 8);
  CHECK_THROWS_WITH_AS(loadMultimodalAccumulator<double>(misses), doctest::Contains("more misses than tracks"), Error);
}
