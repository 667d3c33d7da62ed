// bboxpred — internals: the byte layout of a MetricsAccumulator's state (metrics_state.hpp).
#pragma once

#include <bboxpred/error.hpp>
#include <bboxpred/limits.hpp>
#include <bboxpred/metrics.hpp>
#include <bboxpred/multimodal_metrics.hpp>
#include <bboxpred/uncertainty_metrics.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>

namespace bboxpred::detail {

/// Little-endian fixed-width fields appended to a string.
class StateWriter {
 public:
  template <typename T>
  void put(T v) {
    static_assert(std::is_arithmetic_v<T>);
    unsigned char b[sizeof(T)];
    std::memcpy(b, &v, sizeof(T));
    if (!littleEndian()) std::reverse(b, b + sizeof(T));
    out.append(reinterpret_cast<const char*>(b), sizeof(T));
  }
  static bool littleEndian() {
    const std::uint16_t one = 1;
    unsigned char first;
    std::memcpy(&first, &one, 1);
    return first == 1;
  }
  std::string out;
};

/// The reader of StateWriter's fields; every read and count is checked against the
/// bytes left, so that nothing is allocated for bytes that are not there.
class StateReader {
 public:
  StateReader(std::string_view bytes, const std::string& what) : in_(bytes), what_(what) {}
  template <typename T>
  T get(const char* field) {
    need(sizeof(T), field);
    unsigned char b[sizeof(T)];
    std::memcpy(b, in_.data() + at_, sizeof(T));
    if (!StateWriter::littleEndian()) std::reverse(b, b + sizeof(T));
    at_ += sizeof(T);
    T v;
    std::memcpy(&v, b, sizeof(T));
    return v;
  }
  /// A count of items of `itemBytes` each that must still be there.
  std::size_t count(const char* field, std::size_t itemBytes) {
    const auto n = get<std::uint64_t>(field);
    if (n > (in_.size() - at_) / itemBytes) fail(std::string(field) + ": " + std::to_string(n) + " entries, more than the bytes hold");
    return std::size_t(n);
  }
  std::int64_t nonNegative(const char* field) {
    const auto v = get<std::int64_t>(field);
    if (v < 0) fail(std::string(field) + " = " + std::to_string(v) + " < 0");
    return v;
  }
  double finite(const char* field) {
    const auto v = get<double>(field);
    if (!std::isfinite(v)) fail(std::string(field) + ": not finite");
    return v;
  }
  void end() const {
    if (at_ != in_.size()) fail(std::to_string(in_.size() - at_) + " bytes after the end of the state");
  }
  [[noreturn]] void fail(const std::string& why) const { throw Error(what_ + ": " + why); }

 private:
  void need(std::size_t n, const char* field) const {
    if (in_.size() - at_ < n) fail(std::string("truncated at ") + field + " (byte " + std::to_string(at_) + ")");
  }
  std::string_view in_;
  std::size_t at_ = 0;
  const std::string& what_;
};

struct AccumulatorCodec {
  static constexpr char kMagic[8] = {'b', 'b', 'x', 'M', 'A', 'c', 'c', '\n'};
  static constexpr std::uint32_t kVersion = 1;

  template <typename Scalar>
  static std::string save(const MetricsAccumulator<Scalar>& a) {
    StateWriter w;
    w.out.append(kMagic, sizeof kMagic);
    w.put(kVersion);
    w.put(std::uint8_t(sizeof(Scalar)));
    w.put(std::int64_t(a.horizon_));
    w.put(std::uint8_t(a.options_.aggregation == Aggregation::BatchMean));
    w.put(std::int64_t(a.options_.batchSize));
    w.put(std::int32_t(a.options_.boxDim));
    w.put(a.options_.crossingThreshold);
    w.put(std::int32_t(a.dim_));
    w.put(std::int64_t(a.next_));
    w.put(std::int64_t(a.added_));
    putSums(w, a.sums_);
    w.put(std::uint64_t(a.batches_.open.size()));
    for (const auto& [batch, sums] : a.batches_.open) {
      w.put(std::int64_t(batch));
      putSums(w, sums);
    }
    w.put(std::uint64_t(a.batches_.ranges.size()));
    for (const auto& [b, e] : a.batches_.ranges) {
      w.put(std::int64_t(b));
      w.put(std::int64_t(e));
    }
    return std::move(w.out);
  }

