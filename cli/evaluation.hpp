// The engine of bboxpred evaluate: a prediction source's metrics over a range of rows of
// a tracks CSV (all of them on the command line; a shard of them in a distributed
// evaluation, python/bboxpred/distributed.py), accumulated, mergeable, and saved as
// bytes. No CLI11 parsing here: the Python module compiles it too. Defined in
// evaluation.cpp.
#pragma once

#include "sources.hpp"

#include <bboxpred/metrics.hpp>
#include <bboxpred/metrics_state.hpp>
#include <bboxpred/multimodal_metrics.hpp>
#include <bboxpred/uncertainty_metrics.hpp>

#include <cmath>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>

namespace bboxpred::cli {

/// The options of evaluate (and of a distributed evaluation).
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
ModesRequest modesRequest(const EvaluateArgs& a);

/// Non-finite predictions cannot be evaluated; degenerate boxes can (IoU 0) and are
/// reported.
void checkBoxes(const InputStream& in, const Block& b, const PredictionSource& src, const Prediction<double>& p,
                Warnings& warnings);

/// What a range of rows gives: the accumulators of its metrics and what names them.
struct Evaluation {
  EvaluationSet set;  // set.n: the rows read
  std::string name, form, distribution;  // the source's name, weights form, std's law
  bool attrs = false, crossing = false;  // the source predicts attributes / crossing
  std::optional<MetricsAccumulator<double>> metrics;  // absent: K-mode predictions alone
  std::optional<MultimodalAccumulator<double>> multimodal;
  std::optional<UncertaintyAccumulator> uncertainty;  // the source gives std
};

/// The std figures of block b's tracks into e; under --batch-mean B a batch counts once
/// it is complete (its tracks wait in `pending`), as the other figures drop the last
/// partial batch.
void addUncertainty(Evaluation& e, std::optional<UncertaintyAccumulator>& pending, Eigen::Index batchMean,
                    const Prediction<double>& pred, const Block& b, Eigen::Index horizon);

/// The metrics of rows [args.firstRow, args.firstRow + args.rows) of args.input against
/// its source. Under --batch-mean a range must start at a multiple of B and, unless it
/// runs to the end, hold a multiple of B rows, so that no batch spans two ranges.
Evaluation evaluateRows(const EvaluateArgs& args, Warnings& warnings);

/// Adds part b of the same evaluation (another range of rows) to a.
void merge(Evaluation& a, const Evaluation& b);

/// The finalized figures of an Evaluation; each throws what its accumulator throws,
/// placed by `where` (the input, with --batch-mean).
struct EvaluationResult {
  std::optional<Metrics> metrics;
  std::optional<MultimodalMetrics> multimodal;
  std::optional<UncertaintyMetrics> uncertainty;
};

EvaluationResult finalize(const EvaluateArgs& args, const Evaluation& e);

/// An Evaluation as bytes (a shard's result, sent to the process that merges them),
/// and back; bytes from elsewhere give an Evaluation or an Error.
std::string saveEvaluation(const Evaluation& e);

Evaluation loadEvaluation(std::string_view bytes, const std::string& what);

}  // namespace bboxpred::cli
