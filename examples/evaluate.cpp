// bboxpred evaluate — the paper's metrics of a prediction source on a CSV in the public
// repository's layout. See docs/metrics.md.
//
//   bboxpred evaluate --input tracks.csv (--predictions preds.csv | --baseline NAME)
//                     [--horizon N] [--json] [--per-step] [--batch-mean B]
//                     [--attribute-target observed|future] [--window K]
//
// Exit status: 0 evaluated, 1 the input cannot be evaluated (message names the file,
// line and column), 2 bad command line.
#include "cli.hpp"

#include <bboxpred/baselines.hpp>
#include <bboxpred/pvlstm.hpp>
#include <bboxpred/csv.hpp>
#include <bboxpred/python_literal.hpp>
#include <bboxpred/error.hpp>
#include <bboxpred/metrics.hpp>
#include <bboxpred/prediction.hpp>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstdio>
#include <iostream>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace {

using bboxpred::Error;
using bboxpred::Prediction;
using Batch = bboxpred::TrackBatch<double>;

const char* const kUsage =
    "usage: bboxpred evaluate --input tracks.csv (--predictions preds.csv | --weights W.safetensors\n"
    "                         | --baseline NAME) [--task T] [--horizon N] [--json] [--per-step]\n"
    "                         [--batch-mean B] [--double] [--bf16] [--kernel K]\n"
    "                         [--attribute-target observed|future] [--window K]\n"
    "\n"
    "  --input FILE        CSV with bounding_box (observed) and future_bounding_box columns\n"
    "                      (the public repository's layout); label / future_label one-hot\n"
    "                      attributes are used for the action accuracy when present\n"
    "  --predictions FILE  CSV with one row per input row and a predicted_bounding_box\n"
    "                      column (absolute boxes), optionally predicted_attribute\n"
    "  --weights FILE      run the PV-LSTM model of this weights file (float; --double,\n"
    "                      --bf16, --kernel as for predict; --task for files without\n"
    "                      metadata)\n"
    "  --baseline NAME     zero-velocity (the paper's Zero-Vel) or constant-velocity\n"
    "  --window K          constant-velocity: mean of the last K velocities (default 1)\n"
    "  --horizon N         evaluate the first N future steps (default: all)\n"
    "  --batch-mean B      the public test.py's aggregation: mean of per-batch means over\n"
    "                      batches of B tracks in file order, last partial batch dropped\n"
    "                      (B = 100 reproduces it); default: pooled mean over all tracks\n"
    "  --attribute-target  observed (default, the public loader: label[0 .. N-1]) or\n"
    "                      future (future_label)\n"
    "  --json              one JSON object on stdout\n"
    "  --per-step          also report every metric at every future step\n";

struct EvaluateArgs {
  std::string input;
  std::string predictions;
  std::string baseline;
  std::string weights;
  std::string task;
  bool useDouble = false, bf16 = false;
  bboxpred::Kernel kernel = bboxpred::Kernel::automatic;
  std::string attributeTarget = "observed";
  Eigen::Index horizon = -1;  // -1: the input's T_pred
  Eigen::Index batchMean = 0;  // 0: pooled
  Eigen::Index window = 1;
  bool json = false;
  bool perStep = false;
};

using bboxpred::cli::UsageError;

