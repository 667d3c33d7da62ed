// Shared pieces of the bboxpred command line: option declarations, model options,
// threads, outputs. The parser is CLI11: every subcommand declares its options once,
// and its usage text is generated from those declarations. Defined in cli.cpp, but for
// the templates.
#pragma once

#include <bboxpred/atomic_file.hpp>
#include <bboxpred/csv.hpp>
#include <bboxpred/error.hpp>
#include <bboxpred/limits.hpp>
#include <bboxpred/pvlstm.hpp>
#include <bboxpred/python_literal.hpp>

#include <CLI/CLI.hpp>

#include <algorithm>
#include <cstdio>
#include <exception>
#include <functional>
#include <iostream>
#include <string>
#include <system_error>
#include <thread>
#include <vector>

namespace bboxpred::cli {

/// A command line that parses but does not make sense: exit status 2, like CLI11's own
/// parse errors (bad input is a bboxpred::Error: 1).
struct UsageError : Error {
  using Error::Error;
};

/// A declared subcommand: its CLI11 node, and what runs when it was given.
struct Command {
  CLI::App* app = nullptr;
  std::function<int()> run;
};

Command addPredict(CLI::App& top);
Command addEvaluate(CLI::App& top);
Command addBench(CLI::App& top);
Command addPlot(CLI::App& top);
Command addReplay(CLI::App& top);

/// A line as the terminal gets it: control characters (C0, DEL, and C1 as UTF-8), and
/// bytes that are not UTF-8, shown as '?', so that an escape sequence in a file name or
/// a cell stays inert and a message stays one line. Every line bboxpred writes to
/// standard error goes through it (note(), the error lines of main.cpp).
std::string shown(const std::string& m);

/// Writes one line to standard error, shown().
void note(const std::string& line);

/// A cell's text as a message echoes it: control bytes (NUL included, which would end
/// the message) shown as '?', and at most 40 bytes (whole UTF-8 characters), then
/// "..." and the cell's length.
std::string cellText(const std::string& cell);

/// `text` wrapped at 88 columns (CLI11 prints footers as they are).
std::string wrap(const std::string& text);

/// Declares subcommand `name`: `summary` in the list of commands, `details` below its
/// options.
CLI::App* addCommand(CLI::App& top, const std::string& name, const std::string& summary,
                     const std::string& details);

/// `v` with `digits` decimals (printf's %.*f), whole however large it is.
std::string fixed(double v, int digits);

/// An integer in [least, limit] written in decimal digits alone (no sign, no spaces),
/// `limitName` naming the limit in the message.
CLI::Validator countIn(long long least, long long limit, const std::string& limitName);

/// A non-empty string (a file name, a name).
const CLI::Validator& nonEmpty();

/// Declares an integer option in [least, limit] bound to `value`.
template <typename Int>
CLI::Option* addCount(CLI::App& app, const std::string& name, Int& value, const std::string& help, long long limit,
                      const std::string& limitName = {}, long long least = 1) {
  return app.add_option(name, value, help + " (" + std::to_string(least) + " .. " + std::to_string(limit) + ")")
      ->check(countIn(least, limit, limitName))
      ->type_name("N");
}

/// Declares a file or name option bound to `value`.
CLI::Option* addText(CLI::App& app, const std::string& name, std::string& value, const std::string& help,
                     const std::string& type = "FILE");

/// The options that choose and load a model: --weights, --task, --horizon, --double,
/// --bf16, --int8, --kernel, --input-frame, --hardtanh-limit, --image-size, --strict,
/// --no-self-test.
struct ModelOptions {
  std::string weights, task, kernel, inputFrame, hardtanhLimit, imageSize, crossingThreshold;
  long horizon = 0;  // 0: the file's
  bool useDouble = false, bf16 = false, int8 = false, strict = false, noSelfTest = false;

