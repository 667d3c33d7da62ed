// Shared pieces of the bboxpred command line: option declarations, model options,
// threads, outputs. The parser is CLI11: every subcommand declares its options once,
// and its usage text is generated from those declarations.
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
inline std::string shown(const std::string& m) {
  std::string out;
  out.reserve(m.size());
  const auto byte = [&](std::size_t i) { return static_cast<unsigned char>(m[i]); };
  for (std::size_t i = 0; i < m.size();) {
    const unsigned char c = byte(i);
    if (c < 0x80) {
      out += c < 0x20 || c == 0x7f ? '?' : char(c);
      ++i;
      continue;
    }
    // A well-formed UTF-8 sequence (no overlong form, no surrogate), or '?' for its first byte.
    const std::size_t len = c >= 0xc2 && c <= 0xdf ? 2 : c >= 0xe0 && c <= 0xef ? 3 : c >= 0xf0 && c <= 0xf4 ? 4 : 0;
    bool ok = len > 0 && i + len <= m.size();
    for (std::size_t k = 1; ok && k < len; ++k) ok = (byte(i + k) & 0xc0) == 0x80;
    if (ok && len == 3) ok = !(c == 0xe0 && byte(i + 1) < 0xa0) && !(c == 0xed && byte(i + 1) >= 0xa0);
    if (ok && len == 4) ok = !(c == 0xf0 && byte(i + 1) < 0x90) && !(c == 0xf4 && byte(i + 1) >= 0x90);
    if (ok && len == 2 && c == 0xc2 && byte(i + 1) < 0xa0) ok = false;  // U+0080 .. U+009F: C1 controls
    if (!ok) {
      out += '?';
      i += len == 2 && c == 0xc2 && i + 1 < m.size() && (byte(i + 1) & 0xc0) == 0x80 ? 2 : 1;
      continue;
    }
    out.append(m, i, len);
    i += len;
  }
  return out;
}

/// Writes one line to standard error, shown().
inline void note(const std::string& line) { std::cerr << shown(line) << '\n'; }

/// A cell's text as a message echoes it: control bytes (NUL included, which would end
/// the message) shown as '?', and at most 40 bytes (whole UTF-8 characters), then
/// "..." and the cell's length.
inline std::string cellText(const std::string& cell) {
  constexpr std::size_t kShownBytes = 40;
  std::size_t cut = cell.size();
  if (cut > kShownBytes) {
    cut = kShownBytes;
    while (cut > 0 && (static_cast<unsigned char>(cell[cut]) & 0xc0) == 0x80) --cut;
  }
  std::string out = "'" + shown(cell.substr(0, cut));
  if (cut == cell.size()) return out + "'";
  return out + "...' (" + std::to_string(cell.size()) + " bytes)";
}

/// `text` wrapped at 88 columns (CLI11 prints footers as they are).
inline std::string wrap(const std::string& text) {
  std::string out, line;
  std::size_t i = 0;
  while (i < text.size()) {
    const std::size_t j = std::min(text.find(' ', i), text.size());
    const std::string word = text.substr(i, j - i);
    if (!line.empty() && line.size() + 1 + word.size() > 88) {
      out += line + "\n";
      line.clear();
    }
    line += (line.empty() ? "" : " ") + word;
    i = j + 1;
  }
  return out + line;
}

/// Declares subcommand `name`: `summary` in the list of commands, `details` below its
/// options.
inline CLI::App* addCommand(CLI::App& top, const std::string& name, const std::string& summary,
                            const std::string& details) {
  CLI::App* app = top.add_subcommand(name, summary);
  app->footer("\n" + wrap(details) + "\n\n" +
              wrap("Exit status: 0 done, 1 bad input (the message names the file, row and column, or the tensor), "
                   "2 bad command line, 3 an internal error (a bug)."));
  return app;
}

/// `v` with `digits` decimals (printf's %.*f), whole however large it is.
inline std::string fixed(double v, int digits) {
  const int n = std::snprintf(nullptr, 0, "%.*f", digits, v);
  std::string out(std::size_t(n > 0 ? n : 0), '\0');
  std::snprintf(out.data(), out.size() + 1, "%.*f", digits, v);
  return out;
}

/// An integer in [least, limit] written in decimal digits alone (no sign, no spaces),
/// `limitName` naming the limit in the message.
inline CLI::Validator countIn(long long least, long long limit, const std::string& limitName) {
  return CLI::Validator(
      [least, limit, limitName](std::string& v) -> std::string {
        const bool digits = !v.empty() && v.find_first_not_of("0123456789") == std::string::npos;
        if (!digits) return "wants a positive integer, not '" + v + "'";
        const std::size_t first = std::min(v.find_first_not_of('0'), v.size());
        const long long x = v.size() - first > 18 ? limit + 1 : std::stoll(v);
        if (x < least)
          return least == 1 ? "wants a positive integer, not '" + v + "'" : v + " is below the least value, " + std::to_string(least);
        if (x > limit)
          return v + " exceeds the limit of " + std::to_string(limit) + (limitName.empty() ? "" : " (" + limitName + ")");
        return {};
      },
      "");
}

/// A non-empty string (a file name, a name).
inline const CLI::Validator& nonEmpty() {
  static const CLI::Validator v([](std::string& s) -> std::string { return s.empty() ? "needs a non-empty value" : ""; },
                                "");
  return v;
}

/// Declares an integer option in [least, limit] bound to `value`.
template <typename Int>
CLI::Option* addCount(CLI::App& app, const std::string& name, Int& value, const std::string& help, long long limit,
                      const std::string& limitName = {}, long long least = 1) {
  return app.add_option(name, value, help + " (" + std::to_string(least) + " .. " + std::to_string(limit) + ")")
      ->check(countIn(least, limit, limitName))
      ->type_name("N");
}

