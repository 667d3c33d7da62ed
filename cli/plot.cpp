// bboxpred plot: an SVG of chosen rows of a tracks CSV, their observed boxes, true
// future boxes and predicted boxes, written with the standard library alone.
//
// 3D boxes are drawn as footprints on the ground plane seen from above: x to the right,
// z (forward in the camera frame) up the page, the same scale on both axes. The root
// element carries the mapping (data-scale in pixels per metre, data-x0 / data-z1 the
// world x at the left edge and z at the top edge of the plot area, data-left / data-top
// that area's position), so that a test, or a reader, can map every shape back to its
// box.
#include "sources.hpp"

#include <bboxpred/metrics.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <limits>
#include <memory>
#include <set>
#include <string>
#include <vector>

namespace bboxpred::cli {
namespace {

constexpr std::size_t kMaxRows = 64;  // more tracks than this are unreadable in one view

struct PlotArgs : SourceArgs {
  std::string output, rows;
  long width = 900;
};

/// "0,3,5-8" as a sorted set of rows; a UsageError for anything else.
std::set<Eigen::Index> parseRows(const std::string& text) {
  std::set<Eigen::Index> rows;
  std::size_t i = 0;
  const auto number = [&]() -> Eigen::Index {
    const std::size_t start = i;
    long long v = 0;
    while (i < text.size() && text[i] >= '0' && text[i] <= '9') {
      if (v > (1LL << 40)) throw UsageError("--rows: row number too large in '" + text + "'");
      v = v * 10 + (text[i++] - '0');
    }
    if (i == start) throw UsageError("--rows: expected a row number at character " + std::to_string(i + 1) + " of '" + text + "'");
    return Eigen::Index(v);
  };
  while (true) {
    const Eigen::Index a = number();
    Eigen::Index b = a;
    if (i < text.size() && text[i] == '-') {
      ++i;
      b = number();
      if (b < a) throw UsageError("--rows: empty range " + std::to_string(a) + "-" + std::to_string(b));
    }
    if (b - a >= Eigen::Index(kMaxRows) || rows.size() + std::size_t(b - a + 1) > kMaxRows)
      throw UsageError("--rows: more than " + std::to_string(kMaxRows) + " rows in one plot");
    for (Eigen::Index r = a; r <= b; ++r) rows.insert(r);
    if (i == text.size()) break;
    if (text[i] != ',') throw UsageError("--rows: unexpected '" + std::string(1, text[i]) + "' in '" + text + "'");
    ++i;
  }
  return rows;
}

/// One drawn row: its boxes (6 x steps) and its metrics.
struct Track {
  Eigen::Index row = 0;
  Batch observed, truth, predicted;
  double ade = 0, fde = 0;
};

/// SVG coordinates: a thousandth of a pixel.
std::string num(double v) { return fixed(v, 3); }

/// A grid or scale value: as few digits as it needs ("2", "0.5", "-12").
std::string metres(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", std::abs(v) < 1e-9 ? 0.0 : v);
  return buf;
}

std::string escape(const std::string& s) {
  std::string out;
  for (const char c : s) {
    if (c == '&') out += "&amp;";
    else if (c == '<') out += "&lt;";
    else if (c == '>') out += "&gt;";
    else if (c == '"') out += "&quot;";
    else if (static_cast<unsigned char>(c) < 0x20 || static_cast<unsigned char>(c) >= 0x7f) out += '?';  // valid UTF-8 always
    else out += c;
  }
  return out;
}

/// 1, 2 or 5 times a power of ten, the first at least `x`.
double niceStep(double x) {
  const double p = std::pow(10.0, std::floor(std::log10(x)));
  for (const double m : {1.0, 2.0, 5.0, 10.0})
    if (m * p >= x) return m * p;
  return 10 * p;
}

struct Style {
  const char* kind;
  const char* label;
  const char* attrs;
};
constexpr Style kStyles[] = {
    {"observed", "observed", R"(fill="#9aa5b1" fill-opacity="0.25" stroke="#52606d" stroke-width="0.8")"},
    {"truth", "true future", R"(fill="none" stroke="#2f8132" stroke-width="0.8" stroke-opacity="0.8")"},
    {"predicted", "predicted", R"(fill="none" stroke="#c62828" stroke-width="0.8" stroke-dasharray="3 2")"},
};

/// The bird's-eye view of the footprints (x, z) of 3D boxes.
std::string svg(const std::vector<Track>& tracks, const std::string& title, double width) {
  double x0 = std::numeric_limits<double>::infinity(), x1 = -x0, z0 = x0, z1 = -x0;
  for (const auto& t : tracks)
    for (const Batch* m : {&t.observed, &t.truth, &t.predicted})
      for (Eigen::Index c = 0; c < m->cols(); ++c) {
        const double hw = std::max(0.0, (*m)(3, c)) / 2, hd = std::max(0.0, (*m)(5, c)) / 2;
        x0 = std::min(x0, (*m)(0, c) - hw);
        x1 = std::max(x1, (*m)(0, c) + hw);
        z0 = std::min(z0, (*m)(2, c) - hd);
        z1 = std::max(z1, (*m)(2, c) + hd);
      }
  // A margin of 5 % and at least 1 m of extent, so that a still pedestrian is visible.
  const double pad = std::max({0.05 * (x1 - x0), 0.05 * (z1 - z0), 0.25});
  x0 -= pad, x1 += pad, z0 -= pad, z1 += pad;
  // Far from the origin a double cannot resolve a pedestrian's metres (1e16 m: 2 m steps).
  const double far = std::max({std::abs(x0), std::abs(x1), std::abs(z0), std::abs(z1)});
  if (!std::isfinite(far) || far > 1e9 * std::min(x1 - x0, z1 - z0))
    throw Error("plot: the boxes lie " + metres(far) + " m from the origin, over " +
                metres(std::min(x1 - x0, z1 - z0)) + " m: too far out to draw in double precision");
  const double left = 60, top = 40, right = 230, bottom = 50;
  const double plotW = width - left - right;
  const double scale = std::min(plotW / (x1 - x0), 1.2 * plotW / (z1 - z0));
  if (!(scale > 0) || !std::isfinite(scale) || !std::isfinite(x1 - x0) || !std::isfinite(z1 - z0))
    throw Error("plot: the boxes span more than a double can draw");
  const double plotH = (z1 - z0) * scale;
  const double height = top + plotH + bottom;
  const auto px = [&](double x) { return left + (x - x0) * scale; };
  const auto py = [&](double z) { return top + (z1 - z) * scale; };

  std::string s;
  s += R"(<?xml version="1.0" encoding="UTF-8"?>)" "\n";
  s += R"(<svg xmlns="http://www.w3.org/2000/svg" width=")" + num(width) + R"(" height=")" + num(height) +
       R"(" viewBox="0 0 )" + num(width) + " " + num(height) + R"(" font-family="sans-serif" font-size="12")" +
       R"( data-view="birds-eye" data-scale=")" + num(scale) + R"(" data-x0=")" + std::to_string(x0) +
       R"(" data-z1=")" + std::to_string(z1) + R"(" data-left=")" + num(left) + R"(" data-top=")" + num(top) +
       "\">\n";
  s += "<title>" + escape(title) + "</title>\n";
  s += R"(<rect x="0" y="0" width=")" + num(width) + R"(" height=")" + num(height) + R"(" fill="white"/>)" "\n";

  // Grid and axes, in metres.
  const double step = niceStep(60 / scale);
  std::string ticks;
  s += R"(<g class="grid" stroke="#e4e7eb" stroke-width="1">)" "\n";
  // Counted, not stepped: a line every `step` metres, about 60 pixels apart.
  const auto lines = [&](double lo, double hi, auto&& draw) {
    const double first = std::ceil(lo / step);
    for (int i = 0; i < 1000 && (first + i) * step <= hi; ++i) draw((first + i) * step);
  };
  lines(x0, x1, [&](double x) {
    s += R"(<line x1=")" + num(px(x)) + R"(" y1=")" + num(top) + R"(" x2=")" + num(px(x)) + R"(" y2=")" +
         num(top + plotH) + "\"/>\n";
    ticks += R"(<text x=")" + num(px(x)) + R"(" y=")" + num(top + plotH + 15) + R"(" text-anchor="middle">)" +
             metres(x) + "</text>\n";
  });
  lines(z0, z1, [&](double z) {
    s += R"(<line x1=")" + num(left) + R"(" y1=")" + num(py(z)) + R"(" x2=")" + num(left + plotW) + R"(" y2=")" +
         num(py(z)) + "\"/>\n";
    ticks += R"(<text x=")" + num(left - 5) + R"(" y=")" + num(py(z) + 4) + R"(" text-anchor="end">)" + metres(z) +
             "</text>\n";
  });
  s += "</g>\n<g class=\"ticks\" fill=\"#52606d\" font-size=\"10\">\n" + ticks + "</g>\n";
  s += R"(<rect x=")" + num(left) + R"(" y=")" + num(top) + R"(" width=")" + num(plotW) + R"(" height=")" +
       num(plotH) + R"(" fill="none" stroke="#7b8794"/>)" "\n";
  s += R"(<text x=")" + num(left + plotW / 2) + R"(" y=")" + num(height - 8) +
       R"(" text-anchor="middle">x (m, right)</text>)" "\n";
  s += R"(<text x="16" y=")" + num(top + plotH / 2) + R"(" text-anchor="middle" transform="rotate(-90 16 )" +
       num(top + plotH / 2) + ")\">z (m, forward)</text>\n";
  s += R"(<text x=")" + num(left) + R"(" y="24" font-size="14">)" + escape(title) + "</text>\n";

  // The tracks: one rectangle per box, centre lines, and the row's metrics.
  for (const auto& t : tracks) {
    s += R"(<g class="track" data-row=")" + std::to_string(t.row) + "\">\n";
    const Batch* parts[] = {&t.observed, &t.truth, &t.predicted};
    for (int k = 0; k < 3; ++k) {
      const Batch& m = *parts[k];
      std::string line;
      for (Eigen::Index c = 0; c < m.cols(); ++c) {
        const double w = std::max(0.0, m(3, c)), d = std::max(0.0, m(5, c));
        s += std::string(R"(<rect class=")") + kStyles[k].kind + R"(" data-step=")" + std::to_string(c) +
             R"(" x=")" + num(px(m(0, c) - w / 2)) + R"(" y=")" + num(py(m(2, c) + d / 2)) + R"(" width=")" +
             num(w * scale) + R"(" height=")" + num(d * scale) + "\" " + kStyles[k].attrs + "/>\n";
        line += (c ? " " : "") + num(px(m(0, c))) + "," + num(py(m(2, c)));
      }
      // Each future line starts at the last observed centre, so that it reads as a continuation.
      if (k > 0 && t.observed.cols() > 0) {
        const Eigen::Index l = t.observed.cols() - 1;
        line = num(px(t.observed(0, l))) + "," + num(py(t.observed(2, l))) + " " + line;
      }
      s += std::string(R"(<polyline class="centre )") + kStyles[k].kind + R"(" points=")" + line +
           R"(" fill="none" stroke=")" + (k == 0 ? "#52606d" : k == 1 ? "#2f8132" : "#c62828") +
           R"(" stroke-width="2"/>)" "\n";
    }
    // Beside the first observed box, on the side away from the nearer edge of the plot.
    const double lx = px(t.observed(0, 0)), ly = py(t.observed(2, 0)) + std::max(0.0, t.observed(5, 0)) * scale / 2;
    const bool leftSide = lx > left + 0.6 * plotW;
    s += R"(<text class="metrics" x=")" + num(leftSide ? lx - 6 : lx + 6) + R"(" y=")" + num(ly + 13) +
         R"(" text-anchor=")" + (leftSide ? "end" : "start") + R"(" data-ade=")" + std::to_string(t.ade) +
         R"(" data-fde=")" + std::to_string(t.fde) + "\">row " + std::to_string(t.row) + ": ADE " + fixed(t.ade, 2) +
         " m, FDE " + fixed(t.fde, 2) + " m</text>\n";
    s += "</g>\n";
  }

  // Legend and scale bar, right of the plot area.
  const double lx = left + plotW + 20;
  s += R"(<g class="legend">)" "\n";
  for (int k = 0; k < 3; ++k) {
    const double y = top + 10 + 24 * k;
    s += R"(<rect class="legend-key" x=")" + num(lx) + R"(" y=")" + num(y) + R"(" width="18" height="12" )" +
         kStyles[k].attrs + "/>\n";
    s += R"(<text x=")" + num(lx + 26) + R"(" y=")" + num(y + 11) + "\">" + kStyles[k].label + " boxes</text>\n";
  }
  s += R"(<text x=")" + num(lx) + R"(" y=")" + num(top + 94) + R"(">footprints seen from above</text>)" "\n";
  s += "</g>\n";
  const double bar = niceStep(100 / scale);
  const double by = top + 130;
  s += R"(<g class="scale"><line x1=")" + num(lx) + R"(" y1=")" + num(by) + R"(" x2=")" + num(lx + bar * scale) +
       R"(" y2=")" + num(by) + R"(" stroke="black" stroke-width="2" data-metres=")" + num(bar) + R"("/>)" +
       R"(<text x=")" + num(lx) + R"(" y=")" + num(by + 16) + "\">" + metres(bar) + " m</text></g>\n";
  s += "</svg>\n";
  return s;
}

