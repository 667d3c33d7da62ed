// bboxpred evaluate: the paper's metrics of a prediction source on a CSV in the public
// repository's layout (docs/metrics.md), streamed a block of rows at a time.
#include "sources.hpp"

#include <bboxpred/metrics.hpp>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <limits>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace bboxpred::cli {
namespace {

struct EvaluateArgs : SourceArgs {
  long batchMean = 0;  // 0: pooled
  bool json = false, perStep = false;
  long k = 0;                // --k: 0 when not given (every mode scored)
  std::string missThreshold;  // --miss-threshold as given; empty: 2
  ModesRequest modes;        // the two, checked (modesRequest())
};

/// --k and --miss-threshold, checked: they score a predictions file's K-mode columns,
/// so with --weights or --baseline they are a usage error, as a threshold that is not a
/// finite number >= 0 is.
ModesRequest modesRequest(const EvaluateArgs& a, const CLI::App& app) {
  for (const char* o : {"--k", "--miss-threshold"})
    if (app.count(o) && a.predictions.empty())
      throw UsageError(std::string(o) + " applies only to --predictions (a file with a predicted_modes column)");
  ModesRequest r;
  if (a.k > 0) r.k = a.k;
  r.batchMean = a.batchMean;
  if (!a.missThreshold.empty()) {
    const std::string& v = a.missThreshold;
    bool ok = false;
    try {
      std::size_t used = 0;
      r.missThreshold = std::stod(v, &used);
      ok = used == v.size() && std::isfinite(r.missThreshold) && r.missThreshold >= 0 &&
           v.find_first_of("xXpP") == std::string::npos;
    } catch (const std::logic_error&) {  // std::stod's invalid_argument, out_of_range
    }
    if (!ok)
      throw UsageError("--miss-threshold = '" + detail::shownValue(v) + "' is not a finite number >= 0");
    if (r.missThreshold == 0) r.missThreshold = 0;  // "-0" is 0, not the -0.0 JSON would write
    r.thresholdGiven = true;
  }
  return r;
}

/// Non-finite predictions cannot be evaluated; degenerate boxes can (IoU 0) and are
/// reported.
void checkBoxes(const InputStream& in, const Block& b, const PredictionSource& src, const Prediction<double>& p,
                Warnings& warnings) {
  const EvaluationSet& s = in.set();
  if (p.boxes.rows() != s.dim || p.boxes.cols() != b.n * s.horizon)
    throw Error(src.name + ": the prediction source returned " + std::to_string(p.boxes.rows()) + " x " +
                std::to_string(p.boxes.cols()) + " boxes, expected " + std::to_string(s.dim) + " x " +
                std::to_string(b.n * s.horizon));
  if (p.crossing.size() > 0 && (p.crossing.rows() != 2 || p.crossing.cols() != b.n * s.horizon))
    throw Error(src.name + ": the prediction source returned " + std::to_string(p.crossing.rows()) + " x " +
                std::to_string(p.crossing.cols()) + " crossing probabilities, expected 2 x " +
                std::to_string(b.n * s.horizon));
  if (p.attributes.size() > 0 && (p.attributes.rows() != 3 || p.attributes.cols() != b.n * s.horizon))
    throw Error(src.name + ": the prediction source returned " + std::to_string(p.attributes.rows()) + " x " +
                std::to_string(p.attributes.cols()) + " attributes, expected 3 x " + std::to_string(b.n * s.horizon));
  for (Eigen::Index k = 0; k < b.n; ++k)
    for (Eigen::Index t = 0; t < s.horizon; ++t) {
      const Eigen::Index c = k * s.horizon + t;
      const std::string box = ", step " + std::to_string(t);
      if (!p.boxes.col(c).allFinite()) throw Error(src.where(in, b, k) + box + ": non-finite predicted box");
      if (p.attributes.size() > 0)
        checkProbabilities(p.attributes, c, [&] { return src.where(in, b, k, PredictionSource::Part::attribute) + box; },
                           "attribute");
      if (p.crossing.size() > 0)
        checkProbabilities(p.crossing, c, [&] { return src.where(in, b, k, PredictionSource::Part::crossing) + box; },
                           "crossing");
      if (isDegenerateBox(b.truth.col(c)))
        warnings.add(b.first + k, in.reader().where(b.records[std::size_t(k)], in.futureColumn()) + box +
                                      ": degenerate ground-truth box (a size <= 0), IoU counted as 0");
      if (isDegenerateBox(p.boxes.col(c)))
        warnings.add(b.first + k, src.where(in, b, k) + box + ": degenerate predicted box (a size <= 0), IoU counted as 0");
    }
}

// A cell at least as wide as its column keeps one space from its neighbour (a huge
// ADE printed in full ran into the FDE).
std::string pad(const std::string& s, std::size_t w, bool left = false) {
  if (s.size() >= w) return left ? s + ' ' : ' ' + s;
  return left ? s + std::string(w - s.size(), ' ') : std::string(w - s.size(), ' ') + s;
}

/// The multimodal keys (the names of Python's bboxpred.multimodal_metrics), into j.
void multimodalJson(nlohmann::json& j, const EvaluateArgs& a, const MultimodalMetrics& mm) {
  j["min_ade"] = mm.minAde;
  j["min_fde"] = mm.minFde;
  j["ade_of_min_fde"] = mm.adeOfMinFde;
  j["miss_rate"] = mm.missRate;
  j["miss_rate_fde"] = mm.missRateFde;
  if (mm.brierMinFde) j["brier_min_fde"] = *mm.brierMinFde;
  j["modes"] = mm.modes;
  j["k"] = a.modes.k.value_or(mm.modes);
  j["miss_threshold"] = a.modes.missThreshold;
  j["multimodal_count"] = mm.count;
}

/// `mp`: the single-mode metrics (predicted_bounding_box, a model, a baseline), or null
/// for K-mode predictions alone; `mm`: the K-mode ones (predicted_modes), or null.
nlohmann::json toJson(const EvaluateArgs& a, const EvaluationSet& s, const PredictionSource& src,
                      const Metrics* mp, const MultimodalMetrics* mm) {
  using nlohmann::json;
  json j;
  j["model"] = src.name;
  if (!src.form().empty()) j["weights_form"] = src.form();
  j["input"] = a.input;
  j["count"] = mp ? mp->count : mm->count;
  j["horizon"] = s.horizon;
  j["observe"] = s.observe;
  j["aggregation"] = a.batchMean ? "batch-mean" : "pooled";
  if (a.batchMean) {
    j["batch_size"] = a.batchMean;
    j["dropped"] = mp ? mp->dropped : std::int64_t(s.n) - mm->count;
  }
  if (mm) multimodalJson(j, a, *mm);
  if (!mp) {
    j["box_dim"] = s.dim;
    if (a.perStep)
      j["per_step"] = {{"min_ade", std::vector<double>(mm->perStepMinAde.data(), mm->perStepMinAde.data() + s.horizon)},
                       {"min_fde", std::vector<double>(mm->perStepMinFde.data(), mm->perStepMinFde.data() + s.horizon)}};
    return j;
  }
  const Metrics& m = *mp;
  j["ade"] = m.ade;
  j["fde"] = m.fde;
  j["aiou"] = m.aiou;
  j["fiou"] = m.fiou;
  j["box_dim"] = m.boxDim;
  j["size_error"] = std::vector<double>(m.sizeError.data(), m.sizeError.data() + m.sizeAxes());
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
      classes.push_back(attributeName(static_cast<Attribute>(c)));
    j["confusion"] = {{"classes", classes},
                      {"rows", "target"},
                      {"final_step", conf}};
  }
  if (m.hasCrossing()) {
    j["state_accuracy"] = m.stateAccuracy;
    j["state_recall"] = m.stateRecall;
    j["state_precision"] = m.statePrecision;
    j["intention_accuracy"] = m.intentionAccuracy;
    j["crossing_count"] = m.crossingCount;
    if (m.intentionScores) {
      const BinaryMetrics& b = *m.intentionScores;
      const auto optional = [](const std::optional<double>& v) { return v ? json(*v) : json(nullptr); };
      j["intention_auc"] = optional(b.auc);
      j["intention_average_precision"] = optional(b.averagePrecision);
      j["intention_f1"] = b.f1;
      j["intention_precision"] = b.precision;
      j["intention_recall"] = b.recall;
      j["intention_balanced_accuracy"] = b.balancedAccuracy;
    }
    const auto conf = [](const Metrics::CrossingConfusion& c) {
      return json::array({{c(0, 0), c(0, 1)}, {c(1, 0), c(1, 1)}});
    };
    j["crossing_confusion"] = {{"classes", {"not_crossing", "crossing"}},
                               {"rows", "target"},
                               {"states", conf(m.stateConfusion)},
                               {"intention", conf(m.intentionConfusion)}};
  }
  if (a.perStep) {
    json ps;
    std::vector<double> d(m.perStepDisplacement.data(), m.perStepDisplacement.data() + m.horizon);
    std::vector<double> q(m.perStepIou.data(), m.perStepIou.data() + m.horizon);
    ps["displacement"] = d;
    ps["iou"] = q;
    json se = json::array();
    for (Eigen::Index t = 0; t < m.horizon; ++t) {
      json e = json::array();
      for (int a = 0; a < m.sizeAxes(); ++a) e.push_back(m.perStepSizeError(a, t));
      se.push_back(e);
    }
    ps["size_error"] = se;
    if (m.hasAttributes())
      ps["accuracy"] = std::vector<double>(m.perStepAccuracy.data(),
                                           m.perStepAccuracy.data() + m.horizon);
    if (m.hasCrossing())
      ps["state_accuracy"] = std::vector<double>(m.perStepStateAccuracy.data(),
                                                 m.perStepStateAccuracy.data() + m.horizon);
    if (mm) {
      ps["min_ade"] = std::vector<double>(mm->perStepMinAde.data(), mm->perStepMinAde.data() + m.horizon);
      ps["min_fde"] = std::vector<double>(mm->perStepMinFde.data(), mm->perStepMinFde.data() + m.horizon);
    }
    j["per_step"] = ps;
  }
  return j;
}

