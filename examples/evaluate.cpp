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
#include <bboxpred/error.hpp>
#include <bboxpred/metrics.hpp>
#include <bboxpred/prediction.hpp>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstdio>
#include <functional>
#include <iostream>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace {

using bboxpred::CsvTable;
using bboxpred::Error;
using bboxpred::Prediction;
using Batch = bboxpred::TrackBatch<double>;

const char* const kUsage =
    "usage: bboxpred evaluate --input tracks.csv (--predictions preds.csv | --weights W.safetensors\n"
    "                         | --baseline NAME) [--task T] [--horizon N] [--json] [--per-step]\n"
    "                         [--batch-mean B] [--double] [--bf16]\n"
    "                         [--attribute-target observed|future] [--window K]\n"
    "\n"
    "  --input FILE        CSV with bounding_box (observed) and future_bounding_box columns\n"
    "                      (the public repository's layout); label / future_label one-hot\n"
    "                      attributes are used for the action accuracy when present\n"
    "  --predictions FILE  CSV with one row per input row and a predicted_bounding_box\n"
    "                      column (absolute boxes), optionally predicted_attribute\n"
    "  --weights FILE      run the PV-LSTM model of this weights file (float; --double,\n"
    "                      --bf16 as for predict; --task for files without metadata)\n"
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
  std::string attributeTarget = "observed";
  Eigen::Index horizon = -1;  // -1: the input's T_pred
  Eigen::Index batchMean = 0;  // 0: pooled
  Eigen::Index window = 1;
  bool json = false;
  bool perStep = false;
};

struct UsageError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

Eigen::Index parseCount(const std::string& opt, const std::string& v) {
  std::size_t used = 0;
  long long n = 0;
  try {
    n = std::stoll(v, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != v.size() || n < 1) throw UsageError(opt + " needs a positive integer, got '" + v + "'");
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
      if (inlineValue) return value;
      if (i + 1 >= argc) throw UsageError(opt + " needs a value");
      return argv[++i];
    };
    if (opt == "--input") a.input = next();
    else if (opt == "--predictions") a.predictions = next();
    else if (opt == "--baseline") a.baseline = next();
    else if (opt == "--weights") a.weights = next();
    else if (opt == "--task") a.task = next();
    else if (opt == "--double" && !inlineValue) a.useDouble = true;
    else if (opt == "--bf16" && !inlineValue) a.bf16 = true;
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
  if (int(!a.predictions.empty()) + int(!a.baseline.empty()) + int(!a.weights.empty()) != 1)
    throw UsageError("give exactly one of --predictions, --weights and --baseline");
  if (!a.baseline.empty() && a.baseline != "zero-velocity" && a.baseline != "constant-velocity")
    throw UsageError("unknown baseline '" + a.baseline + "' (zero-velocity, constant-velocity)");
  if (a.attributeTarget != "observed" && a.attributeTarget != "future")
    throw UsageError("--attribute-target is 'observed' or 'future', got '" + a.attributeTarget + "'");
  return a;
}

/// The input file, parsed: everything a prediction source and the metrics need.
struct EvaluationSet {
  CsvTable table;
  Eigen::Index n = 0;        // tracks (rows)
  Eigen::Index observe = 0;  // T_obs
  Eigen::Index future = 0;   // T_pred in the file
  Eigen::Index horizon = 0;  // steps evaluated, <= future
  bool horizonGiven = false;
  Batch observed;  // 6 x (n * observe)
  Batch truth;     // 6 x (n * horizon)
  Batch targets;   // 3 x (n * horizon) one-hot attribute targets, or empty (loadTargets)
  std::string targetColumn;
};

