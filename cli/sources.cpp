// The rows of a tracks CSV, read a block at a time, and the sources of predictions for
// them (sources.hpp): the input stream, a predictions file, a weights file, a baseline.
#include "sources.hpp"

#include <bboxpred/baselines.hpp>

#include <algorithm>
#include <cmath>
#include <memory>
#include <optional>
#include <ostream>
#include <string>
#include <utility>
#include <vector>

namespace bboxpred::cli {

void SourceArgs::declare(CLI::App& app, bool withTargets) {
  const Limits limits;
  addText(app, "--input", input,
          "CSV with bounding_box (observed) and future_bounding_box columns (the public repository's layout)")
      ->required();
  addText(app, "--predictions", predictions,
          "CSV with one row per input row and a predicted_bounding_box column (absolute boxes), optionally "
          "predicted_attribute (3D attribute task) or predicted_crossing (2D task): what bboxpred predict writes; for "
          "evaluate, K-mode predictions in a predicted_modes column ([K][T][D] boxes, optionally mode_probabilities) "
          "beside or instead of predicted_bounding_box (docs/metrics.md)");
  addText(app, "--baseline", baseline, "zero-velocity (the paper's Zero-Vel) or constant-velocity", "NAME")
      ->check(CLI::IsMember({"zero-velocity", "constant-velocity"}));
  model.declare(app, false, false);
  addCount(app, "--window", window, "constant-velocity: the mean of the last N velocities", limits.maxSteps,
           "Limits::maxSteps")
      ->capture_default_str();
  addCount(app, "--horizon", horizon, "the first N future steps (default: all of the input's)", limits.maxSteps,
           "Limits::maxSteps");
  if (withTargets)
    addText(app, "--attribute-target", attributeTarget,
            "the action targets, one-hot columns of the input, for the action accuracy: observed (the public "
            "loader: label[0 .. N-1]) or future (future_label)",
            "WHICH")
        ->check(CLI::IsMember({"observed", "future"}))
        ->capture_default_str();
}

void SourceArgs::check(const CLI::App& app) const {
  if (int(!predictions.empty()) + int(!baseline.empty()) + int(!model.weights.empty()) != 1)
    throw UsageError("give exactly one of --predictions, --weights and --baseline");
  // An option that the chosen source ignores would be silently meaningless.
  const auto refuse = [&](const char* option, const char* needs) {
    if (app.count(option)) throw UsageError(std::string(option) + " applies only " + needs);
  };
  if (baseline != "constant-velocity") refuse("--window", "to --baseline constant-velocity");
  if (model.weights.empty())
    for (const char* o : {"--task", "--double", "--bf16", "--int8", "--kernel", "--input-frame", "--hardtanh-limit",
                          "--image-size", "--strict", "--no-self-test"})
      refuse(o, "to --weights");
  model.load();  // the task, kernel and --bf16 / --int8 / --double checks
}

namespace {

/// Parses list cell `col` of record `r` (see parseListCell) and puts its first `keep`
/// entries in out.middleCols(k * keep, keep).
void readListCell(const CsvReader& in, const CsvRecord& r, std::size_t col, const ListShape& shape,
                  Eigen::Index keep, Batch& out, Eigen::Index k) {
  out.middleCols(k * keep, keep) = parseListCell<double>(r.fields[col], shape, in.where(r, col)).leftCols(keep);
}

/// Frees the text of every field of `r` but those in `keep`: a block keeps its rows'
/// line numbers and identities, not their cells.
void dropText(CsvRecord& r, const std::vector<std::size_t>& keep) {
  for (std::size_t c = 0; c < r.fields.size(); ++c)
    if (std::find(keep.begin(), keep.end(), c) == keep.end()) std::string().swap(r.fields[c]);
}

}  // namespace

InputStream::InputStream(const SourceArgs& a, const Limits& limits)
    : args_(a), in_(a.input, limits), obsCol_(in_.requireColumn(tracks_csv::kObserved)),
      futCol_(in_.requireColumn(tracks_csv::kFuture)) {
  set_.targetColumn = a.attributeTarget == "future" ? tracks_csv::kFutureLabel : tracks_csv::kLabel;
  labelCol_ = in_.column(set_.targetColumn);
  set_.horizonGiven = a.horizon > 0;
  CsvRecord first;
  if (!in_.next(first)) throw Error(a.input + ": no data rows");
  // The box dimension, 6 (3D) or 4 (2D), is row 0's; every row must agree.
  set_.dim = tracks_csv::tracksBoxWidth(first.fields[obsCol_]);
  ListShape firstShape;
  firstShape.dim = int(set_.dim);
  firstShape.minSteps = 1;
  firstShape.maxSteps = limits.maxSteps;
  set_.observe = parseListCell<double>(first.fields[obsCol_], firstShape, in_.where(first, obsCol_)).cols();
  set_.future = parseListCell<double>(first.fields[futCol_], firstShape, in_.where(first, futCol_)).cols();
  if (set_.dim == 6 && a.attributeTarget == "future" && labelCol_ < 0)
    throw Error(a.input + ": --attribute-target future needs a 'future_label' column");
  if (set_.dim == 4) {
    // The 2D task's targets: crossing_true per future step, label per track.
    if (a.attributeTarget == "future")
      throw Error(a.input + ": 2D boxes: --attribute-target future does not apply (the 2D task's targets are "
                            "crossing_true and label)");
    crossCol_ = in_.column(tracks_csv::kCrossingTrue);
    if (crossCol_ >= 0 && labelCol_ >= 0) set_.crossingTargets = true;
    else if (in_.column(tracks_csv::kFutureLabel) >= 0)
      throw Error(a.input + ": 2D boxes: the attribute targets do not apply (the 2D task's are crossing_true and label)");
  }
  for (const char* key : tracks_csv::kIdentity)
    if (in_.column(key) >= 0) keep_.push_back(std::size_t(in_.column(key)));
  set_.horizon = set_.horizonGiven ? a.horizon : set_.future;
  if (set_.horizon > set_.future)
    throw Error(a.input + ": --horizon " + std::to_string(set_.horizon) + " exceeds the " +
                std::to_string(set_.future) + " future boxes of " + in_.where(first, futCol_));
  pending_ = std::move(first);
  hasPending_ = true;
  if (a.firstRow > 0) skipTo(a.firstRow);
  end_ = a.rows < 0 ? -1 : a.firstRow + a.rows;
}

std::size_t InputStream::countRows() {
  CsvRecord r;
  while (in_.next(r)) {
  }
  return in_.rows();
}

bool InputStream::next(Block& b, bool withTargets) {
  b.first = set_.n;
  b.records.resize(std::size_t(kBlockRows));
  const EvaluationSet& s = set_;
  const bool crossing = withTargets && s.crossingTargets;
  const bool targets = withTargets && labelCol_ >= 0 && s.dim == 6;
  const Eigen::Index cap = kBlockRows;
  b.observed.resize(s.dim, cap * s.observe);
  b.truth.resize(s.dim, cap * s.horizon);
  b.targets.resize(3, targets ? cap * s.horizon : 0);
  b.crossing.resize(1, crossing ? cap * s.horizon : 0);
  b.labels.resize(1, crossing ? cap : 0);
  ListShape observed, future, labels;
  observed.dim = future.dim = int(s.dim);
  observed.steps = s.observe;
  future.steps = s.future;
  observed.why = future.why = "(like row 0)";
  labels.dim = 3;
  labels.minSteps = s.horizon;
  labels.why = args_.attributeTarget == "future"
                   ? "(the horizon)"
                   : "(the public loader takes the targets of future steps 0 .. horizon-1 from the observed "
                     "frames' labels; try --attribute-target future)";
  Eigen::Index n = 0;
  std::size_t kept = 0;
  for (; n < kBlockRows && kept < kKeptBytes && (end_ < 0 || set_.n + n < end_); ++n) {
    const Eigen::Index k = n;
    if (hasPending_) {
      b.records[std::size_t(n)] = std::move(pending_);
      hasPending_ = false;
    } else if (!in_.next(b.records[std::size_t(n)])) {
      break;
    }
    const auto& r = b.records[std::size_t(k)];
    readListCell(in_, r, obsCol_, observed, s.observe, b.observed, k);
    readListCell(in_, r, futCol_, future, s.horizon, b.truth, k);
    if (targets) readListCell(in_, r, std::size_t(labelCol_), labels, s.horizon, b.targets, k);
    if (crossing) {
      const std::size_t cc = std::size_t(crossCol_), lc = std::size_t(labelCol_);
      const auto states = parseFlatList<double>(r.fields[cc], in_.where(r, cc));
      // One state per future box, as the public dataset class writes them.
      if (states.size() != s.future)
        throw Error(in_.where(r, cc) + ": " + std::to_string(states.size()) + " entries, expected " +
                    std::to_string(s.future) + " (one per future box)");
      b.crossing.middleCols(k * s.horizon, s.horizon) = states.leftCols(s.horizon);
      b.labels(0, k) = parseNumberCell<double>(r.fields[lc], in_.where(r, lc));
    }
    dropText(b.records[std::size_t(k)], keep_);
    for (const std::size_t c : keep_) kept += r.fields[c].size();
  }
  b.records.resize(std::size_t(n));
  b.n = n;
  if (n == 0) return false;
  if (n < cap) {  // the last block, or one cut by its identities' bytes
    b.observed.conservativeResize(Eigen::NoChange, n * s.observe);
    b.truth.conservativeResize(Eigen::NoChange, n * s.horizon);
    if (targets) b.targets.conservativeResize(Eigen::NoChange, n * s.horizon);
    if (crossing) {
      b.crossing.conservativeResize(Eigen::NoChange, n * s.horizon);
      b.labels.conservativeResize(Eigen::NoChange, n);
    }
  }
  set_.n += n;
  return true;
}

void InputStream::skipTo(Eigen::Index first) {
  hasPending_ = false;
  CsvRecord r;
  for (Eigen::Index i = 1; i < first; ++i)
    if (!in_.next(r))
      throw Error(args_.input + ": rows from " + std::to_string(first) + " asked, but it has " + std::to_string(i) +
                  " data rows");
  set_.n = first;
}

std::string PredictionSource::where(const InputStream& in, const Block& b, Eigen::Index k, Part) const {
  return in.reader().where(b.records[std::size_t(k)], in.observedColumn()) + " (" + name + " prediction)";
}

namespace {

class BaselineSource : public PredictionSource {
 public:
  BaselineSource(const SourceArgs& a, const InputStream& in) : PredictionSource(a.baseline), input_(a.input) {
    if (a.baseline == "constant-velocity") {
      options_.window = a.window;
      if (in.set().observe <= a.window)
        throw Error(a.input + ": constant-velocity with --window " + std::to_string(a.window) + " needs at least " +
                    std::to_string(a.window + 1) + " observed boxes, row 0 has " + std::to_string(in.set().observe));
    }
  }
  Prediction<double> predict(InputStream& in, const Block& b) override {
    const EvaluationSet& s = in.set();
    if (name == "zero-velocity") return ZeroVelocity<double>().predict(b.observed, s.observe, s.horizon);
    const ConstantVelocity<double> cv(options_);
    try {
      return cv.predict(b.observed, s.observe, s.horizon);
    } catch (const Error&) {  // an extrapolation that overflows: find its row
      for (Eigen::Index j = 0; j < b.n; ++j) try {
          cv.predict(b.observed.middleCols(j * s.observe, s.observe), s.observe, s.horizon);
        } catch (const Error& e) {
          const std::string what = e.what(), tag = "pedestrian 0: ";
          const std::size_t at = what.find(tag);
          throw Error(input_ + ": row " + std::to_string(b.first + j) + ": constant-velocity: " +
                      (at == std::string::npos ? what : what.substr(at + tag.size())));
        }
      throw;
    }
  }