  template <typename Scalar>
  static MetricsAccumulator<Scalar> load(std::string_view bytes, const std::string& what) {
    StateReader r(bytes, what);
    if (bytes.size() < sizeof kMagic || std::memcmp(bytes.data(), kMagic, sizeof kMagic) != 0)
      r.fail("not a bboxpred accumulator state");
    r.get<std::uint64_t>("magic");
    if (const auto v = r.get<std::uint32_t>("version"); v != kVersion)
      r.fail("version " + std::to_string(v) + ", this bboxpred reads version " + std::to_string(kVersion));
    if (const auto s = r.get<std::uint8_t>("scalar"); s != sizeof(Scalar))
      r.fail("an accumulator of " + std::string(s == 4 ? "float32" : s == 8 ? "float64" : "unknown") +
             " boxes, loaded as " + (sizeof(Scalar) == 4 ? "float32" : "float64"));
    const auto horizon = r.get<std::int64_t>("horizon");
    if (horizon < 1 || horizon > Limits().maxSteps)
      r.fail("horizon " + std::to_string(horizon) + " outside 1 .. " + std::to_string(Limits().maxSteps) + " (Limits::maxSteps)");
    MetricsOptions o;
    const auto batched = r.get<std::uint8_t>("aggregation");
    if (batched > 1) r.fail("aggregation " + std::to_string(batched) + " unknown");
    o.aggregation = batched ? Aggregation::BatchMean : Aggregation::Pooled;
    o.batchSize = Eigen::Index(r.get<std::int64_t>("batch size"));
    o.boxDim = r.get<std::int32_t>("box dimension");
    o.crossingThreshold = r.get<double>("crossing threshold");
    MetricsAccumulator<Scalar> a = construct<Scalar>(r, horizon, o);
    a.dim_ = r.get<std::int32_t>("box dimension in use");
    if (!(a.dim_ == 0 || a.dim_ == 4 || a.dim_ == 6) || (o.boxDim != 0 && a.dim_ != 0 && a.dim_ != o.boxDim))
      r.fail("box dimension in use " + std::to_string(a.dim_) + " (options: " + std::to_string(o.boxDim) + ")");
    a.next_ = Eigen::Index(r.nonNegative("next sample"));
    a.added_ = Eigen::Index(r.nonNegative("samples added"));
    a.sums_ = getSums(r, horizon, "sums");
    getOpen(r, a);
    getRanges(r, a);
    r.end();
    return a;
  }

  // The multimodal and uncertainty accumulators: plain sums, the same header.
  template <typename Scalar>
  static std::string save(const MultimodalAccumulator<Scalar>& a) {
    StateWriter w = header(sizeof(Scalar), 'K');
    w.put(std::int64_t(a.K_));
    w.put(std::int64_t(a.T_));
    w.put(std::int64_t(a.options_.k.value_or(0)));
    w.put(a.options_.missThreshold);
    w.put(std::int32_t(a.probabilities_));
    w.put(std::int32_t(a.dim_));
    for (const double s : a.sums_) w.put(s);
    for (std::size_t t = 0; t < a.minAdeStep_.size(); ++t) w.put(a.minAdeStep_[t]), w.put(a.minFdeStep_[t]);
    w.put(std::int64_t(a.count_));
    return std::move(w.out);
  }
  template <typename Scalar>
  static MultimodalAccumulator<Scalar> loadMultimodal(std::string_view bytes, const std::string& what) {
    StateReader r(bytes, what);
    readHeader(r, bytes, sizeof(Scalar), 'K');
    const auto K = r.get<std::int64_t>("modes"), T = r.get<std::int64_t>("horizon"), k = r.get<std::int64_t>("k");
    MultimodalOptions o;
    if (k != 0) o.k = Eigen::Index(k);
    o.missThreshold = r.get<double>("miss threshold");
    MultimodalAccumulator<Scalar> a = build(r, [&] { return MultimodalAccumulator<Scalar>(Eigen::Index(K), Eigen::Index(T), o); });
    a.probabilities_ = r.get<std::int32_t>("probabilities");
    if (a.probabilities_ < -1 || a.probabilities_ > 1) r.fail("probabilities flag " + std::to_string(a.probabilities_));
    a.dim_ = r.get<std::int32_t>("box dimension");
    if (a.dim_ != 0 && a.dim_ != 4 && a.dim_ != 6) r.fail("box dimension " + std::to_string(a.dim_));
    for (double& s : a.sums_) s = r.finite("sums");
    for (std::size_t t = 0; t < a.minAdeStep_.size(); ++t) a.minAdeStep_[t] = r.finite("steps"), a.minFdeStep_[t] = r.finite("steps");
    a.count_ = r.nonNegative("tracks");
    // Values add() could not have made: negative sums, more misses than tracks, a count
    // past 2^53 (where adding to it could overflow).
    const double n = double(a.count_);
    if (a.count_ > (std::int64_t(1) << 53)) r.fail("a track count past 2^53");
    for (const double s : a.sums_)
      if (s < 0) r.fail("a negative sum");
    if (a.sums_[3] > n || a.sums_[4] > n) r.fail("more misses than tracks");
    for (std::size_t t = 0; t < a.minAdeStep_.size(); ++t)
      if (a.minAdeStep_[t] < 0 || a.minFdeStep_[t] < 0) r.fail("a negative step sum");
    r.end();
    return a;
  }