/// Reads a list column whose cells must all hold `expect` entries (or >= `atLeast`
/// when expect < 0); returns dim x (rows * keep) with the first `keep` entries per row.
Batch readListColumn(const CsvTable& t, std::size_t col, int dim, Eigen::Index expect,
                     Eigen::Index atLeast, Eigen::Index keep, const std::string& why) {
  const auto rows = static_cast<Eigen::Index>(t.rows.size());
  Batch out(dim, rows * keep);
  for (std::size_t r = 0; r < t.rows.size(); ++r) {
    const std::string where = t.where(r, col);
    const Batch m = bboxpred::parseNestedList<double>(t.rows[r][col], dim, where);
    if (expect >= 0 && m.cols() != expect)
      throw Error(where + ": " + std::to_string(m.cols()) + " entries, expected " +
                  std::to_string(expect) + " " + why);
    if (m.cols() < atLeast)
      throw Error(where + ": " + std::to_string(m.cols()) + " entries, fewer than " +
                  std::to_string(atLeast) + " " + why);
    out.middleCols(static_cast<Eigen::Index>(r) * keep, keep) = m.leftCols(keep);
  }
  return out;
}

/// Length (entries) of the list in the first row's cell, for the per-file lengths.
Eigen::Index firstLength(const CsvTable& t, std::size_t col, int dim) {
  return bboxpred::parseNestedList<double>(t.rows[0][col], dim, t.where(0, col)).cols();
}

EvaluationSet loadInput(const EvaluateArgs& a) {
  EvaluationSet s;
  s.table = bboxpred::readCsv(a.input);
  const CsvTable& t = s.table;
  if (t.rows.empty()) throw Error(a.input + ": no data rows");
  const std::size_t obsCol = t.requireColumn("bounding_box");
  const std::size_t futCol = t.requireColumn("future_bounding_box");
  s.n = static_cast<Eigen::Index>(t.rows.size());
  s.observe = firstLength(t, obsCol, 6);
  s.future = firstLength(t, futCol, 6);
  if (s.observe < 1) throw Error(t.where(0, obsCol) + ": no observed boxes");
  if (s.future < 1) throw Error(t.where(0, futCol) + ": no future boxes");
  s.horizonGiven = a.horizon > 0;
  s.horizon = s.horizonGiven ? a.horizon : s.future;
  if (s.horizon > s.future)
    throw Error(a.input + ": --horizon " + std::to_string(s.horizon) + " exceeds the " +
                std::to_string(s.future) + " future boxes of " + t.where(0, futCol));
  const std::string rowOne = "like row 1";
  s.observed = readListColumn(t, obsCol, 6, s.observe, 0, s.observe, rowOne);
  s.truth = readListColumn(t, futCol, 6, s.future, 0, s.horizon, rowOne);

  s.targetColumn = a.attributeTarget == "future" ? "future_label" : "label";
  if (a.attributeTarget == "future" && t.column(s.targetColumn) < 0)
    throw Error(a.input + ": --attribute-target future needs a 'future_label' column");
  return s;
}

/// Attribute targets, read when the source predicts attributes: the public loader
/// takes label[i] of the OBSERVED frames for future step i; --attribute-target future
/// uses future_label. Empty when the input has no such column.
void loadTargets(const EvaluateArgs& a, EvaluationSet& s) {
  const CsvTable& t = s.table;
  const std::ptrdiff_t lc = t.column(s.targetColumn);
  if (lc < 0) return;
  s.targets = readListColumn(
      t, static_cast<std::size_t>(lc), 3, -1, s.horizon, s.horizon,
      a.attributeTarget == "future"
          ? "(the horizon)"
          : "(the public loader takes the targets of future steps 0 .. horizon-1 from the "
            "observed frames' labels; try --attribute-target future)");
}

/// Where the predictions of input row `row` (0-based) come from, for messages.
using RowLocator = std::function<std::string(std::size_t row)>;

/// A prediction source: the whole input in, absolute future boxes (6 x (n * horizon))
/// and optional attribute probabilities (3 x (n * horizon)) out.
struct PredictionSource {
  std::string name;
  std::function<Prediction<double>(const EvaluationSet&)> predict;
  RowLocator where;
};