  /// `withHorizon` false for commands whose horizon comes from elsewhere (evaluate).
  void declare(CLI::App& app, bool weightsRequired, bool withHorizon = true);
  /// The LoadOptions they give; a UsageError for a bad task or kernel name, for --bf16
  /// or --int8 with --double, and for --bf16 with --int8.
  LoadOptions load() const;
};

/// The --kernel option's value: automatic when empty.
Kernel kernelOption(const std::string& v);

/// PVLSTM<Scalar>::load(m.weights, o), where --hardtanh-limit or --image-size given for
/// a 3D file is a UsageError (the command line contradicts itself, exit 2), not a bad
/// file. A file's box width is its encoders' input width (docs/weights-format.md); a
/// file without that tensor is left to the loader's message. --no-self-test warns; a
/// file without a self-test loaded with --bf16 or --int8 warns, or is refused under
/// --strict (its reduced form is checked by nothing).
template <typename Scalar>
PVLSTM<Scalar> loadModel(const ModelOptions& m, const LoadOptions& o) {
  const std::string& path = m.weights;
  PVLSTM<Scalar> model = [&] {
    const SafetensorsFile file(path, o.limits);
    const char* const ih = "speed_encoder.weight_ih_l0";
    if ((o.hardtanhLimit || o.imageSize || o.crossingThreshold) && file.contains(ih) && file.entry(ih).shape.size() == 2 &&
        file.entry(ih).shape[1] == 6)
      throw UsageError(std::string(o.hardtanhLimit ? "--hardtanh-limit" : o.imageSize ? "--image-size" : "--crossing-threshold") +
                       ": applies to the 2D task, and " + path + " is a 3D model");
    return PVLSTM<Scalar>(file, o);
  }();
  const char* reduced = o.weights == WeightsForm::Bf16 ? "BF16" : o.weights == WeightsForm::Int8 ? "int8" : nullptr;
  if (!o.verifySelfTest)
    note("warning: " + path + ": --no-self-test: " +
         (model.selfTest() ? "its self-test was not run" : "it has no self-test") + ", so this build's " +
         (reduced ? std::string(reduced) + " " : std::string()) + "predictions of it are unchecked");
  else if (reduced && !model.selfTest()) {
    const std::string what = path + ": no self-test, so nothing checks its " + reduced + " weights";
    if (m.strict) throw Error(what + "; refused under --strict (--no-self-test accepts it)");
    note("warning: " + what + " (--strict refuses)");
  }
  return model;
}

/// Tracks observed over another length than the model's training ('observe' metadata)
/// run, but predict worse: the first such length is reported on standard error, or
/// refused under --strict. `where` names the row.
class ObserveCheck {
 public:
  ObserveCheck(Eigen::Index trained, bool strict) : trained_(trained), strict_(strict) {}
  void operator()(Eigen::Index observe, const std::string& where);

 private:
  Eigen::Index trained_;
  bool strict_, warned_ = false;
};

/// "float weights, kernel K", or BF16 / int8 (VNNI products or widened) / double:
/// what a summary line says ran. The baseline names its instruction set too, as an
/// intrinsics kernel of the same set does not give its numbers.
template <typename Model>
std::string describeWeights(const Model& model) {
  const auto& c = model.config();
  const KernelInfo& k = model.kernel();
  std::string form = "float weights";
  if (sizeof(typename Model::Scalar) == sizeof(double)) form = "double";
  else if (c.weights == WeightsForm::Bf16) form = "BF16 weights";
  else if (c.weights == WeightsForm::Int8) form = k.int8Products ? "int8 weights (VNNI products)" : "int8 weights (widened)";
  const std::string kernel = k.kernel == Kernel::baseline ? "baseline (" + std::string(k.name) + ")" : k.name;
  return form + ", kernel " + kernel;
}

/// A UsageError when `threads` workspaces of `batch` pedestrians for `model`, with
/// `perThread` more bytes each and `shared` bytes besides (bench's inputs and outputs),
/// exceed the memory the limits allow.
template <typename Model>
void checkWorkspaces(const Model& model, long batch, long threads, const Limits& limits, double perThread = 0,
                     double shared = 0, const std::string& also = {}) {
  const double bytes = double(threads) * (model.workspaceBytes(batch) + perThread) + shared;
  if (bytes > double(limits.maxWorkspaceBytes))
    throw UsageError("--batch " + std::to_string(batch) + " with --threads " + std::to_string(threads) + also +
                     " needs " + std::to_string(std::uint64_t(bytes) >> 20) + " MiB of workspaces" +
                     (perThread > 0 || shared > 0 ? " and buffers" : "") + " for this model, over the limit of " +
                     std::to_string(limits.maxWorkspaceBytes >> 20) + " MiB (Limits::maxWorkspaceBytes)");
}

/// Runs fn(i) for i in [0, n), fn(0) on the calling thread and the others on threads
/// of their own, and returns when all are done; rethrows the first exception. A
/// thread the system refuses is an Error (never std::terminate: the started threads
/// are joined first).
template <typename F>
void runThreads(std::size_t n, F&& fn) {
  std::vector<std::exception_ptr> errors(n);
  std::vector<std::thread> pool;
  pool.reserve(n);
  const auto guarded = [&](std::size_t i) {
    try {
      fn(i);
    } catch (...) {
      errors[i] = std::current_exception();
    }
  };
  std::string refused;
  for (std::size_t i = 1; i < n && refused.empty(); ++i) {
    try {
      pool.emplace_back(guarded, i);
    } catch (const std::system_error& e) {
      refused = "--threads " + std::to_string(n) + ": the system refused thread " + std::to_string(i + 1) + ": " + e.what();
    }
  }
  if (refused.empty()) guarded(0);
  for (auto& t : pool) t.join();
  if (!refused.empty()) throw Error(refused);
  for (auto& e : errors)
    if (e) std::rethrow_exception(e);
}

/// Removes an AtomicFile's temporary on SIGINT, SIGTERM and SIGHUP while it lives,
/// then lets the signal end the process as it would have.
class TemporaryGuard {
 public:
  explicit TemporaryGuard(const AtomicFile& f);
  ~TemporaryGuard();
  TemporaryGuard(const TemporaryGuard&) = delete;
  TemporaryGuard& operator=(const TemporaryGuard&) = delete;
};

}  // namespace bboxpred::cli