 private:
  ConstantVelocity<double>::Options options_;
  std::string input_;
};

/// Predictions read from a CSV whose rows match the input's, in step with it. With a
/// ModesRequest (evaluate), its K-mode columns too: predicted_modes, each row's [K][T][D]
/// boxes, scored as it is read (a row at a time: a block never holds K modes), and
/// mode_probabilities; predicted_bounding_box may then be absent.
class FileSource : public PredictionSource {
 public:
  FileSource(const SourceArgs& a, const InputStream& in, const Limits& limits, const ModesRequest* modes = nullptr)
      : PredictionSource(a.predictions), p_(a.predictions, limits), boxCol_(p_.column(tracks_csv::kPredictedBox)),
        attrCol_(p_.column(tracks_csv::kPredictedAttribute)), crossCol_(p_.column(tracks_csv::kPredictedCrossing)),
        stdCol_(p_.column(tracks_csv::kPredictedStd)), rowCol_(p_.column(tracks_csv::kRow)), toEnd_(a.rows < 0) {
    if (modes) {
      request_ = *modes;
      modesCol_ = p_.column(tracks_csv::kPredictedModes);
      probCol_ = p_.column(tracks_csv::kModeProbabilities);
    }
    const std::string& path = a.predictions;
    if (boxCol_ < 0 && modesCol_ < 0)
      throw Error(path + ": no column 'predicted_bounding_box'" + (modes ? " (nor 'predicted_modes')" : "") +
                  " in the header");
    if (modes && modesCol_ < 0) {
      if (probCol_ >= 0) throw Error(path + ": a mode_probabilities column, but no predicted_modes");
      if (modes->k) throw Error(path + ": --k scores K-mode predictions, and the file has no predicted_modes column");
      if (modes->thresholdGiven)
        throw Error(path + ": --miss-threshold scores K-mode predictions, and the file has no predicted_modes column");
    }
    if (modesCol_ >= 0 && modes->k && probCol_ < 0)
      throw Error(path + ": --k " + std::to_string(*modes->k) +
                  " ranks the modes by probability, and the file has no mode_probabilities column");
    if (boxCol_ < 0)
      for (const std::ptrdiff_t c : {attrCol_, crossCol_})
        if (c >= 0)
          throw Error(path + ": a " + p_.header()[std::size_t(c)] +
                      " column is scored beside predicted_bounding_box, and the file has none (only predicted_modes)");
    for (const char* key : tracks_csv::kIdentity) {
      const std::ptrdiff_t ci = in.reader().column(key), cp = p_.column(key);
      if (ci >= 0 && cp >= 0) ids_.emplace_back(std::size_t(ci), std::size_t(cp));
    }
    const EvaluationSet& s = in.set();
    shape_.steps = s.horizonGiven ? -1 : s.future;
    shape_.minSteps = s.horizon;
    shape_.why = s.horizonGiven ? "(the horizon)" : "(the input's future_bounding_box length)";
    shape_.dim = int(s.dim);
    attrShape_ = shape_;
    attrShape_.dim = 3;
    attrShape_.noun = "step";
    crossShape_ = shape_;
    crossShape_.dim = 2;
    crossShape_.noun = "step";
    modesShape_.boxes = shape_;
    modesShape_.boxes.maxSteps = limits.maxSteps;
    modesShape_.maxModes = limits.maxBatch;
    modesShape_.modesWhy = "(like row 0)";
    if (crossCol_ >= 0 && s.dim != 4)
      throw Error(a.predictions + ": a predicted_crossing column, but " + a.input + " holds 3D boxes");
    if (attrCol_ >= 0 && s.dim != 6)
      throw Error(a.predictions + ": a predicted_attribute column, but " + a.input + " holds 2D boxes");
    if (stdCol_ >= 0 && boxCol_ < 0)
      throw Error(path + ": a predicted_std column is the spread of predicted_bounding_box, and the file has none");
    CsvRecord r;  // a shard: past the rows before its first, in step with the input
    for (Eigen::Index i = 0; i < a.firstRow; ++i)
      if (!p_.next(r))
        throw Error(path + ": " + std::to_string(p_.rows()) + " data rows, but rows from " + std::to_string(a.firstRow) +
                    " of " + a.input + " asked (rows must match one to one)");
  }