/// The multimodal line of the table: K, the scored k, the threshold, then the figures.
void printMultimodal(std::ostream& out, const EvaluateArgs& a, const EvaluationSet& s, const MultimodalMetrics& mm) {
  const bool is2D = s.dim == 4;
  const int digits = is2D ? 2 : 4;
  std::string threshold;
  appendPythonFloat(threshold, a.modes.missThreshold);
  const Eigen::Index k = a.modes.k.value_or(mm.modes);
  out << "multimodal: " << mm.modes << (mm.modes == 1 ? " mode" : " modes") << ", " << k << " scored"
      << (a.modes.k ? " (the most probable)" : "") << ", miss threshold " << threshold << (is2D ? " px" : " m")
      << ": minADE " << fixed(mm.minAde, digits) << ", minFDE " << fixed(mm.minFde, digits) << ", ADE of min-FDE "
      << fixed(mm.adeOfMinFde, digits) << ", miss rate " << fixed(100 * mm.missRate, 1) << " %, FDE miss rate "
      << fixed(100 * mm.missRateFde, 1) << " %";
  if (mm.brierMinFde) out << ", brier-minFDE " << fixed(*mm.brierMinFde, digits);
  out << "\n";
}

void printTable(std::ostream& out, const EvaluateArgs& a, const EvaluationSet& s, const PredictionSource& src,
                const Metrics* mp, const MultimodalMetrics* mm, bool attrsPredicted, bool crossingPredicted) {
  // Names as the terminal gets them, as on standard error (shown()).
  const std::string name = shown(src.name);
  const std::int64_t count = mp ? mp->count : mm->count;
  out << shown(a.input) << ": " << s.n << " tracks, observe " << s.observe << ", horizon " << s.horizon << "; ";
  if (!a.batchMean)
    out << "pooled mean over " << count << " tracks\n";
  else
    out << "mean of " << count / a.batchMean << " batch means of " << a.batchMean << " tracks ("
        << (mp ? mp->dropped : std::int64_t(s.n) - count) << " tracks of the last partial batch dropped)\n";
  const bool is2D = s.dim == 4;
  // 2D distances in pixels: two decimals; 3D in metres: four.
  const int digits = is2D ? 2 : 4;
  const bool acc = mp && mp->hasAttributes(), cross = mp && mp->hasCrossing();
  if (mp) {
    const Metrics& m = *mp;
    const std::size_t w = std::max<std::size_t>(20, name.size() + 2);
    const std::size_t cw = is2D ? 10 : 9;
    out << pad("model", w, true) << pad(is2D ? "ADE px" : "ADE", cw) << pad(is2D ? "FDE px" : "FDE", cw)
        << pad("AIOU", 9) << pad("FIOU", 9);
    if (acc) out << pad("action", 10);
    if (cross) out << pad("state", 9) << pad("recall", 9) << pad("precis.", 9) << pad("intent.", 9);
    out << "\n" << pad(name, w, true) << pad(fixed(m.ade, digits), cw) << pad(fixed(m.fde, digits), cw)
        << pad(fixed(m.aiou, 4), 9) << pad(fixed(m.fiou, 4), 9);
    if (acc) out << pad(fixed(100 * m.finalAccuracy, 1) + " %", 10);
    if (cross)
      for (double v : {m.stateAccuracy, m.stateRecall, m.statePrecision, m.intentionAccuracy})
        out << pad(fixed(100 * v, 1) + " %", 9);
    out << "\n";
    if (is2D)
      out << "size error |w| |h|: " << fixed(m.sizeError(0), 2) << " " << fixed(m.sizeError(1), 2) << " px\n";
    else
      out << "size error |w| |h| |d|: " << fixed(m.sizeError(0), 4) << " " << fixed(m.sizeError(1), 4) << " "
          << fixed(m.sizeError(2), 4) << " m\n";
    if (!src.form().empty()) out << "model: " << src.form() << "\n";
    if (cross)
      out << "crossing: per-step state accuracy, recall and precision (crossing = positive; 100 % when undefined), "
             "and intention accuracy (the last step's state against 'label')\n";
    if (cross && m.intentionScores) {
      const BinaryMetrics& b = *m.intentionScores;
      const auto opt = [](const std::optional<double>& v) { return v ? fixed(*v, 4) : std::string("undefined"); };
      out << "intention from the last step's P(crossing): AUC " << opt(b.auc) << ", AP " << opt(b.averagePrecision)
          << ", F1 " << fixed(b.f1, 4) << ", balanced accuracy " << fixed(b.balancedAccuracy, 4) << "\n";
    }
    else if (crossingPredicted)
      out << "crossing: no 'crossing_true' and 'label' columns in the input, no crossing figures\n";
    if (acc)
      out << "action: accuracy at the last step against '" << s.targetColumn << "', "
          << fixed(100 * m.accuracy, 1) << " % over all steps\n";
    else if (attrsPredicted)
      out << "action: no '" << s.targetColumn << "' column in the input, no accuracy\n";
    if (m.degenerate > 0)
      out << "degenerate: " << m.degenerate << " (track, step) pairs with a size <= 0 ("
          << m.degeneratePredicted << " predicted, " << m.degenerateTruth
          << " ground-truth boxes), IoU counted as 0\n";
  } else {
    out << name << ": K-mode predictions alone (predicted_modes), no single-mode figures\n";
  }
  if (mm) printMultimodal(out, a, s, *mm);
  if (a.perStep) {
    out << "\n" << pad("step", 6);
    if (mp) {
      out << pad("displacement", 14) << pad("IoU", 9) << pad("|w|", 9) << pad("|h|", 9);
      if (!is2D) out << pad("|d|", 9);
      if (acc) out << pad("action", 10);
      if (cross) out << pad("state", 10);
    }
    if (mm) out << pad("minADE", 10) << pad("minFDE", 10);
    out << "\n";
    for (Eigen::Index t = 0; t < s.horizon; ++t) {
      out << pad(std::to_string(t), 6);
      if (mp) {
        const Metrics& m = *mp;
        out << pad(fixed(m.perStepDisplacement(t), digits), 14) << pad(fixed(m.perStepIou(t), 4), 9);
        for (int ax = 0; ax < m.sizeAxes(); ++ax) out << pad(fixed(m.perStepSizeError(ax, t), digits), 9);
        if (acc) out << pad(fixed(100 * m.perStepAccuracy(t), 1) + " %", 10);
        if (cross) out << pad(fixed(100 * m.perStepStateAccuracy(t), 1) + " %", 10);
      }
      if (mm) out << pad(fixed(mm->perStepMinAde(t), digits), 10) << pad(fixed(mm->perStepMinFde(t), digits), 10);
      out << "\n";
    }
    if (mm)
      out << "(minADE, minFDE: the displacement at each step of the min-ADE and of the min-FDE mode)\n";
  }
}