PredictionSource baselineSource(const EvaluateArgs& a, const EvaluationSet& s) {
  PredictionSource src;
  src.name = a.baseline;
  const std::string input = a.input;
  const CsvTable* t = &s.table;
  const std::size_t obsCol = t->requireColumn("bounding_box");
  src.where = [t, obsCol, name = a.baseline](std::size_t row) {
    return t->where(row, obsCol) + " (" + name + " prediction)";
  };
  if (a.baseline == "zero-velocity") {
    src.predict = [](const EvaluationSet& e) {
      return bboxpred::ZeroVelocity<double>().predict(e.observed, e.observe, e.horizon);
    };
  } else {
    bboxpred::ConstantVelocity<double>::Options o;
    o.window = a.window;
    if (s.observe <= a.window)
      throw Error(input + ": constant-velocity with --window " + std::to_string(a.window) +
                  " needs at least " + std::to_string(a.window + 1) + " observed boxes, " +
                  t->where(0, obsCol) + " has " + std::to_string(s.observe));
    src.predict = [o](const EvaluationSet& e) {
      return bboxpred::ConstantVelocity<double>(o).predict(e.observed, e.observe, e.horizon);
    };
  }
  return src;
}

/// Predictions read from a CSV whose rows match the input's.
PredictionSource fileSource(const EvaluateArgs& a, const EvaluationSet& s) {
  auto table = std::make_shared<CsvTable>(bboxpred::readCsv(a.predictions));
  const CsvTable& p = *table;
  if (static_cast<Eigen::Index>(p.rows.size()) != s.n)
    throw Error(a.predictions + ": " + std::to_string(p.rows.size()) + " data rows, but " +
                a.input + " has " + std::to_string(s.n) + " (rows must match one to one)");
  // Where both files identify the rows, the identities must agree.
  for (const char* key : {"ID", "scene", "frame"}) {
    const std::ptrdiff_t ci = s.table.column(key), cp = p.column(key);
    if (ci < 0 || cp < 0) continue;
    for (std::size_t r = 0; r < p.rows.size(); ++r)
      if (p.rows[r][static_cast<std::size_t>(cp)] != s.table.rows[r][static_cast<std::size_t>(ci)])
        throw Error(p.where(r, static_cast<std::size_t>(cp)) + ": '" +
                    p.rows[r][static_cast<std::size_t>(cp)] + "' does not match " +
                    s.table.where(r, static_cast<std::size_t>(ci)) + " '" +
                    s.table.rows[r][static_cast<std::size_t>(ci)] + "'");
  }
  const std::size_t boxCol = p.requireColumn("predicted_bounding_box");
  PredictionSource src;
  src.name = a.predictions;
  src.where = [table, boxCol](std::size_t row) { return table->where(row, boxCol); };
  const std::ptrdiff_t attrCol = p.column("predicted_attribute");
  const Eigen::Index expect = s.horizonGiven ? -1 : s.future;
  const std::string why = s.horizonGiven ? "(the horizon)" : "(the input's future_bounding_box length)";
  src.predict = [table, boxCol, attrCol, expect, why](const EvaluationSet& e) {
    Prediction<double> pred;
    pred.boxes = readListColumn(*table, boxCol, 6, expect, e.horizon, e.horizon, why);
    if (attrCol >= 0)
      pred.attributes = readListColumn(*table, static_cast<std::size_t>(attrCol), 3, expect,
                                       e.horizon, e.horizon, why);
    return pred;
  };
  return src;
}

/// The PV-LSTM model of a weights file, run on the observed boxes.
template <typename Scalar>
PredictionSource modelSource(const EvaluateArgs& a, const EvaluationSet& s) {
  bboxpred::LoadOptions o;
  if (!a.task.empty()) o.task = bboxpred::parseTask(a.task, "--task");
  o.bf16Weights = a.bf16;
  o.horizon = s.horizon;
  const auto model = std::make_shared<const bboxpred::PVLSTM<Scalar>>(bboxpred::PVLSTM<Scalar>::load(a.weights, o));
  PredictionSource src;
  src.name = a.weights;
  const CsvTable* t = &s.table;
  const std::size_t obsCol = t->requireColumn("bounding_box");
  src.where = [t, obsCol](std::size_t row) { return t->where(row, obsCol) + " (model prediction)"; };
  src.predict = [model](const EvaluationSet& e) {
    const auto p = model->predict(e.observed.cast<Scalar>(), e.observe, e.horizon);
    return Prediction<double>{p.boxes.template cast<double>(), p.attributes.template cast<double>()};
  };
  return src;
}