  Prediction<double> predict(InputStream& in, const Block& b) override {
    const EvaluationSet& s = in.set();
    records_.resize(std::size_t(b.n));
    Prediction<double> pred;
    if (boxCol_ >= 0) pred.boxes.resize(s.dim, b.n * s.horizon);
    if (attrCol_ >= 0) pred.attributes.resize(3, b.n * s.horizon);
    if (crossCol_ >= 0) pred.crossing.resize(2, b.n * s.horizon);
    if (stdCol_ >= 0) pred.std.resize(s.dim, b.n * s.horizon);
    for (Eigen::Index k = 0; k < b.n; ++k) {
      auto& r = records_[std::size_t(k)];
      if (!p_.next(r))
        throw Error(p_.path() + ": " + std::to_string(p_.rows()) + " data rows, but " + in.reader().path() +
                    " has " + std::to_string(in.countRows()) + " (rows must match one to one)");
      // Where both files identify the rows, the identities must agree.
      const auto& ir = b.records[std::size_t(k)];
      for (const auto& [ci, cp] : ids_)
        if (r.fields[cp] != ir.fields[ci])
          throw Error(p_.where(r, cp) + ": " + cellText(r.fields[cp]) + " does not match " + in.reader().where(ir, ci) +
                      " " + cellText(ir.fields[ci]));
      if (rowCol_ >= 0 && r.fields[std::size_t(rowCol_)] != std::to_string(b.first + k))
        throw Error(p_.where(r, std::size_t(rowCol_)) + ": " + cellText(r.fields[std::size_t(rowCol_)]) + ", expected " +
                    std::to_string(b.first + k) + " (the predictions must be in the input's row order)");
      if (boxCol_ >= 0) readListCell(p_, r, std::size_t(boxCol_), shape_, s.horizon, pred.boxes, k);
      if (attrCol_ >= 0) readListCell(p_, r, std::size_t(attrCol_), attrShape_, s.horizon, pred.attributes, k);
      if (crossCol_ >= 0) readListCell(p_, r, std::size_t(crossCol_), crossShape_, s.horizon, pred.crossing, k);
      if (stdCol_ >= 0) readListCell(p_, r, std::size_t(stdCol_), shape_, s.horizon, pred.std, k);
      if (modesCol_ >= 0) scoreModes(in, b, k, r);
      dropText(r, {});
    }
    return pred;
  }
  void skip(InputStream& in, const Block& b) override { predict(in, b); }
  std::string where(const InputStream&, const Block&, Eigen::Index k, Part part) const override {
    const std::size_t col = part == Part::attribute ? std::size_t(attrCol_)
                            : part == Part::crossing ? std::size_t(crossCol_)
                            : part == Part::std      ? std::size_t(stdCol_)
                            : boxCol_ >= 0           ? std::size_t(boxCol_)
                                                     : std::size_t(modesCol_);
    return p_.where(records_[std::size_t(k)], col);
  }
  bool predictsAttributes() const override { return attrCol_ >= 0; }
  bool predictsCrossing() const override { return crossCol_ >= 0; }
  bool predictsBoxes() const override { return boxCol_ >= 0; }
  std::optional<MultimodalAccumulator<double>> multimodalPart() const override {
    if (modesCol_ < 0 || modesShape_.modes < 0) return std::nullopt;
    if (total_) return total_;
    // No complete batch (--batch-mean) in these rows: an empty accumulator of their shape.
    return MultimodalAccumulator<double>(modesShape_.modes, modes_.cols() / modesShape_.modes, options_);
  }
  void finish(const InputStream& in) override {
    CsvRecord r;
    if (toEnd_ && p_.next(r)) {
      std::size_t rows = p_.rows();
      while (p_.next(r)) rows = p_.rows();
      throw Error(p_.path() + ": " + std::to_string(rows) + " data rows, but " + in.reader().path() + " has " +
                  std::to_string(in.set().n) + " (rows must match one to one)");
    }
  }