/// Declares a file or name option bound to `value`.
inline CLI::Option* addText(CLI::App& app, const std::string& name, std::string& value, const std::string& help,
                            const std::string& type = "FILE") {
  return app.add_option(name, value, help)->check(nonEmpty())->type_name(type);
}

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
inline Kernel kernelOption(const std::string& v) {
  if (v.empty()) return Kernel::automatic;
  try {
    return kernelFromName(v, "--kernel");
  } catch (const Error& e) {
    throw UsageError(e.what());
  }
}

inline void ModelOptions::declare(CLI::App& app, bool weightsRequired, bool withHorizon) {
  CLI::Option* w = addText(app, "--weights", weights,
                           "weights file (safetensors, docs/weights-format.md)");
  if (weightsRequired) w->required();
  addText(app, "--task", task,
          "3D_bounding_box, 3D_bounding_box-attribute or 2D_bounding_box-intention; only for files without task "
          "metadata (a file of 4-wide boxes is the 2D task)",
          "TASK");
  if (withHorizon)
    addCount(app, "--horizon", horizon, "future steps to predict (default: the file's 'predict' metadata)",
             Limits().maxSteps, "Limits::maxSteps");
  addText(app, "--input-frame", inputFrame,
          "the frame the network sees its input in, overriding the file's 'input_frame' metadata (absent: "
          "absolute): absolute (the public code) or last_observed (each track relative to its last observed "
          "centre); a model read in the wrong frame predicts worse",
          "FRAME")
      ->check(CLI::IsMember({"absolute", "last_observed"}));
  addText(app, "--hardtanh-limit", hardtanhLimit,
          "2D task: the bound of the predicted velocities, px per frame, overriding the file's 'hardtanh_limit' "
          "(absent: 100, the public code's default)",
          "L");
  addText(app, "--image-size", imageSize,
          "2D task: WxH, the image predicted centres are clamped to, overriding the file's 'image_size' (absent: "
          "1920x1080, JAAD's frames)",
          "WxH");
  addText(app, "--crossing-threshold", crossingThreshold,
          "2D task: the P(crossing) above which a step's state and the intention are 'crossing', overriding the "
          "file's 'crossing_threshold' (absent: 0.5, the public code's argmax)",
          "P");
  app.add_flag("--strict", strict,
               "refuse tracks whose observed length differs from the file's 'observe' metadata, and a file "
               "without a self-test under --bf16 or --int8 (default: a warning)");
  app.add_flag("--no-self-test", noSelfTest,
               "load the weights without running the file's self-test (LoadOptions::verifySelfTest), with a "
               "warning: the way round a BF16 or int8 form that fails it; the predictions are unchecked");
  app.add_flag("--double", useDouble, "run the model in double precision");
  app.add_flag("--bf16", bf16, "keep the LSTM weights in BF16 (faster; docs/bf16-accuracy.md)");
  app.add_flag("--int8", int8,
               "keep the LSTM recurrent weights in int8 and quantize the hidden state per step (fastest with "
               "AVX512-VNNI; docs/bf16-accuracy.md)");
  addText(app, "--kernel", kernel,
          "LSTM kernel: automatic (default: BBOXPRED_KERNEL, else the fastest this CPU runs), baseline, avx2, "
          "avx512, avx512bf16 (docs/platforms.md)",
          "K");
}

inline LoadOptions ModelOptions::load() const {
  LoadOptions o;
  if (!task.empty()) {
    try {
      o.task = parseTask(task, "--task");
    } catch (const Error& e) {
      throw UsageError(e.what());
    }
  }
  if (horizon > 0) o.horizon = horizon;
  if (!inputFrame.empty()) o.inputFrame = parseInputFrame(inputFrame, "--input-frame");
  try {
    if (!hardtanhLimit.empty()) o.hardtanhLimit = detail::parsePositive(hardtanhLimit, "--hardtanh-limit");
    if (!imageSize.empty()) o.imageSize = detail::parseImageSize(imageSize, "--image-size");
    if (!crossingThreshold.empty()) o.crossingThreshold = detail::parseProbability(crossingThreshold, "--crossing-threshold");
  } catch (const Error& e) {
    throw UsageError(e.what());
  }
  try {
    o.weights = weightsFormOf(bf16, int8, "--bf16 and --int8");
  } catch (const Error& e) {
    throw UsageError(e.what());
  }
  o.verifySelfTest = !noSelfTest;
  o.kernel = kernelOption(kernel);
  if (o.weights != WeightsForm::Float && useDouble)
    throw UsageError(std::string(bf16 ? "--bf16" : "--int8") + " and --double: " + (bf16 ? "BF16" : "int8") +
                     " weights are for float models");
  return o;
}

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
  void operator()(Eigen::Index observe, const std::string& where) {
    if (!trained_ || observe == trained_ || (warned_ && !strict_)) return;
    const std::string what = where + ": " + std::to_string(observe) + " observed boxes, but the model was trained on " +
                             std::to_string(trained_) + " (metadata 'observe')";
    if (strict_) throw Error(what + "; refused under --strict");
    note("warning: " + what + ": it runs, but its accuracy there is unmeasured (--strict refuses)");
    warned_ = true;
  }

 private:
  Eigen::Index trained_;
  bool strict_, warned_ = false;
};

/// "float weights, kernel K", or BF16 / int8 (VNNI products or widened) / double:
/// what a summary line says ran. The baseline names its instruction set too, as an
/// intrinsics kernel of the same set does not give its numbers.
template <typename Model>
std::string weightsForm(const Model& model) {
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