int plot(const PlotArgs& a) {
  const Limits limits;
  const bool defaultRows = a.rows.empty();
  const std::set<Eigen::Index> wanted = parseRows(defaultRows ? "0-2" : a.rows);
  InputStream input(a, limits);
  const std::unique_ptr<PredictionSource> source = makeSource(a, input, limits);
  AtomicFile out(a.output, {a.input, a.predictions, a.model.weights});
  const TemporaryGuard guard(out);
  std::vector<Track> tracks;
  Block block;
  const Eigen::Index last = *wanted.rbegin();
  while (tracks.size() < wanted.size() && input.next(block, false)) {
    const auto first = wanted.lower_bound(block.first);
    if (first == wanted.end()) break;
    if (*first >= block.first + block.n) {  // no wanted row here
      source->skip(input, block);
      continue;
    }
    const Prediction<double> pred = source->predict(input, block);
    const EvaluationSet& s = input.set();
    for (auto it = first; it != wanted.end() && *it < block.first + block.n; ++it) {
      const Eigen::Index k = *it - block.first;
      Track t;
      t.row = *it;
      t.observed = block.observed.middleCols(k * s.observe, s.observe);
      t.truth = block.truth.middleCols(k * s.horizon, s.horizon);
      t.predicted = pred.boxes.middleCols(k * s.horizon, s.horizon);
      if (!t.predicted.allFinite()) throw Error(source->where(input, block, k) + ": non-finite predicted box");
      const Metrics m = [&] {
        try {
          return evaluate(t.predicted, t.truth, s.horizon);
        } catch (const Error& e) {
          throw Error(source->where(input, block, k) + ": " + e.what());
        }
      }();
      t.ade = m.ade;
      t.fde = m.fde;
      tracks.push_back(std::move(t));
    }
    if (block.first + block.n > last) break;
  }
  if (tracks.size() < wanted.size() && !(defaultRows && !tracks.empty()))
    throw Error(a.input + ": --rows asks for row " + std::to_string(last) + ", but the input has " +
                std::to_string(input.set().n) + " rows (numbered from 0)");
  // File names only: a picture made for the docs must not carry this machine's directories.
  const auto base = [](const std::string& p) { return p.substr(p.find_last_of('/') + 1); };
  out.write(svg(tracks, base(source->name) + " on " + base(a.input), double(a.width)));
  out.commit();
  std::cerr << "bboxpred plot: " << tracks.size() << " tracks -> " << a.output << "\n";
  return 0;
}

}  // namespace

Command addPlot(CLI::App& top) {
  const auto a = std::make_shared<PlotArgs>();
  CLI::App* app = addCommand(
      top, "plot", "an SVG of chosen rows: observed, true and predicted boxes",
      "Draws the footprints of the boxes on the ground plane seen from above (x to the right, z forward, in "
      "metres), observed, true future and predicted boxes in three styles, with a legend, a metre scale and each "
      "row's ADE / FDE beside its track. The root element states the mapping (data-scale, data-x0, data-z1, "
      "data-left, data-top).");
  a->declare(*app, false);
  addText(*app, "--output", a->output, "the SVG file to write (whole or not at all; never an input)")->required();
  addText(*app, "--rows", a->rows,
          "rows to draw, numbered from 0 like predict's row column: a list of numbers and ranges, such as 0,4,10-12 "
          "(at most " + std::to_string(kMaxRows) + "; default: 0-2). A predictions file is read up to the last "
          "of them",
          "LIST");
  addCount(*app, "--width", a->width, "width of the picture in pixels (the height follows the data)", 10000, {}, 400)
      ->capture_default_str();
  return {app, [a, app] {
            a->check(*app);
            return plot(*a);
          }};
}

}  // namespace bboxpred::cli