 private:
  // Row k of block b's predicted_modes (and mode_probabilities) against its true
  // boxes, into the accumulator of its batch. Row 0 fixes K: its cell is parsed once
  // to count and check its modes before the one-row buffer (D x K * horizon) is sized.
  void scoreModes(const InputStream& in, const Block& b, Eigen::Index k, const CsvRecord& r) {
    const EvaluationSet& s = in.set();
    const std::size_t mc = std::size_t(modesCol_);
    const std::string where = p_.where(r, mc);
    if (modesShape_.modes < 0) {
      const Eigen::Index K = parseModesCell<double>(r.fields[mc], modesShape_, s.horizon, nullptr, where);
      if (request_.k && *request_.k > K)
        throw Error(where + ": --k " + std::to_string(*request_.k) + " exceeds the " + std::to_string(K) +
                    (K == 1 ? " mode" : " modes") + " of row 0");
      modesShape_.modes = K;
      detail::asError(where, [&] {
        modes_.resize(s.dim, K * s.horizon);
        probs_.resize(K, probCol_ >= 0 ? 1 : 0);
      });
      MultimodalOptions o;
      o.k = request_.k;
      o.missThreshold = request_.missThreshold;
      options_ = o;
      total_.reset();
      if (!request_.batchMean) total_.emplace(K, s.horizon, o);
      else pending_.emplace(K, s.horizon, o);
    }
    const Eigen::Index K = modesShape_.modes;
    parseModesCell(r.fields[mc], modesShape_, s.horizon, &modes_, where);
    if (probCol_ >= 0) {
      const std::size_t pc = std::size_t(probCol_);
      const auto p = parseFlatList<double>(r.fields[pc], p_.where(r, pc));
      if (p.size() != K)
        throw Error(p_.where(r, pc) + ": " + std::to_string(p.size()) + (p.size() == 1 ? " entry" : " entries") +
                    ", expected " + std::to_string(K) + " (one per mode of predicted_modes)");
      for (Eigen::Index m = 0; m < K; ++m) {
        if (!(p(m) >= 0 && p(m) <= 1)) {
          std::string text;
          appendPythonFloat(text, p(m));
          throw Error(p_.where(r, pc) + ": probability " + text + " of mode " + std::to_string(m) + " outside [0, 1]");
        }
        probs_(m, 0) = p(m);
      }
    }
    const Eigen::Index row = b.first + k;
    MultimodalAccumulator<double>& acc = request_.batchMean ? *pending_ : *total_;
    try {
      const Eigen::Ref<const Batch> truth = b.truth.middleCols(k * s.horizon, s.horizon);
      const Eigen::Ref<const Batch> q = probs_;
      acc.add(modes_, truth, probCol_ >= 0 ? &q : nullptr);
    } catch (const Error& e) {  // the checks above leave none: a bug's message, placed
      throw Error(where + ": " + e.what());
    }
    if (request_.batchMean && (row + 1) % request_.batchMean == 0) {
      // A complete batch: its tracks count (the mean of equal batches' means is the
      // pooled mean over the complete batches' tracks).
      if (total_) total_->merge(*pending_);
      else total_ = std::move(*pending_);
      pending_.emplace(K, s.horizon, options_);
    }
  }