Eigen::Index parseCount(const std::string& opt, const std::string& v) {
  std::size_t used = 0;
  long long n = 0;
  try {
    n = std::stoll(v, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != v.size() || n < 1) throw UsageError(opt + " needs a positive integer, got '" + v + "'");
  if (n > bboxpred::Limits().maxSteps && opt != "--batch-mean")
    throw UsageError(opt + " " + v + " exceeds the limit of " + std::to_string(bboxpred::Limits().maxSteps));
  return static_cast<Eigen::Index>(n);
}

EvaluateArgs parseArgs(int argc, char** argv) {
  EvaluateArgs a;
  for (int i = 1; i < argc; ++i) {
    std::string opt = argv[i], value;
    bool inlineValue = false;
    if (const auto eq = opt.find('='); opt.rfind("--", 0) == 0 && eq != std::string::npos) {
      value = opt.substr(eq + 1);
      opt = opt.substr(0, eq);
      inlineValue = true;
    }
    const auto next = [&]() -> std::string {
      if (!inlineValue) {
        if (i + 1 >= argc) throw UsageError(opt + " needs a value");
        value = argv[++i];
      }
      if (value.empty()) throw UsageError(opt + " needs a non-empty value");
      return value;
    };
    if (opt == "--input") a.input = next();
    else if (opt == "--predictions") a.predictions = next();
    else if (opt == "--baseline") a.baseline = next();
    else if (opt == "--weights") a.weights = next();
    else if (opt == "--task") a.task = next();
    else if (opt == "--double" && !inlineValue) a.useDouble = true;
    else if (opt == "--bf16" && !inlineValue) a.bf16 = true;
    else if (opt == "--kernel") a.kernel = bboxpred::cli::kernelOption(next());
    else if (opt == "--horizon") a.horizon = parseCount(opt, next());
    else if (opt == "--batch-mean") a.batchMean = parseCount(opt, next());
    else if (opt == "--window") a.window = parseCount(opt, next());
    else if (opt == "--attribute-target") a.attributeTarget = next();
    else if (opt == "--json" && !inlineValue) a.json = true;
    else if (opt == "--per-step" && !inlineValue) a.perStep = true;
    else if ((opt == "--help" || opt == "-h") && !inlineValue) throw UsageError("");
    else throw UsageError("unknown argument '" + std::string(argv[i]) + "'");
  }
  if (a.input.empty()) throw UsageError("--input is required");
  if (a.bf16 && a.useDouble) throw UsageError("--bf16 and --double: BF16 weights are for float models");
  if (!a.task.empty()) {
    try {
      bboxpred::parseTask(a.task, "--task");
    } catch (const Error& e) {
      throw UsageError(e.what());
    }
  }
  if (int(!a.predictions.empty()) + int(!a.baseline.empty()) + int(!a.weights.empty()) != 1)
    throw UsageError("give exactly one of --predictions, --weights and --baseline");
  if (!a.baseline.empty() && a.baseline != "zero-velocity" && a.baseline != "constant-velocity")
    throw UsageError("unknown baseline '" + a.baseline + "' (zero-velocity, constant-velocity)");
  if (a.attributeTarget != "observed" && a.attributeTarget != "future")
    throw UsageError("--attribute-target is 'observed' or 'future', got '" + a.attributeTarget + "'");
  return a;
}

/// What the input holds, fixed by its first row; every row must agree.
struct EvaluationSet {
  Eigen::Index n = 0;        // tracks (rows) read so far
  Eigen::Index observe = 0;  // T_obs
  Eigen::Index future = 0;   // T_pred in the file
  Eigen::Index horizon = 0;  // steps evaluated, <= future
  bool horizonGiven = false;
  std::string targetColumn;
};

/// A block of consecutive input rows, the unit of streaming.
struct Block {
  Eigen::Index first = 0, n = 0;  // 0-based index of the first row, and the row count
  std::vector<bboxpred::CsvRecord> records;
  Batch observed;  // 6 x (n * observe)
  Batch truth;     // 6 x (n * horizon)
  Batch targets;   // 3 x (n * horizon) attribute targets, or empty (no target column)
};

constexpr Eigen::Index kBlockRows = 1024;

/// Parses list cell `col` of record `r`: `expect` entries (or >= `atLeast` when
/// expect < 0), of which the first `keep` go to out.middleCols(k * keep, keep).
void readListCell(const bboxpred::CsvReader& in, const bboxpred::CsvRecord& r, std::size_t col, int dim,
                  Eigen::Index expect, Eigen::Index atLeast, Eigen::Index keep, const std::string& why,
                  Batch& out, Eigen::Index k) {
  const std::string where = in.where(r, col);
  const Batch m = bboxpred::parseNestedList<double>(r.fields[col], dim, where);
  if (expect >= 0 && m.cols() != expect)
    throw Error(where + ": " + std::to_string(m.cols()) + " entries, expected " + std::to_string(expect) + " " + why);
  if (m.cols() < atLeast)
    throw Error(where + ": " + std::to_string(m.cols()) + " entries, fewer than " + std::to_string(atLeast) + " " +
                why);
  out.middleCols(k * keep, keep) = m.leftCols(keep);
}

/// Frees the text of every field of `r` but those in `keep`: a block keeps its rows'
/// line numbers and identities, not their cells.
void dropText(bboxpred::CsvRecord& r, const std::vector<std::size_t>& keep) {
  for (std::size_t c = 0; c < r.fields.size(); ++c)
    if (std::find(keep.begin(), keep.end(), c) == keep.end()) std::string().swap(r.fields[c]);
}

/// The input CSV, read a block at a time.
class InputStream {
 public:
  InputStream(const EvaluateArgs& a, const bboxpred::Limits& limits)
      : args_(a), in_(a.input, limits), obsCol_(in_.requireColumn("bounding_box")),
        futCol_(in_.requireColumn("future_bounding_box")) {
    set_.targetColumn = a.attributeTarget == "future" ? "future_label" : "label";
    if (a.attributeTarget == "future" && in_.column(set_.targetColumn) < 0)
      throw Error(a.input + ": --attribute-target future needs a 'future_label' column");
    labelCol_ = in_.column(set_.targetColumn);
    set_.horizonGiven = a.horizon > 0;
    bboxpred::CsvRecord first;
    if (!in_.next(first)) throw Error(a.input + ": no data rows");
    set_.observe = bboxpred::parseNestedList<double>(first.fields[obsCol_], 6, in_.where(first, obsCol_)).cols();
    set_.future = bboxpred::parseNestedList<double>(first.fields[futCol_], 6, in_.where(first, futCol_)).cols();
    if (set_.observe < 1) throw Error(in_.where(first, obsCol_) + ": no observed boxes");
    if (set_.future < 1) throw Error(in_.where(first, futCol_) + ": no future boxes");
    bboxpred::detail::checkLimit(in_.where(first, obsCol_) + ": observed boxes", set_.observe, limits.maxSteps, "maxSteps");
    bboxpred::detail::checkLimit(in_.where(first, futCol_) + ": future boxes", set_.future, limits.maxSteps, "maxSteps");
    for (const char* key : {"ID", "scene", "frame"})
      if (in_.column(key) >= 0) keep_.push_back(std::size_t(in_.column(key)));
    set_.horizon = set_.horizonGiven ? a.horizon : set_.future;
    if (set_.horizon > set_.future)
      throw Error(a.input + ": --horizon " + std::to_string(set_.horizon) + " exceeds the " +
                  std::to_string(set_.future) + " future boxes of " + in_.where(first, futCol_));
    pending_ = std::move(first);
    hasPending_ = true;
  }

  const EvaluationSet& set() const { return set_; }
  /// All data rows of the input, reading past the current block (for a message).
  std::size_t countRows() {
    bboxpred::CsvRecord r;
    while (in_.next(r)) {
    }
    return in_.rows();
  }
  const bboxpred::CsvReader& reader() const { return in_; }
  std::size_t observedColumn() const { return obsCol_; }
  std::size_t futureColumn() const { return futCol_; }

  /// The next block, targets included when `withTargets` and the input has them;
  /// false when the input is exhausted.
  bool next(Block& b, bool withTargets) {
    b.first = set_.n;
    b.records.resize(std::size_t(kBlockRows));
    Eigen::Index n = 0;
    while (n < kBlockRows) {
      if (hasPending_) {
        b.records[std::size_t(n)] = std::move(pending_);
        hasPending_ = false;
      } else if (!in_.next(b.records[std::size_t(n)])) {
        break;
      }
      ++n;
    }
    b.records.resize(std::size_t(n));
    b.n = n;
    if (n == 0) return false;
    const EvaluationSet& s = set_;
    b.observed.resize(6, n * s.observe);
    b.truth.resize(6, n * s.horizon);
    const bool targets = withTargets && labelCol_ >= 0;
    b.targets.resize(3, targets ? n * s.horizon : 0);
    const std::string like = "like row 1";
    const std::string why = args_.attributeTarget == "future"
                                ? "(the horizon)"
                                : "(the public loader takes the targets of future steps 0 .. horizon-1 from the "
                                  "observed frames' labels; try --attribute-target future)";
    for (Eigen::Index k = 0; k < n; ++k) {
      const auto& r = b.records[std::size_t(k)];
      readListCell(in_, r, obsCol_, 6, s.observe, 0, s.observe, like, b.observed, k);
      readListCell(in_, r, futCol_, 6, s.future, 0, s.horizon, like, b.truth, k);
      if (targets) readListCell(in_, r, std::size_t(labelCol_), 3, -1, s.horizon, s.horizon, why, b.targets, k);
      dropText(b.records[std::size_t(k)], keep_);
    }
    set_.n += n;
    return true;
  }

 private:
  const EvaluateArgs& args_;
  bboxpred::CsvReader in_;
  std::size_t obsCol_, futCol_;
  std::ptrdiff_t labelCol_ = -1;
  std::vector<std::size_t> keep_;  // identity columns, compared with a predictions file
  EvaluationSet set_;
  bboxpred::CsvRecord pending_;
  bool hasPending_ = false;
};

/// A prediction source: a block of input rows in, absolute future boxes
/// (6 x (n * horizon)) and optional attribute probabilities (3 x (n * horizon)) out.
class PredictionSource {
 public:
  explicit PredictionSource(std::string name) : name(std::move(name)) {}
  virtual ~PredictionSource() = default;
  virtual Prediction<double> predict(InputStream& in, const Block& b) = 0;
  /// Where the prediction of row k of block b comes from, for messages.
  virtual std::string where(const InputStream& in, const Block& b, Eigen::Index k) const {
    return in.reader().where(b.records[std::size_t(k)], in.observedColumn()) + " (" + name + " prediction)";
  }
  /// Called once the input is exhausted.
  virtual void finish(const InputStream&) {}
  virtual bool predictsAttributes() const { return false; }
  const std::string name;
};

class BaselineSource : public PredictionSource {
 public:
  BaselineSource(const EvaluateArgs& a, const InputStream& in) : PredictionSource(a.baseline) {
    if (a.baseline == "constant-velocity") {
      options_.window = a.window;
      if (in.set().observe <= a.window)
        throw Error(a.input + ": constant-velocity with --window " + std::to_string(a.window) + " needs at least " +
                    std::to_string(a.window + 1) + " observed boxes, row 1 has " + std::to_string(in.set().observe));
    }
  }
  Prediction<double> predict(InputStream& in, const Block& b) override {
    const EvaluationSet& s = in.set();
    if (name == "zero-velocity") return bboxpred::ZeroVelocity<double>().predict(b.observed, s.observe, s.horizon);
    return bboxpred::ConstantVelocity<double>(options_).predict(b.observed, s.observe, s.horizon);
  }

 private:
  bboxpred::ConstantVelocity<double>::Options options_;
};

/// Predictions read from a CSV whose rows match the input's, in step with it.
class FileSource : public PredictionSource {
 public:
  FileSource(const EvaluateArgs& a, const InputStream& in, const bboxpred::Limits& limits)
      : PredictionSource(a.predictions), p_(a.predictions, limits), boxCol_(p_.requireColumn("predicted_bounding_box")),
        attrCol_(p_.column("predicted_attribute")), rowCol_(p_.column("row")) {
    for (const char* key : {"ID", "scene", "frame"}) {
      const std::ptrdiff_t ci = in.reader().column(key), cp = p_.column(key);
      if (ci >= 0 && cp >= 0) ids_.emplace_back(std::size_t(ci), std::size_t(cp));
    }
    const EvaluationSet& s = in.set();
    expect_ = s.horizonGiven ? -1 : s.future;
    why_ = s.horizonGiven ? "(the horizon)" : "(the input's future_bounding_box length)";
  }

  Prediction<double> predict(InputStream& in, const Block& b) override {
    const EvaluationSet& s = in.set();
    records_.resize(std::size_t(b.n));
    Prediction<double> pred;
    pred.boxes.resize(6, b.n * s.horizon);
    if (attrCol_ >= 0) pred.attributes.resize(3, b.n * s.horizon);
    for (Eigen::Index k = 0; k < b.n; ++k) {
      auto& r = records_[std::size_t(k)];
      if (!p_.next(r))
        throw Error(p_.path() + ": " + std::to_string(p_.rows()) + " data rows, but " + in.reader().path() +
                    " has " + std::to_string(in.countRows()) + " (rows must match one to one)");
      // Where both files identify the rows, the identities must agree.
      const auto& ir = b.records[std::size_t(k)];
      for (const auto& [ci, cp] : ids_)
        if (r.fields[cp] != ir.fields[ci])
          throw Error(p_.where(r, cp) + ": '" + r.fields[cp] + "' does not match " + in.reader().where(ir, ci) + " '" +
                      ir.fields[ci] + "'");
      if (rowCol_ >= 0 && r.fields[std::size_t(rowCol_)] != std::to_string(b.first + k))
        throw Error(p_.where(r, std::size_t(rowCol_)) + ": '" + r.fields[std::size_t(rowCol_)] + "', expected " +
                    std::to_string(b.first + k) + " (the predictions must be in the input's row order)");
      readListCell(p_, r, boxCol_, 6, expect_, s.horizon, s.horizon, why_, pred.boxes, k);
      if (attrCol_ >= 0) readListCell(p_, r, std::size_t(attrCol_), 3, expect_, s.horizon, s.horizon, why_, pred.attributes, k);
      dropText(r, {});
    }
    return pred;
  }
  std::string where(const InputStream&, const Block&, Eigen::Index k) const override {
    return p_.where(records_[std::size_t(k)], boxCol_);
  }
  bool predictsAttributes() const override { return attrCol_ >= 0; }
  void finish(const InputStream& in) override {
    bboxpred::CsvRecord r;
    if (p_.next(r)) {
      std::size_t rows = p_.rows();
      while (p_.next(r)) rows = p_.rows();
      throw Error(p_.path() + ": " + std::to_string(rows) + " data rows, but " + in.reader().path() + " has " +
                  std::to_string(in.set().n) + " (rows must match one to one)");
    }
  }

 private:
  bboxpred::CsvReader p_;
  std::size_t boxCol_;
  std::ptrdiff_t attrCol_, rowCol_;  // rowCol_: bboxpred predict's 0-based `row`
  std::vector<std::pair<std::size_t, std::size_t>> ids_;
  Eigen::Index expect_ = -1;
  std::string why_;
  std::vector<bboxpred::CsvRecord> records_;
};

/// The PV-LSTM model of a weights file, run on the observed boxes.
template <typename Scalar>
class ModelSource : public PredictionSource {
 public:
  ModelSource(const EvaluateArgs& a, const InputStream& in) : PredictionSource(a.weights), model_(load(a, in)) {
    if (in.set().observe < 2)
      throw Error(a.input + ": row 1 has " + std::to_string(in.set().observe) +
                  " observed box(es); the model needs at least 2");
    ws_ = model_.makeWorkspace(64);
  }
  Prediction<double> predict(InputStream& in, const Block& b) override {
    obs_ = b.observed.cast<Scalar>();
    if (!obs_.allFinite())  // finite doubles beyond float's range
      for (Eigen::Index c = 0; c < obs_.cols(); ++c)
        if (!obs_.col(c).allFinite())
          throw Error(in.reader().where(b.records[std::size_t(c / in.set().observe)], in.observedColumn()) +
                      ": value out of range of float in box " + std::to_string(c % in.set().observe + 1));
    model_.predict(obs_, in.set().observe, in.set().horizon, ws_, out_);
    return Prediction<double>{out_.boxes.template cast<double>(), out_.attributes.template cast<double>()};
  }
  std::string where(const InputStream& in, const Block& b, Eigen::Index k) const override {
    return in.reader().where(b.records[std::size_t(k)], in.observedColumn()) + " (model prediction)";
  }
  bool predictsAttributes() const override { return model_.config().attribute(); }

 private:
  static bboxpred::PVLSTM<Scalar> load(const EvaluateArgs& a, const InputStream& in) {
    bboxpred::LoadOptions o;
    if (!a.task.empty()) o.task = bboxpred::parseTask(a.task, "--task");  // checked by parseArgs
    o.bf16Weights = a.bf16;
    o.kernel = a.kernel;
    o.horizon = in.set().horizon;
    return bboxpred::PVLSTM<Scalar>::load(a.weights, o);
  }
  bboxpred::PVLSTM<Scalar> model_;
  typename bboxpred::PVLSTM<Scalar>::Workspace ws_;
  bboxpred::TrackBatch<Scalar> obs_;
  Prediction<Scalar> out_;
};

std::unique_ptr<PredictionSource> makeSource(const EvaluateArgs& a, const InputStream& in,
                                             const bboxpred::Limits& limits) {
  if (!a.predictions.empty()) return std::make_unique<FileSource>(a, in, limits);
  if (!a.weights.empty()) {
    if (a.useDouble) return std::make_unique<ModelSource<double>>(a, in);
    return std::make_unique<ModelSource<float>>(a, in);
  }
  return std::make_unique<BaselineSource>(a, in);
}

/// Degenerate-box warnings: the first few in full, the rest counted. With --batch-mean B
/// only rows of complete batches count, as in the summary: a row's warnings wait until
/// its batch is known to be complete (a later row, or finish() with the row count).
class Warnings {
 public:
  static constexpr std::size_t kShown = 10;
  explicit Warnings(Eigen::Index batch) : batch_(batch) {}
  void add(Eigen::Index row, std::string w) {
    if (!batch_) return commit(std::move(w));
    if (!pending_.empty() && pending_.front().first / batch_ < row / batch_) flush();
    pending_.emplace_back(row, std::move(w));
  }
  /// After the last of `rows` rows: the pending ones of a dropped partial batch go.
  void finish(Eigen::Index rows) {
    if (batch_ && !pending_.empty() && pending_.front().first < rows / batch_ * batch_) flush();
    pending_.clear();
  }
  const std::vector<std::string>& shown() const { return shown_; }
  std::size_t count() const { return count_; }

 private:
  void commit(std::string w) {
    if (count_++ < kShown) shown_.push_back(std::move(w));
  }
  void flush() {
    for (auto& p : pending_) commit(std::move(p.second));
    pending_.clear();
  }
  Eigen::Index batch_;
  std::vector<std::pair<Eigen::Index, std::string>> pending_;
  std::vector<std::string> shown_;
  std::size_t count_ = 0;
};

/// Non-finite predictions cannot be evaluated; degenerate boxes can (IoU 0) and are
/// reported.
void checkBoxes(const InputStream& in, const Block& b, const PredictionSource& src, const Prediction<double>& p,
                Warnings& warnings) {
  const EvaluationSet& s = in.set();
  if (p.boxes.rows() != 6 || p.boxes.cols() != b.n * s.horizon)
    throw Error(src.name + ": the prediction source returned " + std::to_string(p.boxes.rows()) + " x " +
                std::to_string(p.boxes.cols()) + " boxes, expected 6 x " + std::to_string(b.n * s.horizon));
  if (p.attributes.size() > 0 && (p.attributes.rows() != 3 || p.attributes.cols() != b.n * s.horizon))
    throw Error(src.name + ": the prediction source returned " + std::to_string(p.attributes.rows()) + " x " +
                std::to_string(p.attributes.cols()) + " attributes, expected 3 x " + std::to_string(b.n * s.horizon));
  for (Eigen::Index k = 0; k < b.n; ++k)
    for (Eigen::Index t = 0; t < s.horizon; ++t) {
      const Eigen::Index c = k * s.horizon + t;
      const std::string box = ", step " + std::to_string(t);
      if (!p.boxes.col(c).allFinite()) throw Error(src.where(in, b, k) + box + ": non-finite predicted box");
      if (p.attributes.size() > 0 && !p.attributes.col(c).allFinite())
        throw Error(src.where(in, b, k) + box + ": non-finite predicted attribute");
      if (bboxpred::isDegenerateBox(b.truth.col(c)))
        warnings.add(b.first + k, in.reader().where(b.records[std::size_t(k)], in.futureColumn()) + box +
                                      ": degenerate ground-truth box (a size <= 0), IoU counted as 0");
      if (bboxpred::isDegenerateBox(p.boxes.col(c)))
        warnings.add(b.first + k, src.where(in, b, k) + box + ": degenerate predicted box (a size <= 0), IoU counted as 0");
    }
}

std::string fixed(double v, int digits = 4) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", digits, v);
  return buf;
}