  static std::string save(const UncertaintyAccumulator& a) {
    StateWriter w = header(8, 'U');
    w.put(std::int64_t(a.T_));
    for (const auto& s : a.steps_) {
      for (const std::int64_t v : {s.count, s.within1, s.within2}) w.put(v);
      for (const double v : {s.std, s.nll, s.laplace}) w.put(v);
    }
    return std::move(w.out);
  }
  static UncertaintyAccumulator loadUncertainty(std::string_view bytes, const std::string& what) {
    StateReader r(bytes, what);
    readHeader(r, bytes, 8, 'U');
    const auto T = r.get<std::int64_t>("horizon");
    UncertaintyAccumulator a = build(r, [&] { return UncertaintyAccumulator(Eigen::Index(T)); });
    for (auto& s : a.steps_) {
      for (std::int64_t* v : {&s.count, &s.within1, &s.within2}) *v = r.nonNegative("step counts");
      if (s.within2 > s.count || s.within1 > s.within2) r.fail("step counts out of order");
      for (double* v : {&s.std, &s.nll, &s.laplace}) *v = r.finite("step sums");
    }
    r.end();
    return a;
  }

 private:
  // A non-MetricsAccumulator state: the magic with its last byte the kind, the version,
  // the scalar size.
  static StateWriter header(std::size_t scalar, char kind) {
    StateWriter w;
    w.out.append(kMagic, sizeof kMagic - 1);
    w.out += kind;
    w.put(kVersion);
    w.put(std::uint8_t(scalar));
    return w;
  }
  static void readHeader(StateReader& r, std::string_view bytes, std::size_t scalar, char kind) {
    if (bytes.size() < sizeof kMagic || std::memcmp(bytes.data(), kMagic, sizeof kMagic - 1) != 0 ||
        bytes[sizeof kMagic - 1] != kind)
      r.fail(std::string("not a bboxpred ") + (kind == 'K' ? "multimodal" : "uncertainty") + " accumulator state");
    r.get<std::uint64_t>("magic");
    if (const auto v = r.get<std::uint32_t>("version"); v != kVersion)
      r.fail("version " + std::to_string(v) + ", this bboxpred reads version " + std::to_string(kVersion));
    if (r.get<std::uint8_t>("scalar") != scalar) r.fail("a state of the other scalar type");
  }
  template <typename Make>
  static auto build(const StateReader& r, const Make& make) -> decltype(make()) {
    try {  // the constructor checks the sizes against Limits before allocating
      return make();
    } catch (const Error& e) {
      r.fail(e.what());
    }
  }

  template <typename Scalar>
  static MetricsAccumulator<Scalar> construct(const StateReader& r, std::int64_t horizon, const MetricsOptions& o) {
    try {  // the constructor checks the options
      return MetricsAccumulator<Scalar>(Eigen::Index(horizon), o);
    } catch (const Error& e) {
      r.fail(e.what());
    }
  }

  static void putSums(StateWriter& w, const MetricSums& s) {
    for (const std::int64_t v : {s.samples, s.attributeSamples, s.crossingSamples, s.degenerate,
                                 s.degeneratePredicted, s.degenerateTruth})
      w.put(v);
    for (const auto* v : {&s.displacement, &s.iou, &s.sizeError})
      for (const CompensatedSum& c : *v) {
        w.put(c.sum);
        w.put(c.compensation);
      }
    for (const auto* v : {&s.confusion, &s.stateConfusion})
      for (const std::int64_t c : *v) w.put(c);
    for (const std::int64_t c : s.intentionConfusion) w.put(c);
    w.put(std::uint64_t(s.scores.size()));
    for (std::size_t i = 0; i < s.scores.size(); ++i) {
      w.put(s.scores[i]);
      w.put(std::uint8_t(s.labels[i] == 1.0));
    }
  }

