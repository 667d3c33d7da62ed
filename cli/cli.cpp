// Shared pieces of the bboxpred command line (cli.hpp): messages as the terminal gets
// them, option declarations and checks, the model options.
#include "cli.hpp"

#include <algorithm>
#include <cstdio>
#include <iostream>
#include <string>

namespace bboxpred::cli {

std::string shown(const std::string& m) {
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

void note(const std::string& line) { std::cerr << shown(line) << '\n'; }

std::string cellText(const std::string& cell) {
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

std::string wrap(const std::string& text) {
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

CLI::App* addCommand(CLI::App& top, const std::string& name, const std::string& summary,
                     const std::string& details) {
  CLI::App* app = top.add_subcommand(name, summary);
  app->footer("\n" + wrap(details) + "\n\n" +
              wrap("Exit status: 0 done, 1 bad input (the message names the file, row and column, or the tensor), "
                   "2 bad command line, 3 an internal error (a bug)."));
  return app;
}

std::string fixed(double v, int digits) {
  const int n = std::snprintf(nullptr, 0, "%.*f", digits, v);
  std::string out(std::size_t(n > 0 ? n : 0), '\0');
  std::snprintf(out.data(), out.size() + 1, "%.*f", digits, v);
  return out;
}

CLI::Validator countIn(long long least, long long limit, const std::string& limitName) {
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

const CLI::Validator& nonEmpty() {
  static const CLI::Validator v([](std::string& s) -> std::string { return s.empty() ? "needs a non-empty value" : ""; },
                                "");
  return v;
}

CLI::Option* addText(CLI::App& app, const std::string& name, std::string& value, const std::string& help,
                     const std::string& type) {
  return app.add_option(name, value, help)->check(nonEmpty())->type_name(type);
}

Kernel kernelOption(const std::string& v) {
  if (v.empty()) return Kernel::automatic;
  try {
    return kernelFromName(v, "--kernel");
  } catch (const Error& e) {
    throw UsageError(e.what());
  }
}

void ModelOptions::declare(CLI::App& app, bool weightsRequired, bool withHorizon) {
  CLI::Option* w = addText(app, "--weights", weights,
                           "weights file (safetensors, docs/weights-format.md)");
  if (weightsRequired) w->required();
  addText(app, "--task", task,
          "3D_bounding_box, 3D_bounding_box-attribute or 2D_bounding_box-intention: needed for a 3D file without "
          "task metadata (a file of 4-wide boxes is the 2D task); over a file's task, 3D_bounding_box runs an "
          "attribute model without its head",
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

LoadOptions ModelOptions::load() const {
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

void ObserveCheck::operator()(Eigen::Index observe, const std::string& where) {
  if (!trained_ || observe == trained_ || (warned_ && !strict_)) return;
  const std::string what = where + ": " + std::to_string(observe) + " observed boxes, but the model was trained on " +
                           std::to_string(trained_) + " (metadata 'observe')";
  if (strict_) throw Error(what + "; refused under --strict");
  note("warning: " + what + ": it runs, but its accuracy there is unmeasured (--strict refuses)");
  warned_ = true;
}

}  // namespace bboxpred::cli