PredictionSource makeSource(const EvaluateArgs& a, const EvaluationSet& s) {
  if (!a.predictions.empty()) return fileSource(a, s);
  if (!a.weights.empty()) return a.useDouble ? modelSource<double>(a, s) : modelSource<float>(a, s);
  return baselineSource(a, s);
}

/// Non-finite predictions cannot be evaluated; degenerate boxes can (IoU 0) and are
/// reported. Returns the warnings.
std::vector<std::string> checkBoxes(const EvaluationSet& s, const PredictionSource& src,
                                    const Prediction<double>& p) {
  if (p.boxes.rows() != 6 || p.boxes.cols() != s.n * s.horizon)
    throw Error(src.name + ": the prediction source returned " + std::to_string(p.boxes.rows()) +
                " x " + std::to_string(p.boxes.cols()) + " boxes, expected 6 x " +
                std::to_string(s.n * s.horizon));
  if (p.attributes.size() > 0 && (p.attributes.rows() != 3 || p.attributes.cols() != s.n * s.horizon))
    throw Error(src.name + ": the prediction source returned " +
                std::to_string(p.attributes.rows()) + " x " + std::to_string(p.attributes.cols()) +
                " attributes, expected 3 x " + std::to_string(s.n * s.horizon));
  std::vector<std::string> warnings;
  const std::size_t futCol = s.table.requireColumn("future_bounding_box");
  for (Eigen::Index k = 0; k < s.n; ++k)
    for (Eigen::Index t = 0; t < s.horizon; ++t) {
      const Eigen::Index c = k * s.horizon + t;
      const auto row = static_cast<std::size_t>(k);
      const std::string box = ", box " + std::to_string(t + 1);
      if (!p.boxes.col(c).allFinite())
        throw Error(src.where(row) + box + ": non-finite predicted box");
      if (p.attributes.size() > 0 && !p.attributes.col(c).allFinite())
        throw Error(src.where(row) + box + ": non-finite predicted attribute");
      if (bboxpred::isDegenerateBox(s.truth.col(c)))
        warnings.push_back(s.table.where(row, futCol) + box +
                           ": degenerate ground-truth box (a size <= 0), IoU counted as 0");
      if (bboxpred::isDegenerateBox(p.boxes.col(c)))
        warnings.push_back(src.where(row) + box +
                           ": degenerate predicted box (a size <= 0), IoU counted as 0");
    }
  return warnings;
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
    EvaluationSet set = loadInput(args);
    const PredictionSource source = makeSource(args, set);
    const Prediction<double> pred = source.predict(set);
    if (pred.attributes.size() > 0) loadTargets(args, set);
    const std::vector<std::string> warnings = checkBoxes(set, source, pred);
    constexpr std::size_t kMaxWarnings = 10;
    for (std::size_t i = 0; i < warnings.size() && i < kMaxWarnings; ++i)
      std::cerr << "warning: " << warnings[i] << "\n";
    if (warnings.size() > kMaxWarnings)
      std::cerr << "warning: ... and " << warnings.size() - kMaxWarnings
                << " more degenerate boxes\n";

    bboxpred::MetricsOptions opt;
    if (args.batchMean > 0) opt = bboxpred::MetricsOptions::reference(args.batchMean);
    bboxpred::MetricsAccumulator<double> acc(set.horizon, opt);
    const bool attrs = pred.attributes.size() > 0 && set.targets.size() > 0;
    if (attrs)
      acc.add(pred.boxes, set.truth, pred.attributes, set.targets);
    else
      acc.add(pred.boxes, set.truth);
    const bboxpred::Metrics m = acc.finalize();
    if (args.json)
      std::cout << toJson(args, set, source, m).dump(1) << "\n";
    else
      printTable(std::cout, args, set, source, m, pred.attributes.size() > 0);
    return 0;
  } catch (const Error& e) {
    std::cerr << "bboxpred evaluate: " << e.what() << "\n";
    return 1;
  }
}

}  // namespace bboxpred::cli