int evaluate(const EvaluateArgs& args) {
  const Limits limits;
  InputStream input(args, limits);
  const std::unique_ptr<PredictionSource> source = makeSource(args, input, limits, &args.modes);
  MetricsOptions opt;
  if (args.batchMean > 0) opt = MetricsOptions::reference(args.batchMean);
  opt.boxDim = int(input.set().dim);
  opt.crossingThreshold = source->crossingThreshold(args.model.load());
  MetricsAccumulator<double> acc(input.set().horizon, opt);
  Warnings warnings(args.batchMean);
  const bool attrsPredicted = source->predictsAttributes(), crossingPredicted = source->predictsCrossing();
  const bool boxes = source->predictsBoxes();
  Block block;
  while (input.next(block, attrsPredicted || crossingPredicted)) {
    const Prediction<double> pred = source->predict(input, block);
    if (!boxes) continue;  // K-mode predictions alone: scored as they were read
    checkBoxes(input, block, *source, pred, warnings);
    try {
      if (crossingPredicted && block.crossing.size() > 0)
        acc.add(pred.boxes, block.truth, pred.crossing, block.crossing, block.labels, block.first);
      else if (attrsPredicted && block.targets.size() > 0)
        acc.add(pred.boxes, block.truth, pred.attributes, block.targets, block.first);
      else
        acc.add(pred.boxes, block.truth, block.first);
    } catch (const Error& e) {  // its tracks are counted from 0 over the whole input
      throw Error(args.input + " against " + source->name + ": " + e.what());
    }
  }
  source->finish(input);
  warnings.finish(input.set().n);
  warnings.print(std::cerr);
  const auto finalized = [&](const auto& f) {
    try {
      return f();
    } catch (const Error& e) {
      throw Error(args.input + (args.batchMean ? " with --batch-mean " + std::to_string(args.batchMean) : "") +
                  ": " + e.what());
    }
  };
  const std::optional<Metrics> m =
      boxes ? std::optional<Metrics>(finalized([&] { return acc.finalize(); })) : std::nullopt;
  const std::optional<MultimodalMetrics> mm = finalized([&] { return source->multimodal(); });
  const Metrics* mp = m ? &*m : nullptr;
  const MultimodalMetrics* mmp = mm ? &*mm : nullptr;
  if (args.json)
    std::cout << toJson(args, input.set(), *source, mp, mmp).dump(1, ' ', false, nlohmann::json::error_handler_t::replace)
              << "\n";
  else
    printTable(std::cout, args, input.set(), *source, mp, mmp, attrsPredicted, crossingPredicted);
  return 0;
}

}  // namespace

