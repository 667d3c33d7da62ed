// bboxpred._core's part of the distributed evaluation (python/bboxpred/distributed.py):
// bboxpred evaluate's own engine (cli/evaluation.hpp) over a range of rows, its parts as
// bytes, and their report, the JSON or table of the command line.
#include "conversions.hpp"
#include "evaluation_report.hpp"

#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <sstream>
#include <string>
#include <vector>

namespace py = pybind11;
using bboxpred::Error;
using bboxpred::python::pathBytes;

namespace {

// A keyword's value as the command line's text, for options kept as text.
std::string text(const py::handle& v) {
  if (py::isinstance<py::bool_>(v)) throw py::type_error("a number or a string, not a bool");
  if (py::isinstance<py::float_>(v)) return py::repr(v).cast<std::string>();  // shortest round trip
  return py::str(v).cast<std::string>();
}

/// The options of bboxpred evaluate from keywords named as its flags (without --, and
/// with _ for -). An option of another source than the one given is refused, as on the
/// command line.
bboxpred::cli::EvaluateArgs evaluateArgs(const py::object& input, const py::kwargs& kw) {
  bboxpred::cli::EvaluateArgs a;
  a.input = pathBytes(input, "evaluate: input");
  std::vector<std::string> given;
  for (const auto& [key, value] : kw) {
    const std::string k = key.cast<std::string>();
    if (value.is_none()) continue;
    given.push_back(k);
    auto& m = a.model;
    try {
      if (k == "weights") m.weights = pathBytes(py::reinterpret_borrow<py::object>(value), "evaluate: weights");
      else if (k == "baseline") a.baseline = value.cast<std::string>();
      else if (k == "predictions") a.predictions = pathBytes(py::reinterpret_borrow<py::object>(value), "evaluate: predictions");
      else if (k == "horizon") a.horizon = value.cast<long>();
      else if (k == "window") a.window = value.cast<long>();
      else if (k == "attribute_target") a.attributeTarget = value.cast<std::string>();
      else if (k == "batch_mean") a.batchMean = value.cast<long>();
      else if (k == "k") a.k = value.cast<long>();
      else if (k == "miss_threshold") a.missThreshold = text(value);
      else if (k == "crossing_threshold") m.crossingThreshold = text(value);
      else if (k == "task") m.task = value.cast<std::string>();
      else if (k == "kernel") m.kernel = value.cast<std::string>();
      else if (k == "input_frame") m.inputFrame = value.cast<std::string>();
      else if (k == "hardtanh_limit") m.hardtanhLimit = text(value);
      else if (k == "image_size") m.imageSize = value.cast<std::string>();
      else if (k == "double") m.useDouble = value.cast<bool>();
      else if (k == "bf16") m.bf16 = value.cast<bool>();
      else if (k == "int8") m.int8 = value.cast<bool>();
      else if (k == "strict") m.strict = value.cast<bool>();
      else if (k == "no_self_test") m.noSelfTest = value.cast<bool>();
      else throw py::type_error("evaluate: unknown option '" + k + "'");
    } catch (const py::cast_error&) {
      throw py::type_error("evaluate: option '" + k + "' has the wrong type");
    }
  }
  const auto has = [&](const char* k) { return std::find(given.begin(), given.end(), k) != given.end(); };
  if (int(!a.predictions.empty()) + int(!a.baseline.empty()) + int(!a.model.weights.empty()) != 1)
    throw Error("evaluate: give exactly one of weights, baseline and predictions");
  if (!a.baseline.empty() && a.baseline != "zero-velocity" && a.baseline != "constant-velocity")
    throw Error("evaluate: baseline '" + a.baseline + "': zero-velocity or constant-velocity");
  if (a.baseline != "constant-velocity" && has("window")) throw Error("evaluate: window applies only to constant-velocity");
  if (a.model.weights.empty())
    for (const char* k : {"task", "double", "bf16", "int8", "kernel", "input_frame", "hardtanh_limit", "image_size",
                          "strict", "no_self_test"})
      if (has(k)) throw Error(std::string("evaluate: ") + k + " applies only to weights");
  const bboxpred::Limits limits;
  for (const auto& [v, name] : {std::pair{a.horizon, "horizon"}, {a.window, "window"}, {a.batchMean, "batch_mean"}, {a.k, "k"}})
    if (has(name) && (v < 1 || v > (std::string(name) == "batch_mean" ? long(std::numeric_limits<int>::max())
                                    : std::string(name) == "k"       ? long(limits.maxBatch)
                                                                     : long(limits.maxSteps))))
      throw Error(std::string("evaluate: ") + name + " = " + std::to_string(v) + " is out of range");
  a.model.load();  // the task, kernel and form checks
  a.modes = bboxpred::cli::modesRequest(a);
  return a;
}

/// Rows [first_row, first_row + rows) of `input` (rows < 0: to the end): the part's bytes.
py::bytes evaluateRows(const py::object& input, py::ssize_t firstRow, py::ssize_t rows, const py::kwargs& kw) {
  bboxpred::cli::EvaluateArgs a = evaluateArgs(input, kw);
  if (firstRow < 0) throw Error("evaluate: first_row must be >= 0");
  a.firstRow = firstRow;
  a.rows = rows < 0 ? -1 : rows;
  std::string bytes;
  {
    py::gil_scoped_release release;
    bboxpred::cli::Warnings warnings(a.batchMean);  // degenerate boxes: the command line's stderr
    const bboxpred::cli::Evaluation e = bboxpred::cli::evaluateRows(a, warnings);
    bytes = bboxpred::cli::saveEvaluation(e);
  }
  return py::bytes(bytes);
}

/// The parts merged (in the order given) and finalized: evaluate's JSON, or its table.
std::string evaluationReport(const py::object& input, const std::vector<py::bytes>& parts, bool perStep, bool json,
                             const py::kwargs& kw) {
  bboxpred::cli::EvaluateArgs a = evaluateArgs(input, kw);
  a.perStep = perStep;
  if (parts.empty()) throw Error("evaluate: no parts to report");
  std::vector<std::string> raw;
  for (const auto& p : parts) raw.push_back(p.cast<std::string>());
  py::gil_scoped_release release;
  bboxpred::cli::Evaluation e = bboxpred::cli::loadEvaluation(raw[0], "evaluation part 0");
  for (std::size_t i = 1; i < raw.size(); ++i)
    bboxpred::cli::merge(e, bboxpred::cli::loadEvaluation(raw[i], "evaluation part " + std::to_string(i)));
  // Named as the caller names its source (the parts name it as their tasks opened it).
  e.name = !a.predictions.empty() ? a.predictions : !a.baseline.empty() ? a.baseline : a.model.weights;
  const bboxpred::cli::EvaluationResult r = bboxpred::cli::finalize(a, e);
  if (json) return bboxpred::cli::toJson(a, e, r).dump(1, ' ', false, nlohmann::json::error_handler_t::replace);
  std::ostringstream out;
  bboxpred::cli::printTable(out, a, e, r);
  return out.str();
}

/// The data rows of a CSV, read as the command line reads it.
py::ssize_t countRows(const py::object& path) {
  const std::string p = pathBytes(path, "_count_rows: path");
  py::gil_scoped_release release;
  bboxpred::CsvReader in(p, bboxpred::Limits());
  bboxpred::CsvRecord r;
  while (in.next(r)) {
  }
  return py::ssize_t(in.rows());
}

}  // namespace

void initEvaluation(py::module_& m) {
  m.def("_evaluate_rows", &evaluateRows, py::arg("input"), py::arg("first_row"), py::arg("rows"),
        "bboxpred evaluate's engine on rows [first_row, first_row + rows) (rows < 0: to the end) of input; "
        "keywords: evaluate's options. Returns the part's bytes (bboxpred.distributed).");
  m.def("_evaluation_report", &evaluationReport, py::arg("input"), py::arg("parts"), py::arg("per_step") = false,
        py::arg("json") = true, "The parts of _evaluate_rows merged: evaluate's JSON text, or its table.");
  m.def("_count_rows", &countRows, py::arg("path"), "The data rows of a CSV, as bboxpred reads it.");
}
