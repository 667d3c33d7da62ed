// The rows of a tracks CSV, read a block at a time, and the sources of predictions for
// them (a predictions file, a weights file, a baseline): what `evaluate` scores and
// `plot` draws. Defined in sources.cpp.
#pragma once

#include "cli.hpp"

#include <bboxpred/multimodal_metrics.hpp>
#include <bboxpred/prediction.hpp>
#include <bboxpred/tracks_csv.hpp>

#include <algorithm>
#include <cmath>
#include <ostream>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace bboxpred::cli {

using Batch = TrackBatch<double>;

/// Where the tracks and their predictions come from: the options `evaluate` and `plot`
/// share.
struct SourceArgs {
  std::string input, predictions, baseline;
  ModelOptions model;
  std::string attributeTarget = "observed";
  long horizon = 0;  // 0: the input's T_pred
  long window = 1;   // constant-velocity
  /// The rows read: [firstRow, firstRow + rows), rows -1 to the end (a distributed
  /// evaluation's shard; the command line reads them all). Row 0 still fixes the shapes.
  Eigen::Index firstRow = 0, rows = -1;

  /// Declares them on `app`; --attribute-target only `withTargets`.
  void declare(CLI::App& app, bool withTargets = true);
  /// The checks CLI11 cannot state, on the options `app` was given: exactly one
  /// source, and no option of another source; a UsageError otherwise.
  void check(const CLI::App& app) const;
};

/// What the input holds, fixed by its first row; every row must agree.
struct EvaluationSet {
  Eigen::Index dim = 6;      // box dimension: 6 (3D) or 4 (2D), from row 0's bounding_box
  Eigen::Index n = 0;        // tracks (rows) read so far
  Eigen::Index observe = 0;  // T_obs
  Eigen::Index future = 0;   // T_pred in the file
  Eigen::Index horizon = 0;  // steps evaluated, <= future
  bool horizonGiven = false;
  std::string targetColumn;
  bool crossingTargets = false;  // 2D: crossing_true and label columns present
};

/// A block of consecutive input rows, the unit of streaming.
struct Block {
  Eigen::Index first = 0, n = 0;  // 0-based index of the first row, and the row count
  std::vector<CsvRecord> records;
  Batch observed;  // dim x (n * observe)
  Batch truth;     // dim x (n * horizon)
  Batch targets;   // 3 x (n * horizon) attribute targets, or empty (no target column)
  Batch crossing;  // 2D: 1 x (n * horizon) true crossing states (crossing_true), or empty
  Batch labels;    // 2D: 1 x n intention labels (label), or empty
};

constexpr Eigen::Index kBlockRows = 1024;
/// The identity text (ID, scene, frame) a block keeps, at most, beyond its last row's.
constexpr std::size_t kKeptBytes = std::size_t(1) << 20;

/// What evaluate asks of a predictions file's K-mode columns (predicted_modes,
/// mode_probabilities): --k, --miss-threshold, and --batch-mean's B (0: pooled).
struct ModesRequest {
  std::optional<Eigen::Index> k;
  double missThreshold = 2.0;
  bool thresholdGiven = false;
  Eigen::Index batchMean = 0;
};

/// The input CSV, read a block at a time.
class InputStream {
 public:
  InputStream(const SourceArgs& a, const Limits& limits);

  const EvaluationSet& set() const { return set_; }
  /// All data rows of the input, reading past the current block (for a message).
  std::size_t countRows();

  const CsvReader& reader() const { return in_; }
  std::size_t observedColumn() const { return obsCol_; }
  std::size_t futureColumn() const { return futCol_; }

  /// The next block, targets included when `withTargets` and the input has them;
  /// false when the input is exhausted. As predict does, each row is parsed as soon as
  /// it is read and its cells' text freed, but for its identity columns (ID, scene,
  /// frame), which a predictions file is compared with: a block ends at kBlockRows rows
  /// or once those hold kKeptBytes, so that it holds at most one record's text beyond
  /// that (a CSV of 15 MB ID cells no longer keeps a thousand of them).
  bool next(Block& b, bool withTargets);

 private:
  // Past the rows before `first` (row 0 read already), reading records only.
  void skipTo(Eigen::Index first);