  CsvReader p_;
  std::ptrdiff_t boxCol_, attrCol_, crossCol_, stdCol_, rowCol_;  // rowCol_: bboxpred predict's 0-based `row`
  bool toEnd_;  // the rows read go to the input's end: the file must end there too
  std::ptrdiff_t modesCol_ = -1, probCol_ = -1;
  std::vector<std::pair<std::size_t, std::size_t>> ids_;
  ListShape shape_, attrShape_, crossShape_;
  ModesShape modesShape_;  // modes: row 0's K once read
  ModesRequest request_;
  MultimodalOptions options_;
  Batch modes_, probs_;  // one row's: D x (K * horizon), K x 1
  std::optional<MultimodalAccumulator<double>> total_, pending_;  // pending_: --batch-mean's current batch
  std::vector<CsvRecord> records_;
};

/// The PV-LSTM model of a weights file, run on the observed boxes.
template <typename Scalar>
class ModelSource : public PredictionSource {
 public:
  ModelSource(const SourceArgs& a, const InputStream& in) : PredictionSource(a.model.weights), model_(load(a, in)) {
    if (in.set().observe < 2)
      throw Error(a.input + ": row 0 has " + std::to_string(in.set().observe) +
                  " observed box(es); the model needs at least 2");
    if (in.set().dim != model_.config().boxDim())
      throw Error(a.input + ": boxes of " + std::to_string(in.set().dim) + " numbers, but " + a.model.weights +
                  " is a model of the task " + taskName(model_.config().task) + " (" +
                  std::to_string(model_.config().boxDim()) + ")");
    ObserveCheck(model_.config().observe, a.model.strict)(in.set().observe, a.input + ": row 0");
    ws_ = model_.makeWorkspace(64);
  }
  std::string form() const override { return describeWeights(model_); }
  std::string distribution() const override { return model_.uncertainty() ? model_.uncertainty()->distribution : ""; }
  double crossingThreshold(const LoadOptions&) const override { return model_.config().crossingThreshold; }
  Prediction<double> predict(InputStream& in, const Block& b) override {
    obs_ = b.observed.cast<Scalar>();
    if (!obs_.allFinite())  // finite doubles beyond float's range
      for (Eigen::Index c = 0; c < obs_.cols(); ++c)
        if (!obs_.col(c).allFinite())
          throw Error(in.reader().where(b.records[std::size_t(c / in.set().observe)], in.observedColumn()) +
                      ": value out of range of float in box " + std::to_string(c % in.set().observe));
    model_.predict(obs_, in.set().observe, in.set().horizon, ws_, out_);
    Prediction<double> p;  // by member: Prediction may gain parts this source does not fill
    p.boxes = out_.boxes.template cast<double>();
    p.attributes = out_.attributes.template cast<double>();
    p.crossing = out_.crossing.template cast<double>();
    p.std = out_.std.template cast<double>();
    return p;
  }
  std::string where(const InputStream& in, const Block& b, Eigen::Index k, Part) const override {
    return in.reader().where(b.records[std::size_t(k)], in.observedColumn()) + " (model prediction)";
  }
  bool predictsAttributes() const override { return model_.config().attribute(); }
  bool predictsCrossing() const override { return model_.config().crossing(); }