std::string pad(const std::string& s, std::size_t w, bool left = false) {
  if (s.size() >= w) return s;
  return left ? s + std::string(w - s.size(), ' ') : std::string(w - s.size(), ' ') + s;
}

nlohmann::json toJson(const EvaluateArgs& a, const EvaluationSet& s, const PredictionSource& src,
                      const bboxpred::Metrics& m) {
  using nlohmann::json;
  json j;
  j["model"] = src.name;
  j["input"] = a.input;
  j["count"] = m.count;
  j["horizon"] = m.horizon;
  j["observe"] = s.observe;
  j["aggregation"] = m.aggregation == bboxpred::Aggregation::Pooled ? "pooled" : "batch-mean";
  if (m.aggregation == bboxpred::Aggregation::BatchMean) {
    j["batch_size"] = m.batchSize;
    j["dropped"] = m.dropped;
  }
  j["ade"] = m.ade;
  j["fde"] = m.fde;
  j["aiou"] = m.aiou;
  j["fiou"] = m.fiou;
  j["size_error"] = {m.sizeError(0), m.sizeError(1), m.sizeError(2)};
  j["degenerate"] = m.degenerate;
  j["degenerate_predicted"] = m.degeneratePredicted;
  j["degenerate_truth"] = m.degenerateTruth;
  if (m.hasAttributes()) {
    j["accuracy"] = m.finalAccuracy;
    j["accuracy_all_steps"] = m.accuracy;
    j["attribute_target"] = s.targetColumn;
    json conf = json::array();
    for (int r = 0; r < 3; ++r)
      conf.push_back({m.finalConfusion(r, 0), m.finalConfusion(r, 1), m.finalConfusion(r, 2)});
    json classes = json::array();
    for (int c = 0; c < 3; ++c)
      classes.push_back(bboxpred::attributeName(static_cast<bboxpred::Attribute>(c)));
    j["confusion"] = {{"classes", classes},
                      {"rows", "target"},
                      {"final_step", conf}};
  }
  if (a.perStep) {
    json ps;
    std::vector<double> d(m.perStepDisplacement.data(), m.perStepDisplacement.data() + m.horizon);
    std::vector<double> q(m.perStepIou.data(), m.perStepIou.data() + m.horizon);
    ps["displacement"] = d;
    ps["iou"] = q;
    json se = json::array();
    for (Eigen::Index t = 0; t < m.horizon; ++t)
      se.push_back({m.perStepSizeError(0, t), m.perStepSizeError(1, t), m.perStepSizeError(2, t)});
    ps["size_error"] = se;
    if (m.hasAttributes())
      ps["accuracy"] = std::vector<double>(m.perStepAccuracy.data(),
                                           m.perStepAccuracy.data() + m.horizon);
    j["per_step"] = ps;
  }
  return j;
}

