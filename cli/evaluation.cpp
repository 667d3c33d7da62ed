// The engine of bboxpred evaluate (evaluation.hpp): a source's metrics over a range of
// rows, merged, finalized, and saved as bytes.
#include "evaluation.hpp"

#include <cmath>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>

namespace bboxpred::cli {

ModesRequest modesRequest(const EvaluateArgs& a) {
  if ((a.k > 0 || !a.missThreshold.empty()) && a.predictions.empty())
    throw UsageError(std::string(a.k > 0 ? "--k" : "--miss-threshold") +
                     " applies only to --predictions (a file with a predicted_modes column)");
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
  if (p.std.size() > 0 && (p.std.rows() != s.dim || p.std.cols() != b.n * s.horizon))
    throw Error(src.name + ": the prediction source returned " + std::to_string(p.std.rows()) + " x " +
                std::to_string(p.std.cols()) + " standard deviations, expected " + std::to_string(s.dim) + " x " +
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
      if (p.std.size() > 0)
        for (Eigen::Index d = 0; d < s.dim; ++d)
          if (!(std::isfinite(p.std(d, c)) && p.std(d, c) > 0))
            throw Error(src.where(in, b, k, PredictionSource::Part::std) + box + ": predicted std of coordinate " +
                        std::to_string(d) + " is not a finite number > 0");
      if (isDegenerateBox(b.truth.col(c)))
        warnings.add(b.first + k, in.reader().where(b.records[std::size_t(k)], in.futureColumn()) + box +
                                      ": degenerate ground-truth box (a size <= 0), IoU counted as 0");
      if (isDegenerateBox(p.boxes.col(c)))
        warnings.add(b.first + k, src.where(in, b, k) + box + ": degenerate predicted box (a size <= 0), IoU counted as 0");
    }
}

void addUncertainty(Evaluation& e, std::optional<UncertaintyAccumulator>& pending, Eigen::Index batchMean,
                    const Prediction<double>& pred, const Block& b, Eigen::Index horizon) {
  if (!e.uncertainty) e.uncertainty.emplace(horizon);
  if (batchMean <= 0) return e.uncertainty->add(pred.boxes, pred.std, b.truth, b.first);
  for (Eigen::Index k = 0; k < b.n; ++k) {
    if (!pending) pending.emplace(horizon);
    const auto cols = [&](const Batch& m) { return m.middleCols(k * horizon, horizon); };
    pending->add(cols(pred.boxes), cols(pred.std), cols(b.truth), b.first + k);
    if ((b.first + k + 1) % batchMean == 0) {
      e.uncertainty->merge(*pending);
      pending.reset();
    }
  }
}

Evaluation evaluateRows(const EvaluateArgs& args, Warnings& warnings) {
  if (args.batchMean > 0 && (args.firstRow % args.batchMean || (args.rows >= 0 && args.rows % args.batchMean)))
    throw Error(args.input + ": rows " + std::to_string(args.firstRow) + " + " + std::to_string(args.rows) +
                " cut a batch of --batch-mean " + std::to_string(args.batchMean) + " in two");
  const Limits limits;
  InputStream input(args, limits);
  const std::unique_ptr<PredictionSource> source = makeSource(args, input, limits, &args.modes);
  MetricsOptions opt;
  if (args.batchMean > 0) opt = MetricsOptions::reference(args.batchMean);
  opt.boxDim = int(input.set().dim);
  opt.crossingThreshold = source->crossingThreshold(args.model.load());
  Evaluation e;
  e.name = source->name, e.form = source->form(), e.distribution = source->distribution();
  e.attrs = source->predictsAttributes(), e.crossing = source->predictsCrossing();
  if (source->predictsBoxes()) e.metrics.emplace(input.set().horizon, opt);
  std::optional<UncertaintyAccumulator> pending;  // --batch-mean: the open batch's
  Block block;
  while (input.next(block, e.attrs || e.crossing)) {
    const Prediction<double> pred = source->predict(input, block);
    if (!e.metrics) continue;  // K-mode predictions alone: scored as they were read
    checkBoxes(input, block, *source, pred, warnings);
    try {
      if (e.crossing && block.crossing.size() > 0)
        e.metrics->add(pred.boxes, block.truth, pred.crossing, block.crossing, block.labels, block.first);
      else if (e.attrs && block.targets.size() > 0)
        e.metrics->add(pred.boxes, block.truth, pred.attributes, block.targets, block.first);
      else
        e.metrics->add(pred.boxes, block.truth, block.first);
      if (pred.std.size() > 0) addUncertainty(e, pending, args.batchMean, pred, block, input.set().horizon);
    } catch (const Error& x) {  // its tracks are counted from 0 over the whole input
      throw Error(args.input + " against " + source->name + ": " + x.what());
    }
  }
  source->finish(input);
  e.multimodal = source->multimodalPart();
  e.set = input.set();
  e.set.n -= args.firstRow;
  return e;
}

void merge(Evaluation& a, const Evaluation& b) {
  if (a.name != b.name || a.set.dim != b.set.dim || a.set.horizon != b.set.horizon || a.set.observe != b.set.observe ||
      a.metrics.has_value() != b.metrics.has_value())
    throw Error("evaluation parts of different evaluations (" + a.name + ", " + b.name + ")");
  if (a.metrics) a.metrics->merge(*b.metrics);
  const auto both = [](auto& x, const auto& y) {
    if (!y) return;
    if (x) x->merge(*y);
    else x = y;
  };
  both(a.multimodal, b.multimodal);
  both(a.uncertainty, b.uncertainty);
  a.set.n += b.set.n;
}

EvaluationResult finalize(const EvaluateArgs& args, const Evaluation& e) {
  const auto placed = [&](const auto& f) {
    try {
      return f();
    } catch (const Error& x) {
      throw Error(args.input + (args.batchMean ? " with --batch-mean " + std::to_string(args.batchMean) : "") +
                  ": " + x.what());
    }
  };
  EvaluationResult r;
  if (e.metrics) r.metrics = placed([&] { return e.metrics->finalize(); });
  if (e.multimodal)
    r.multimodal = placed([&] {
      if (args.batchMean && e.multimodal->count() == 0)  // MetricsAccumulator's words
        throw Error("batch-mean aggregation: " + std::to_string(e.set.n) + " tracks make no complete batch of " +
                    std::to_string(args.batchMean) + " (the last partial batch is dropped, as with drop_last=True)");
      return e.multimodal->finalize();
    });
  if (e.uncertainty) r.uncertainty = placed([&] { return e.uncertainty->finalize(); });
  return r;
}

std::string saveEvaluation(const Evaluation& e) {
  detail::StateWriter w;
  w.out = "bboxpred.evaluation.1\n";
  const auto text = [&](const std::string& s) {
    w.put(std::uint64_t(s.size()));
    w.out += s;
  };
  for (const std::string* s : {&e.name, &e.form, &e.distribution, &e.set.targetColumn}) text(*s);
  for (const Eigen::Index v : {e.set.dim, e.set.n, e.set.observe, e.set.future, e.set.horizon}) w.put(std::int64_t(v));
  for (const bool v : {e.set.horizonGiven, e.set.crossingTargets, e.attrs, e.crossing}) w.put(std::uint8_t(v));
  text(e.metrics ? saveAccumulator(*e.metrics) : "");
  text(e.multimodal ? saveAccumulator(*e.multimodal) : "");
  text(e.uncertainty ? saveAccumulator(*e.uncertainty) : "");
  return std::move(w.out);
}

Evaluation loadEvaluation(std::string_view bytes, const std::string& what) {
  const std::string_view magic = "bboxpred.evaluation.1\n";
  detail::StateReader r(bytes.substr(std::min(bytes.size(), magic.size())), what);
  if (bytes.substr(0, magic.size()) != magic) r.fail("not a bboxpred evaluation part");
  const auto text = [&](const char* field) {
    const std::size_t n = r.count(field, 1);
    std::string s(n, '\0');
    for (char& c : s) c = char(r.get<std::uint8_t>(field));
    return s;
  };
  Evaluation e;
  for (std::string* s : {&e.name, &e.form, &e.distribution, &e.set.targetColumn}) *s = text("names");
  for (Eigen::Index* v : {&e.set.dim, &e.set.n, &e.set.observe, &e.set.future, &e.set.horizon})
    *v = Eigen::Index(r.nonNegative("sizes"));
  for (bool* v : {&e.set.horizonGiven, &e.set.crossingTargets, &e.attrs, &e.crossing}) *v = r.get<std::uint8_t>("flags") != 0;
  if (e.set.dim != 4 && e.set.dim != 6) r.fail("box dimension " + std::to_string(e.set.dim));
  if (const std::string m = text("metrics"); !m.empty()) e.metrics = loadAccumulator<double>(m, what);
  if (const std::string m = text("multimodal"); !m.empty()) e.multimodal = loadMultimodalAccumulator<double>(m, what);
  if (const std::string m = text("uncertainty"); !m.empty()) e.uncertainty = loadUncertaintyAccumulator(m, what);
  r.end();
  if ((e.metrics && e.metrics->horizon() != e.set.horizon) || (e.uncertainty && e.uncertainty->horizon() != e.set.horizon))
    r.fail("accumulators of another horizon than the part's");
  return e;
}

}  // namespace bboxpred::cli