 private:
  static PVLSTM<Scalar> load(const SourceArgs& a, const InputStream& in) {
    LoadOptions o = a.model.load();
    o.horizon = in.set().horizon;
    return loadModel<Scalar>(a.model, o);
  }
  PVLSTM<Scalar> model_;
  typename PVLSTM<Scalar>::Workspace ws_;
  TrackBatch<Scalar> obs_;
  Prediction<Scalar> out_;
};

}  // namespace

void Warnings::add(Eigen::Index row, std::string w) {
  if (!batch_) return commit(std::move(w));
  if (!pending_.empty() && pending_.front().first / batch_ < row / batch_) flush();
  pending_.emplace_back(row, std::move(w));
}

void Warnings::finish(Eigen::Index rows) {
  if (batch_ && !pending_.empty() && pending_.front().first < rows / batch_ * batch_) flush();
  pending_.clear();
}

void Warnings::print(std::ostream& out) const {
  for (const auto& w : shown_) out << "warning: " << shown(w) << "\n";
  if (count_ > kShown)
    out << "warning: ... and " << count_ - kShown << " more degenerate box" << (count_ - kShown == 1 ? "" : "es")
        << "\n";
}

void Warnings::commit(std::string w) {
  if (count_++ < kShown) shown_.push_back(std::move(w));
}

void Warnings::flush() {
  for (auto& p : pending_) commit(std::move(p.second));
  pending_.clear();
}

std::unique_ptr<PredictionSource> makeSource(const SourceArgs& a, const InputStream& in, const Limits& limits,
                                             const ModesRequest* modes) {
  if (!a.predictions.empty()) return std::make_unique<FileSource>(a, in, limits, modes);
  if (!a.model.weights.empty()) {
    if (a.model.useDouble) return std::make_unique<ModelSource<double>>(a, in);
    return std::make_unique<ModelSource<float>>(a, in);
  }
  return std::make_unique<BaselineSource>(a, in);
}

}  // namespace bboxpred::cli