void printTable(std::ostream& out, const EvaluateArgs& a, const EvaluationSet& s,
                const PredictionSource& src, const bboxpred::Metrics& m, bool attrsPredicted) {
  out << a.input << ": " << s.n << " tracks, observe " << s.observe << ", horizon " << m.horizon
      << "; ";
  if (m.aggregation == bboxpred::Aggregation::Pooled)
    out << "pooled mean over " << m.count << " tracks\n";
  else
    out << "mean of " << m.count / m.batchSize << " batch means of " << m.batchSize
        << " tracks (" << m.dropped << " tracks of the last partial batch dropped)\n";
  const std::size_t w = std::max<std::size_t>(20, src.name.size() + 2);
  const bool acc = m.hasAttributes();
  out << pad("model", w, true) << pad("ADE", 9) << pad("FDE", 9) << pad("AIOU", 9) << pad("FIOU", 9);
  if (acc) out << pad("action", 10);
  out << "\n" << pad(src.name, w, true) << pad(fixed(m.ade), 9) << pad(fixed(m.fde), 9)
      << pad(fixed(m.aiou), 9) << pad(fixed(m.fiou), 9);
  if (acc) out << pad(fixed(100 * m.finalAccuracy, 1) + " %", 10);
  out << "\n";
  out << "size error |w| |h| |d|: " << fixed(m.sizeError(0)) << " " << fixed(m.sizeError(1)) << " "
      << fixed(m.sizeError(2)) << " m\n";
  if (acc)
    out << "action: accuracy at the last step against '" << s.targetColumn << "', "
        << fixed(100 * m.accuracy, 1) << " % over all steps\n";
  else if (attrsPredicted)
    out << "action: no '" << s.targetColumn << "' column in the input, no accuracy\n";
  if (m.degenerate > 0)
    out << "degenerate: " << m.degenerate << " (track, step) pairs with a size <= 0 ("
        << m.degeneratePredicted << " predicted, " << m.degenerateTruth
        << " ground-truth boxes), IoU counted as 0\n";
  if (a.perStep) {
    out << "\n" << pad("step", 6) << pad("displacement", 14) << pad("IoU", 9) << pad("|w|", 9)
        << pad("|h|", 9) << pad("|d|", 9);
    if (acc) out << pad("action", 10);
    out << "\n";
    for (Eigen::Index t = 0; t < m.horizon; ++t) {
      out << pad(std::to_string(t + 1), 6) << pad(fixed(m.perStepDisplacement(t)), 14)
          << pad(fixed(m.perStepIou(t)), 9) << pad(fixed(m.perStepSizeError(0, t)), 9)
          << pad(fixed(m.perStepSizeError(1, t)), 9) << pad(fixed(m.perStepSizeError(2, t)), 9);
      if (acc) out << pad(fixed(100 * m.perStepAccuracy(t), 1) + " %", 10);
      out << "\n";
    }
  }
}

}  // namespace