  const SourceArgs& args_;
  CsvReader in_;
  Eigen::Index end_ = -1;  // the row after the last one read, -1: the end of the file
  std::size_t obsCol_, futCol_;
  std::ptrdiff_t labelCol_ = -1, crossCol_ = -1;
  std::vector<std::size_t> keep_;  // identity columns, compared with a predictions file
  EvaluationSet set_;
  CsvRecord pending_;
  bool hasPending_ = false;
};

/// A prediction source: a block of input rows in, absolute future boxes
/// (dim x (n * horizon)) and optional attribute probabilities (3 x (n * horizon)) or
/// crossing probabilities (2 x (n * horizon), 2D) out.
class PredictionSource {
 public:
  /// The parts of a prediction, each a column of a predictions file.
  enum class Part { box, attribute, crossing, std };
  explicit PredictionSource(std::string name) : name(std::move(name)) {}
  virtual ~PredictionSource() = default;
  virtual Prediction<double> predict(InputStream& in, const Block& b) = 0;
  /// Where part `part` of the prediction of row k of block b comes from, for messages.
  virtual std::string where(const InputStream& in, const Block& b, Eigen::Index k, Part = Part::box) const;
  /// Passes over block b without predicting it (a predictions file reads its rows).
  virtual void skip(InputStream&, const Block&) {}
  /// Called once the input is exhausted.
  virtual void finish(const InputStream&) {}
  virtual bool predictsAttributes() const { return false; }
  virtual bool predictsCrossing() const { return false; }
  /// False for a predictions file of K-mode predictions alone (predicted_modes, no
  /// predicted_bounding_box): predict() then returns no boxes.
  virtual bool predictsBoxes() const { return true; }
  /// The accumulator of the K-mode predictions read (a predictions file's
  /// predicted_modes, when evaluate asked for them; its complete batches under
  /// --batch-mean), once the input is exhausted; empty for the other sources.
  virtual std::optional<MultimodalAccumulator<double>> multimodalPart() const { return std::nullopt; }
  /// The law a model's calibrated std belongs to (its file's 'uncertainty'); empty for
  /// the other sources, and a model without it.
  virtual std::string distribution() const { return {}; }
  /// A model's weights form and kernel (describeWeights()); empty for the other sources.
  virtual std::string form() const { return {}; }
  /// The P(crossing) above which a step and the intention are "crossing": a model's
  /// (its file's or --crossing-threshold), else --crossing-threshold, else 0.5.
  virtual double crossingThreshold(const LoadOptions& o) const { return o.crossingThreshold.value_or(0.5); }
  const std::string name;
};

/// Column c of probabilities p (attribute or crossing), which must be finite and in
/// [0, 1]: an Error at where() (called only then) otherwise, naming the entry.
template <typename Where>
void checkProbabilities(const Batch& p, Eigen::Index c, const Where& where, const char* what) {
  for (Eigen::Index i = 0; i < p.rows(); ++i) {
    const double v = p(i, c);
    if (!std::isfinite(v)) throw Error(where() + ": non-finite predicted " + what + " probability");
    if (v < 0 || v > 1) {
      std::string text;  // as short as it reads back: the file's own digits, usually
      appendPythonFloat(text, v);
      throw Error(where() + ": predicted " + what + " probability " + text + " (entry " + std::to_string(i) +
                  ") outside [0, 1]");
    }
  }
}

/// Degenerate-box warnings: the first few in full, the rest counted. With batch B
/// (evaluate's --batch-mean; 0 for every row) only rows of complete batches count, as in
/// the summary: a row's warnings wait until its batch is known to be complete (a later
/// row, or finish() with the row count).
class Warnings {
 public:
  static constexpr std::size_t kShown = 10;
  explicit Warnings(Eigen::Index batch) : batch_(batch) {}
  void add(Eigen::Index row, std::string w);
  /// After the last of `rows` rows: the pending ones of a dropped partial batch go.
  void finish(Eigen::Index rows);
  /// The shown warnings, one line each, then the count of the others.
  void print(std::ostream& out) const;

 private:
  void commit(std::string w);
  void flush();
  Eigen::Index batch_;
  std::vector<std::pair<Eigen::Index, std::string>> pending_;
  std::vector<std::string> shown_;
  std::size_t count_ = 0;
};

/// The source `a` names; `modes` (evaluate's) reads a predictions file's K-mode columns.
std::unique_ptr<PredictionSource> makeSource(const SourceArgs& a, const InputStream& in, const Limits& limits,
                                             const ModesRequest* modes = nullptr);

}  // namespace bboxpred::cli