Command addEvaluate(CLI::App& top) {
  const auto a = std::make_shared<EvaluateArgs>();
  CLI::App* app = addCommand(
      top, "evaluate", "the paper's metrics of predictions, a model or a baseline",
      "ADE, FDE, AIOU and FIOU (and the action accuracy of the attribute task) of a prediction source against the "
      "future_bounding_box column of a tracks CSV (docs/metrics.md). 2D boxes (4 numbers: JAAD's x, y, w, h in "
      "pixels) give pixel distances and 2D IoUs, and, for predictions with crossing probabilities and an input "
      "with crossing_true and label columns, the crossing state accuracy, recall, precision and the intention "
      "accuracy. Degenerate boxes (a size <= 0) count as IoU 0 and are reported on standard error. A predictions "
      "file with a predicted_modes column (each row's K modes of absolute boxes, [K][T][D]) and optionally "
      "mode_probabilities ([K]) adds the multimodal metrics: minADE, minFDE, the ADE of the min-FDE mode, the miss "
      "rates and, with probabilities, brier-minFDE; predicted_bounding_box may then be absent.");
  a->declare(*app);
  addCount(*app, "--batch-mean", a->batchMean,
           "the public test.py's aggregation: the mean of per-batch means over batches of B tracks in file order, "
           "the last partial batch dropped (B = 100 reproduces it); default: the pooled mean over all tracks",
           std::numeric_limits<int>::max());
  app->add_flag("--json", a->json, "one JSON object on stdout");
  app->add_flag("--per-step", a->perStep, "also report every metric at every future step");
  addCount(*app, "--k", a->k,
           "K-mode predictions (a predicted_modes column): score the N most probable modes of each row, ranked by "
           "its mode_probabilities (needed); default: all K",
           Limits().maxBatch, "Limits::maxBatch");
  addText(*app, "--miss-threshold", a->missThreshold,
          "K-mode predictions: the distance beyond which a mode misses, metres (3D) or pixels (2D); default 2",
          "X");
  return {app, [a, app] {
            a->check(*app);
            a->modes = modesRequest(*a, *app);
            return evaluate(*a);
          }};
}

}  // namespace bboxpred::cli