namespace bboxpred::cli {

/// `bboxpred evaluate ...`; argv[0] is "evaluate".
int runEvaluate(int argc, char** argv) {
  EvaluateArgs args;
  try {
    args = parseArgs(argc, argv);
  } catch (const UsageError& e) {
    const std::string what = e.what();
    if (what.empty()) {
      std::cout << kUsage;
      return 0;
    }
    std::cerr << "bboxpred evaluate: " << what << "\n" << kUsage;
    return 2;
  }
  try {
    const bboxpred::Limits limits;
    InputStream input(args, limits);
    const std::unique_ptr<PredictionSource> source = makeSource(args, input, limits);
    bboxpred::MetricsOptions opt;
    if (args.batchMean > 0) opt = bboxpred::MetricsOptions::reference(args.batchMean);
    bboxpred::MetricsAccumulator<double> acc(input.set().horizon, opt);
    Warnings warnings(args.batchMean);
    const bool attrsPredicted = source->predictsAttributes();
    Block block;
    while (input.next(block, attrsPredicted)) {
      const Prediction<double> pred = source->predict(input, block);
      checkBoxes(input, block, *source, pred, warnings);
      try {
        if (attrsPredicted && block.targets.size() > 0)
          acc.add(pred.boxes, block.truth, pred.attributes, block.targets, block.first);
        else
          acc.add(pred.boxes, block.truth, block.first);
      } catch (const Error& e) {  // its tracks are counted from 0 over the whole input
        throw Error(args.input + " against " + source->name + ": " + e.what());
      }
    }
    source->finish(input);
    warnings.finish(input.set().n);
    for (const auto& w : warnings.shown()) std::cerr << "warning: " << w << "\n";
    if (warnings.count() > Warnings::kShown)
      std::cerr << "warning: ... and " << warnings.count() - Warnings::kShown << " more degenerate boxes\n";
    const bboxpred::Metrics m = [&] {
      try {
        return acc.finalize();
      } catch (const Error& e) {
        throw Error(args.input + (args.batchMean ? " with --batch-mean " + std::to_string(args.batchMean) : "") +
                    ": " + e.what());
      }
    }();
    if (args.json)
      std::cout << toJson(args, input.set(), *source, m).dump(1, ' ', false, nlohmann::json::error_handler_t::replace) << "\n";
    else
      printTable(std::cout, args, input.set(), *source, m, attrsPredicted);
    return 0;
  } catch (const Error& e) {
    std::cerr << "bboxpred evaluate: " << e.what() << "\n";
    return 1;
  } catch (const std::bad_alloc&) {
    std::cerr << "bboxpred evaluate: " << args.input << ": out of memory\n";
    return 1;
  }
}

}  // namespace bboxpred::cli
