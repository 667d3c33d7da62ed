// bboxpred predict: future boxes for every row of a tracks CSV, streamed: the input is
// read a block of rows at a time and the output written as it goes, so memory depends
// on --batch and --threads, not on the input's size.
#include "cli.hpp"

#include <bboxpred/tracks_csv.hpp>

#include <iostream>
#include <memory>

namespace bboxpred::cli {
namespace {

// Rows a thread handles per block: large enough that a block is mostly full batches,
// small enough that the block's text stays a few megabytes.
constexpr std::size_t kRowsPerThread = 1024;

template <typename Scalar>
struct ThreadState {
  typename PVLSTM<Scalar>::Workspace ws;
  Prediction<Scalar> out;
  TrackBatch<Scalar> obs;
  std::string text, cell;
};

// Predicts tracks[begin, end) (rows firstRow + begin ...) and appends their output rows
// to s.text. A batch is a run of consecutive tracks of the same length.
template <typename Scalar>
void predictRange(const PVLSTM<Scalar>& model, const std::vector<TrackBatch<Scalar>>& tracks, std::size_t begin,
                  std::size_t end, Eigen::Index batch, std::size_t firstRow, const std::string& input,
                  ThreadState<Scalar>& s) {
  const Eigen::Index horizon = model.config().horizon;
  s.text.clear();
  for (std::size_t r = begin; r < end;) {
    const Eigen::Index T = tracks[r].cols();
    std::size_t e = r;
    while (e < end && e - r < std::size_t(batch) && tracks[e].cols() == T) ++e;
    const Eigen::Index n = Eigen::Index(e - r);
    s.obs.resize(model.config().boxDim(), n * T);
    for (Eigen::Index j = 0; j < n; ++j) s.obs.middleCols(j * T, T) = tracks[r + std::size_t(j)];
    model.predict(s.obs, T, horizon, s.ws, s.out);
    // Finite inputs near the scalar's range (or hostile weights) can overflow inside the
    // network: an error naming the row, never "nan" in the output.
    if (!s.out.boxes.allFinite() || !s.out.attributes.allFinite() || !s.out.crossing.allFinite())
      for (Eigen::Index j = 0; j < n; ++j)
        if (!s.out.boxes.middleCols(j * horizon, horizon).allFinite() ||
            (s.out.attributes.size() && !s.out.attributes.middleCols(j * horizon, horizon).allFinite()) ||
            (s.out.crossing.size() && !s.out.crossing.middleCols(j * horizon, horizon).allFinite()))
          throw Error(input + ": row " + std::to_string(firstRow + r + std::size_t(j)) +
                      ": the prediction overflows (non-finite); the input's values are too large for the model");
    for (Eigen::Index j = 0; j < n; ++j) {
      s.text += std::to_string(firstRow + r + std::size_t(j));
      s.text += ',';
      s.cell.clear();
      appendNestedList(s.cell, s.out.boxes.middleCols(j * horizon, horizon));
      appendCsvField(s.text, s.cell);
      if (s.out.attributes.size()) {
        s.text += ',';
        s.cell.clear();
        appendNestedList(s.cell, s.out.attributes.middleCols(j * horizon, horizon));
        appendCsvField(s.text, s.cell);
      }
      if (s.out.crossing.size()) {
        s.text += ',';
        s.cell.clear();
        appendNestedList(s.cell, s.out.crossing.middleCols(j * horizon, horizon));
        appendCsvField(s.text, s.cell);
        s.text += ',';
        s.text += char('0' + s.out.intention(j, horizon, model.config().crossingThreshold));
      }
      if (s.out.std.size()) {
        s.text += ',';
        s.cell.clear();
        appendNestedList(s.cell, s.out.std.middleCols(j * horizon, horizon));
        appendCsvField(s.text, s.cell);
      }
      s.text += '\n';
    }
    r = e;
  }
}

struct PredictArgs {
  ModelOptions model;
  std::string input, output;
  long batch = 64, threads = 1;
};

template <typename Scalar>
int predictAs(const PredictArgs& a) {
  const Limits limits;
  const std::string& input = a.input;
  const std::string& output = a.output;
  const std::string& weights = a.model.weights;
  const Eigen::Index batch = a.batch;
  const std::size_t threads = std::size_t(a.threads);
  const LoadOptions options = a.model.load();
  const auto model = loadModel<Scalar>(a.model, options);
  checkWorkspaces(model, batch, long(threads), limits);
  CsvReader in(input, limits);
  const std::size_t col = in.requireColumn(tracks_csv::kObserved);
  AtomicFile out(output, {input, weights});
  const TemporaryGuard guard(out);
  const ModelConfig& config = model.config();
  // The file's calibrated uncertainty, when it covers the horizon: predicted_std.
  const bool withStd = model.uncertainty() && config.horizon <= model.uncertainty()->steps();
  if (model.uncertainty() && !withStd)
    note("bboxpred predict: no predicted_std: the uncertainty of " + weights + " is fitted for " +
         std::to_string(model.uncertainty()->steps()) + " steps, the horizon is " + std::to_string(config.horizon));
  out.write(std::string(tracks_csv::kRow) + "," +
            tracks_csv::predictionColumns(config.attribute(), config.crossing(), withStd) + "\n");

  std::vector<ThreadState<Scalar>> state(threads);
  for (auto& s : state) s.ws = model.makeWorkspace(batch);
  const std::size_t blockRows = threads * std::max<std::size_t>(kRowsPerThread, std::size_t(batch));
  std::vector<TrackBatch<Scalar>> tracks;
  ListShape shape;
  shape.dim = int(config.boxDim());
  shape.minSteps = 2;
  shape.maxSteps = limits.maxSteps;
  shape.why = "(the model needs at least 2 observed boxes)";
  CsvRecord record;
  std::size_t total = 0;
  ObserveCheck observe(config.observe, a.model.strict);
  for (bool more = true; more;) {
    tracks.clear();
    while (tracks.size() < blockRows && (more = in.next(record))) {
      // A first box of the other task's width is named as such, not as a parse error.
      const int width = tracks_csv::boxWidth(record.fields[col]);
      if (width && width != shape.dim)
        throw Error(in.where(record, col) + ": boxes of " + std::to_string(width) + " numbers (" +
                    (width == tracks_csv::kBoxWidth2D ? "2D" : "3D") + "), but the model's task " +
                    taskName(config.task) + " takes " + std::to_string(shape.dim));
      tracks.push_back(parseListCell<Scalar>(record.fields[col], shape, in.where(record, col)));
      observe(tracks.back().cols(), in.where(record, col));
    }
    if (tracks.empty()) break;
    const std::size_t per = (tracks.size() + threads - 1) / threads;
    runThreads(threads, [&](std::size_t t) {
      predictRange(model, tracks, std::min(tracks.size(), t * per), std::min(tracks.size(), (t + 1) * per), batch,
                   total, input, state[t]);
    });
    for (const auto& s : state) out.write(s.text);
    total += tracks.size();
  }
  if (total == 0) throw Error(input + ": no data rows, only a header");
  out.commit();
  note("bboxpred predict: " + std::to_string(total) + " tracks, horizon " + std::to_string(model.config().horizon) +
       ", task " + taskName(model.config().task) + ", input frame " + inputFrameName(model.config().inputFrame) +
       ", " + describeWeights(model) + (withStd ? ", with predicted_std (" + model.uncertainty()->distribution + ")" : "") +
       " -> " + output);
  return 0;
}

}  // namespace

Command addPredict(CLI::App& top) {
  const auto a = std::make_shared<PredictArgs>();
  CLI::App* app = addCommand(
      top, "predict", "future boxes for every row of a tracks CSV",
      "Reads the bounding_box column of a tracks CSV and writes row, predicted_bounding_box (and, for the attribute "
      "task, predicted_attribute; for the 2D task, predicted_crossing, the (not crossing, crossing) probabilities "
      "per step, and predicted_intention, 0 or 1) as Python list literals, one output row per input row; row "
      "counts data rows from 0. A weights file with calibrated uncertainty adds predicted_std, the standard "
      "deviation of each coordinate of predicted_bounding_box (docs/weights-format.md). Streams: memory depends on --batch and --threads, not on the input's size.");
  a->model.declare(*app, true);
  addText(*app, "--input", a->input, "tracks CSV")->required();
  addText(*app, "--output", a->output, "output CSV (written whole or not at all; never an input)")->required();
  const Limits limits;
  addCount(*app, "--batch", a->batch, "pedestrians per model call", long(limits.maxBatch), "Limits::maxBatch")
      ->capture_default_str();
  addCount(*app, "--threads", a->threads, "threads, each with its own workspace", long(limits.maxThreads),
           "Limits::maxThreads")
      ->capture_default_str();
  return {app, [a] { return a->model.useDouble ? predictAs<double>(*a) : predictAs<float>(*a); }};
}

}  // namespace bboxpred::cli