  // The vector sizes are the horizon's, not stored (horizon <= Limits::maxSteps).
  static MetricSums getSums(StateReader& r, std::int64_t horizon, const char* field) {
    MetricSums s(static_cast<Eigen::Index>(horizon));
    for (std::int64_t* v : {&s.samples, &s.attributeSamples, &s.crossingSamples, &s.degenerate,
                            &s.degeneratePredicted, &s.degenerateTruth})
      *v = r.nonNegative(field);
    for (auto* v : {&s.displacement, &s.iou, &s.sizeError})
      for (CompensatedSum& c : *v) {
        c.sum = r.finite(field);
        c.compensation = r.finite(field);
      }
    for (auto* v : {&s.confusion, &s.stateConfusion})
      for (std::int64_t& c : *v) c = r.nonNegative(field);
    for (std::int64_t& c : s.intentionConfusion) c = r.nonNegative(field);
    // Values add() could not have made: sums below 0, IoUs above one per pair, counts
    // past 2^53 (where adding to them could overflow).
    const double pairs = double(s.samples) * double(horizon);
    double iou = 0;
    for (const CompensatedSum& c : s.iou) iou += c.value();
    for (const auto* v : {&s.displacement, &s.sizeError})
      for (const CompensatedSum& c : *v)
        if (c.value() < 0) r.fail(std::string(field) + ": a negative distance sum");
    if (iou < 0 || iou > pairs * (1 + 1e-12)) r.fail(std::string(field) + ": IoU sums outside [0, pairs]");
    for (const std::int64_t v : {s.samples, s.attributeSamples, s.crossingSamples, s.degenerate})
      if (v > (std::int64_t(1) << 53)) r.fail(std::string(field) + ": a count past 2^53");
    if (s.attributeSamples > s.samples || s.crossingSamples > s.samples)
      r.fail(std::string(field) + ": more attribute or crossing tracks than tracks");
    const std::size_t n = r.count("intention scores", sizeof(double) + 1);
    if (std::int64_t(n) > s.crossingSamples) r.fail(std::string(field) + ": more intention scores than crossing tracks");
    s.scores.reserve(n);
    s.labels.reserve(n);
    for (std::size_t i = 0; i < n; ++i) {
      const double x = r.finite("intention score");
      const auto label = r.get<std::uint8_t>("intention label");
      if (x < 0 || x > 1 || label > 1) r.fail("intention score " + std::to_string(i) + " outside [0, 1] or label not 0 / 1");
      s.scores.push_back(x);
      s.labels.push_back(label);
    }
    return s;
  }

  // BatchMean's incomplete batches: each holds 1 .. batchSize - 1 tracks.
  template <typename Scalar>
  static void getOpen(StateReader& r, MetricsAccumulator<Scalar>& a) {
    // The bytes of one: its index, 6 + 4 counts, 5 T compensated sums, 13 T counts.
    const std::size_t per = 8 + 80 + 184 * std::size_t(a.horizon_);
    const std::size_t n = r.count("open batches", per);
    if (n > 0 && a.options_.aggregation != Aggregation::BatchMean) r.fail("open batches in a pooled accumulator");
    Eigen::Index last = -1;
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Index batch = Eigen::Index(r.nonNegative("open batch"));
      if (batch <= last) r.fail("open batches out of order");
      last = batch;
      MetricSums s = getSums(r, a.horizon_, "open batch sums");
      if (s.samples < 1 || s.samples >= a.options_.batchSize)
        r.fail("open batch " + std::to_string(batch) + " holds " + std::to_string(s.samples) + " tracks");
      a.batches_.open.emplace(batch, std::move(s));
    }
  }

  // BatchMean's sample indices seen: sorted, disjoint, coalesced [begin, end) ranges.
  template <typename Scalar>
  static void getRanges(StateReader& r, MetricsAccumulator<Scalar>& a) {
    const std::size_t n = r.count("sample ranges", 16);
    if (n > 0 && a.options_.aggregation != Aggregation::BatchMean) r.fail("sample ranges in a pooled accumulator");
    a.batches_.ranges.reserve(n);
    Eigen::Index last = -1;
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Index b = Eigen::Index(r.nonNegative("sample range")), e = Eigen::Index(r.nonNegative("sample range"));
      if (b <= last || e <= b) r.fail("sample ranges not sorted, disjoint and apart");
      last = e;
      a.batches_.ranges.emplace_back(b, e);
    }
  }
};

}  // namespace bboxpred::detail
