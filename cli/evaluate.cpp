// bboxpred evaluate: the paper's metrics of a prediction source on a CSV in the public
// repository's layout (docs/metrics.md), streamed a block of rows at a time; the engine
// is evaluation.hpp's, the report evaluation_report.hpp's.
#include "evaluation_report.hpp"

#include <nlohmann/json.hpp>

#include <iostream>
#include <limits>
#include <memory>

namespace bboxpred::cli {
namespace {

int evaluate(const EvaluateArgs& args) {
  Warnings warnings(args.batchMean);
  const Evaluation e = evaluateRows(args, warnings);
  warnings.finish(e.set.n);
  warnings.print(std::cerr);
  const EvaluationResult r = finalize(args, e);
  if (args.json)
    std::cout << toJson(args, e, r).dump(1, ' ', false, nlohmann::json::error_handler_t::replace) << "\n";
  else
    printTable(std::cout, args, e, r);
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
            a->modes = modesRequest(*a);
            return evaluate(*a);
          }};
}

}  // namespace bboxpred::cli
