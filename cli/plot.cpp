// bboxpred plot: an SVG of chosen rows of a tracks CSV, their observed boxes, true
// future boxes and predicted boxes, written with the standard library alone.
//
// 3D boxes are drawn as footprints on the ground plane seen from above: x to the right,
// z (forward in the camera frame) up the page, the same scale on both axes. The root
// element carries the mapping (data-scale in pixels per metre, data-x0 / data-z1 the
// world x at the left edge and z at the top edge of the plot area, data-left / data-top
// that area's position), so that a test, or a reader, can map every shape back to its
// box.
//
// 2D boxes (x, y, w, h: centre and size in image pixels) are drawn in the image plane:
// x to the right, y down, inside the outline of the frame (a weights file's image size:
// --image-size, else its 'image_size' metadata, else 1920 x 1080, JAAD's frames; other
// sources 1920 x 1080). The root states data-frame="image", data-scale (page pixels per
// image pixel), data-x0 / data-y0 (the image x and y at the plot area's left and top
// edges), data-left / data-top and data-image-width / data-image-height. With crossing
// probabilities the predicted intention (the last step's argmax) and its P(crossing),
// and the input's `label`, are written under each track's metrics.
//
// One drawing routine serves both views, parameterised by a Projection.
#include "sources.hpp"

#include <bboxpred/metrics.hpp>
#include <bboxpred/safetensors.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <limits>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

namespace bboxpred::cli {
namespace {

constexpr std::size_t kMaxRows = 64;  // more tracks than this are unreadable in one view
// A 2D view spans at most this many times the image's larger side: beyond, the image
// and a pedestrian's boxes are drawn under a pixel.
constexpr double kMaxImageSpans = 1000;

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

/// One drawn row: its boxes (dim x steps), its metrics and, 2D, its intention.
struct Track {
  Eigen::Index row = 0;
  Batch observed, truth, predicted;
  Eigen::VectorXd lastStd;  // the std of the last predicted box (a calibrated source), or empty
  double ade = 0, fde = 0;
  bool crossing = false;  // predicted crossing probabilities: pCrossing, intention
  double pCrossing = 0;   // P(crossing) at the last predicted step
  int intention = 0;      // Prediction::intention: the last step's argmax
  int label = -1;         // the input's `label` (0 / 1), -1 when it has none
};

/// SVG coordinates: a thousandth of a pixel.
std::string num(double v) { return fixed(v, 3); }

/// A grid or scale value: as few digits as it needs ("2", "0.5", "-12").
std::string metres(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", std::abs(v) < 1e-9 ? 0.0 : v);
  return buf;
}

/// All of a double's digits: a scale below 1 (2D) written to 1e-3 would be off by
/// pixels at the far side of the image.
std::string precise(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.17g", v);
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
/// The 1-std region of a calibrated prediction's last centre.
constexpr const char* kStdStyle = R"(fill="#c62828" fill-opacity="0.12" stroke="#c62828" stroke-width="0.8")";

/// How the boxes map to the page: two axes of the box vector, u to the right and v up
/// (the bird's-eye view of 3D boxes, z forward) or down (the image plane of 2D boxes,
/// y down as in images), each with the box size along it, and the same scale on both.
struct Projection {
  Eigen::Index u, v, su, sv;  // centre and size rows of the box vector
  bool vDown;                 // v grows down the page
  const char* view;           // data-view
  const char* vName;          // v's axis name: "z" or "y"
  const char* unit;           // "m" or "px"
  const char* uAxis;          // axis captions
  const char* vAxis;
  const char* caption;        // under the legend
  std::optional<ImageSize> frame;  // 2D: the image outline, part of the view
};

Projection birdsEye() {
  return {0, 2, 3, 5, false, "birds-eye", "z", "m", "x (m, right)", "z (m, forward)", "footprints seen from above",
          std::nullopt};
}

Projection imagePlane(const ImageSize& image) {
  return {0, 1, 2, 3, true, "image", "y", "px", "x (px, right)", "y (px, down)", "boxes in the image plane", image};
}

/// Where the drawing goes: the data's extents (u: x0 .. x1, v: z0 .. z1, padded), the
/// plot area (left, top, plotW x plotH page pixels) and the scale (page pixels a unit).
struct Page {
  const Projection& p;
  double width;
  double x0, x1, z0, z1;
  double left = 60, top = 40, right = 230, bottom = 50;
  double plotW = 0, plotH = 0, scale = 0;
  double height = 0;  // the picture's: the plot area, the axes, and the labels listed under them

  double px(double x) const { return left + (x - x0) * scale; }
  double py(double z) const { return p.vDown ? top + (z - z0) * scale : top + (z1 - z) * scale; }
  /// The page y of a box's upper edge: v + size / 2 seen from above, v - size / 2 in an image.
  double upper(double v, double size) const { return py(p.vDown ? v - size / 2 : v + size / 2); }
  double plotBottom() const { return top + plotH + bottom; }
};

/// The u and v extents of every box and 1-std region of `tracks`, and the box edge
/// farthest from the origin (`reach`, named by `farthest`), before any margin.
struct Extents {
  double x0 = std::numeric_limits<double>::infinity(), x1 = -x0, z0 = x0, z1 = -x0;
  double reach = 0;
  std::string farthest;
};

Extents boxExtents(const std::vector<Track>& tracks, const Projection& p) {
  Extents e;
  const char* kinds[] = {"observed", "true future", "predicted"};
  for (const auto& t : tracks)
    for (int k = 0; k < 3; ++k) {
      const Batch* m = k == 0 ? &t.observed : k == 1 ? &t.truth : &t.predicted;
      for (Eigen::Index c = 0; c < m->cols(); ++c) {
        const double hw = std::max(0.0, (*m)(p.su, c)) / 2, hd = std::max(0.0, (*m)(p.sv, c)) / 2;
        e.x0 = std::min(e.x0, (*m)(p.u, c) - hw);
        e.x1 = std::max(e.x1, (*m)(p.u, c) + hw);
        e.z0 = std::min(e.z0, (*m)(p.v, c) - hd);
        e.z1 = std::max(e.z1, (*m)(p.v, c) + hd);
        const double r = std::max(std::abs((*m)(p.u, c)) + hw, std::abs((*m)(p.v, c)) + hd);
        if (!(r <= e.reach)) {
          e.reach = r;
          e.farthest = "row " + std::to_string(t.row) + ", " + kinds[k] + " box " + std::to_string(c);
        }
      }
    }
  for (const auto& t : tracks)  // the 1-std region of the last predicted centre
    if (t.lastStd.size() && t.predicted.cols()) {
      const Eigen::Index c = t.predicted.cols() - 1;
      e.x0 = std::min(e.x0, t.predicted(p.u, c) - t.lastStd(p.u)), e.x1 = std::max(e.x1, t.predicted(p.u, c) + t.lastStd(p.u));
      e.z0 = std::min(e.z0, t.predicted(p.v, c) - t.lastStd(p.v)), e.z1 = std::max(e.z1, t.predicted(p.v, c) + t.lastStd(p.v));
    }
  return e;
}

/// The page of `tracks` `width` pixels wide: their extents, the image's in 2D, with a
/// margin; an Error for boxes too far out to draw.
Page pageOf(const std::vector<Track>& tracks, double width, const Projection& p) {
  Extents e = boxExtents(tracks, p);
  double &x0 = e.x0, &x1 = e.x1, &z0 = e.z0, &z1 = e.z1;
  if (p.frame) {  // the whole image, and any box outside it
    x0 = std::min(x0, 0.0), x1 = std::max(x1, p.frame->width);
    z0 = std::min(z0, 0.0), z1 = std::max(z1, p.frame->height);
    // The image is always drawn, so a box far outside it shrinks the scale until every
    // box is a point (x of 1.7e308 px: a scale of 3e-306): refused, as 3D refuses boxes
    // a double cannot resolve.
    const double side = std::max(p.frame->width, p.frame->height), span = std::max(x1 - x0, z1 - z0);
    if (!std::isfinite(span) || span > kMaxImageSpans * side)
      throw Error("plot: " + e.farthest + " reaches " + metres(e.reach) + " px from the image's corner, over " +
                  metres(kMaxImageSpans) + " times the image's " + metres(side) +
                  " px: too far out to draw (every box would be a point)");
  }
  // A margin of 5 % and at least 1 m of extent, so that a still pedestrian is visible
  // (2D: 2 % of the image, whose outline is always drawn).
  const double pad = p.frame ? 0.02 * std::max(x1 - x0, z1 - z0) : std::max({0.05 * (x1 - x0), 0.05 * (z1 - z0), 0.25});
  x0 -= pad, x1 += pad, z0 -= pad, z1 += pad;
  // Far from the origin a double cannot resolve a pedestrian's metres (1e16 m: 2 m steps).
  const double far = std::max({std::abs(x0), std::abs(x1), std::abs(z0), std::abs(z1)});
  if (!std::isfinite(far) || far > 1e9 * std::min(x1 - x0, z1 - z0))
    throw Error("plot: the boxes lie " + metres(far) + " " + p.unit + " from the origin, over " +
                metres(std::min(x1 - x0, z1 - z0)) + " " + p.unit + ": too far out to draw in double precision");
  Page g{p, width, x0, x1, z0, z1};
  g.plotW = width - g.left - g.right;
  g.scale = std::min(g.plotW / (x1 - x0), 1.2 * g.plotW / (z1 - z0));
  if (!(g.scale > 0) || !std::isfinite(g.scale) || !std::isfinite(x1 - x0) || !std::isfinite(z1 - z0))
    throw Error("plot: the boxes span more than a double can draw");
  g.plotH = (z1 - z0) * g.scale;
  return g;
}

/// A row's label: its text's anchor and the top of its lines, its side, and whether it
/// is listed under the plot.
struct Label {
  double x, y;
  bool end, listed;
};

/// Each row's label: below its first observed box (in an image, where a pedestrian's
/// boxes are tall and overlap, below its lowest box, with a white halo), on the side away
/// from the nearer edge, moved below any label it would cover (extents estimated at 6.5
/// px a character of the 12 px font). One that would leave the plot area goes to a list
/// under the plot, which the picture grows to hold (g.height).
std::vector<Label> placeLabels(const std::vector<Track>& tracks, Page& g) {
  const Projection& p = g.p;
  std::vector<Label> labels;
  std::vector<std::array<double, 4>> placed;  // x0, y0, x1, y1
  double listH = 0;
  for (const auto& t : tracks) {
    const double lx = g.px(t.observed(p.u, 0));
    double ly = g.py(t.observed(p.v, 0)) + std::max(0.0, t.observed(p.sv, 0)) * g.scale / 2;
    if (p.frame)
      for (const Batch* m : {&t.observed, &t.truth, &t.predicted})
        for (Eigen::Index c = 0; c < m->cols(); ++c)
          ly = std::max(ly, g.py((*m)(p.v, c)) + std::max(0.0, (*m)(p.sv, c)) * g.scale / 2);
    const bool leftSide = lx > g.left + 0.6 * g.plotW;
    const double chars = std::max<double>(std::to_string(t.row).size() + 26, t.crossing || t.label >= 0 ? 50 : 0);
    const double b0 = leftSide ? lx - 6 - 6.5 * chars : lx + 6, b1 = b0 + 6.5 * chars;
    const double h = t.crossing || t.label >= 0 ? 30 : 16;
    for (bool moved = true; moved;) {
      moved = false;
      for (const auto& b : placed)
        if (b0 < b[2] && b[0] < b1 && ly < b[3] && b[1] < ly + h) {
          ly = b[3];
          moved = true;
        }
    }
    if (ly + h > g.top + g.plotH) {
      labels.push_back({g.left, g.plotBottom() + listH, false, true});
      listH += h;
    } else {
      placed.push_back({b0, ly, b1, ly + h});
      labels.push_back({leftSide ? lx - 6 : lx + 6, ly, leftSide, false});
    }
  }
  g.height = g.plotBottom() + (listH > 0 ? listH + 10 : 0);
  return labels;
}

/// The root element, which states the mapping, the title and the white background.
void drawRoot(std::string& s, const Page& g, const std::string& title) {
  const Projection& p = g.p;
  s += R"(<?xml version="1.0" encoding="UTF-8"?>)" "\n";
  s += R"(<svg xmlns="http://www.w3.org/2000/svg" width=")" + num(g.width) + R"(" height=")" + num(g.height) +
       R"(" viewBox="0 0 )" + num(g.width) + " " + num(g.height) + R"(" font-family="sans-serif" font-size="12")" +
       R"( data-view=")" + p.view + R"(" data-scale=")" + (p.frame ? precise(g.scale) : num(g.scale)) +
       R"(" data-x0=")" + std::to_string(g.x0);
  if (p.frame)
    s += R"(" data-y0=")" + std::to_string(g.z0) + R"(" data-frame="image" data-image-width=")" +
         metres(p.frame->width) + R"(" data-image-height=")" + metres(p.frame->height);
  else
    s += R"(" data-z1=")" + std::to_string(g.z1);
  s += R"(" data-left=")" + num(g.left) + R"(" data-top=")" + num(g.top) + "\">\n";
  s += "<title>" + escape(title) + "</title>\n";
  s += R"(<rect x="0" y="0" width=")" + num(g.width) + R"(" height=")" + num(g.height) + R"(" fill="white"/>)" "\n";
}

/// Grid and axes, in the boxes' unit; the image's outline in 2D; the axis captions and
/// the title.
void drawAxes(std::string& s, const Page& g, const std::string& title) {
  const Projection& p = g.p;
  const double step = niceStep(60 / g.scale);
  std::string ticks;
  s += R"(<g class="grid" stroke="#e4e7eb" stroke-width="1">)" "\n";
  // Counted, not stepped: a line every `step` units, about 60 pixels apart.
  const auto lines = [&](double lo, double hi, auto&& draw) {
    const double first = std::ceil(lo / step);
    for (int i = 0; i < 1000 && (first + i) * step <= hi; ++i) draw((first + i) * step);
  };
  lines(g.x0, g.x1, [&](double x) {
    s += R"(<line x1=")" + num(g.px(x)) + R"(" y1=")" + num(g.top) + R"(" x2=")" + num(g.px(x)) + R"(" y2=")" +
         num(g.top + g.plotH) + "\"/>\n";
    ticks += R"(<text x=")" + num(g.px(x)) + R"(" y=")" + num(g.top + g.plotH + 15) + R"(" text-anchor="middle">)" +
             metres(x) + "</text>\n";
  });
  lines(g.z0, g.z1, [&](double z) {
    s += R"(<line x1=")" + num(g.left) + R"(" y1=")" + num(g.py(z)) + R"(" x2=")" + num(g.left + g.plotW) +
         R"(" y2=")" + num(g.py(z)) + "\"/>\n";
    ticks += R"(<text x=")" + num(g.left - 5) + R"(" y=")" + num(g.py(z) + 4) + R"(" text-anchor="end">)" +
             metres(z) + "</text>\n";
  });
  s += "</g>\n<g class=\"ticks\" fill=\"#52606d\" font-size=\"10\">\n" + ticks + "</g>\n";
  s += R"(<rect x=")" + num(g.left) + R"(" y=")" + num(g.top) + R"(" width=")" + num(g.plotW) + R"(" height=")" +
       num(g.plotH) + R"(" fill="none" stroke="#7b8794"/>)" "\n";
  if (p.frame)  // the image's outline, (0, 0) at its top left
    s += R"(<rect class="frame" x=")" + num(g.px(0)) + R"(" y=")" + num(g.py(0)) + R"(" width=")" +
         num(p.frame->width * g.scale) + R"(" height=")" + num(p.frame->height * g.scale) +
         R"(" fill="#f5f7fa" fill-opacity="0.5" stroke="#323f4b" stroke-width="1.5"/>)" "\n";
  s += R"(<text x=")" + num(g.left + g.plotW / 2) + R"(" y=")" + num(g.plotBottom() - 8) +
       R"(" text-anchor="middle">)" + p.uAxis + "</text>\n";
  s += R"(<text x="16" y=")" + num(g.top + g.plotH / 2) + R"(" text-anchor="middle" transform="rotate(-90 16 )" +
       num(g.top + g.plotH / 2) + ")\">" + p.vAxis + "</text>\n";
  s += R"(<text x=")" + num(g.left) + R"(" y="24" font-size="14">)" + escape(title) + "</text>\n";
}

/// Track t's boxes: a rectangle each, a centre line per kind, and the 1-std region of
/// its last predicted centre.
void drawTrack(std::string& s, const Page& g, const Track& t) {
  const Projection& p = g.p;
  s += R"(<g class="track" data-row=")" + std::to_string(t.row) + "\">\n";
  const Batch* parts[] = {&t.observed, &t.truth, &t.predicted};
  for (int k = 0; k < 3; ++k) {
    const Batch& m = *parts[k];
    std::string line;
    for (Eigen::Index c = 0; c < m.cols(); ++c) {
      const double w = std::max(0.0, m(p.su, c)), d = std::max(0.0, m(p.sv, c));
      s += std::string(R"(<rect class=")") + kStyles[k].kind + R"(" data-step=")" + std::to_string(c) +
           R"(" x=")" + num(g.px(m(p.u, c) - w / 2)) + R"(" y=")" + num(g.upper(m(p.v, c), d)) + R"(" width=")" +
           num(w * g.scale) + R"(" height=")" + num(d * g.scale) + "\" " + kStyles[k].attrs + "/>\n";
      line += (c ? " " : "") + num(g.px(m(p.u, c))) + "," + num(g.py(m(p.v, c)));
    }
    // Each future line starts at the last observed centre, so that it reads as a continuation.
    if (k > 0 && t.observed.cols() > 0) {
      const Eigen::Index l = t.observed.cols() - 1;
      line = num(g.px(t.observed(p.u, l))) + "," + num(g.py(t.observed(p.v, l))) + " " + line;
    }
    s += std::string(R"(<polyline class="centre )") + kStyles[k].kind + R"(" points=")" + line +
         R"(" fill="none" stroke=")" + (k == 0 ? "#52606d" : k == 1 ? "#2f8132" : "#c62828") +
         R"(" stroke-width="2"/>)" "\n";
  }
  if (t.lastStd.size() && t.predicted.cols()) {
    const Eigen::Index c = t.predicted.cols() - 1;
    s += R"(<ellipse class="std" data-std-u=")" + precise(t.lastStd(p.u)) + R"(" data-std-v=")" +
         precise(t.lastStd(p.v)) + R"(" cx=")" + num(g.px(t.predicted(p.u, c))) + R"(" cy=")" +
         num(g.py(t.predicted(p.v, c))) + R"(" rx=")" + num(t.lastStd(p.u) * g.scale) + R"(" ry=")" +
         num(t.lastStd(p.v) * g.scale) + "\" " + kStdStyle + "/>\n";
  }
  s += "</g>\n";
}

/// Track t's label `l`: its metrics, and with crossing probabilities or a label, its
/// intention.
std::string labelText(const Page& g, const Track& t, const Label& l) {
  const auto state = [](int c) { return c ? "crossing" : "not crossing"; };
  const std::string at = R"(" x=")" + num(l.x) + R"(" y=")";
  const std::string anchor = R"(" text-anchor=")" + std::string(l.end ? "end" : "start") +
                             (g.p.frame && !l.listed ? R"(" stroke="white" stroke-width="3" paint-order="stroke)" : "");
  std::string texts = R"(<text class="metrics)" + at + num(l.y + 13) + anchor + R"(" data-ade=")" +
                      std::to_string(t.ade) + R"(" data-fde=")" + std::to_string(t.fde) + "\">row " +
                      std::to_string(t.row) + ": ADE " + fixed(t.ade, 2) + " " + g.p.unit + ", FDE " +
                      fixed(t.fde, 2) + " " + g.p.unit + "</text>\n";
  if (t.crossing || t.label >= 0) {
    std::string text, data;
    if (t.crossing) {
      text = std::string("predicted ") + state(t.intention) + " (p=" + fixed(t.pCrossing, 2) + ")";
      data = R"(" data-intention=")" + std::to_string(t.intention) + R"(" data-p-crossing=")" +
             std::to_string(t.pCrossing);
    }
    if (t.label >= 0) {
      text += std::string(t.crossing ? ", " : "") + "label " + state(t.label);
      data += R"(" data-label=")" + std::to_string(t.label);
    }
    texts += R"(<text class="intention)" + at + num(l.y + 27) + anchor + data + R"(" fill=")" +
             (t.crossing && t.label >= 0 && t.intention != t.label ? "#c62828" : "#323f4b") + "\">" + text +
             "</text>\n";
  }
  return texts;
}

/// Legend and scale bar, right of the plot area.
void drawLegend(std::string& s, const Page& g, const std::vector<Track>& tracks) {
  const Projection& p = g.p;
  const double lx = g.left + g.plotW + 20, top = g.top;
  s += R"(<g class="legend">)" "\n";
  for (int k = 0; k < 3; ++k) {
    const double y = top + 10 + 24 * k;
    s += R"(<rect class="legend-key" x=")" + num(lx) + R"(" y=")" + num(y) + R"(" width="18" height="12" )" +
         kStyles[k].attrs + "/>\n";
    s += R"(<text x=")" + num(lx + 26) + R"(" y=")" + num(y + 11) + "\">" + kStyles[k].label + " boxes</text>\n";
  }
  const bool withStd = std::any_of(tracks.begin(), tracks.end(), [](const Track& t) { return t.lastStd.size() > 0; });
  if (withStd) {
    s += R"(<ellipse class="legend-key" cx=")" + num(lx + 9) + R"(" cy=")" + num(top + 10 + 24 * 3 + 6) +
         R"(" rx="9" ry="6" )" + kStdStyle + "/>\n";
    s += R"(<text x=")" + num(lx + 26) + R"(" y=")" + num(top + 10 + 24 * 3 + 11) +
         "\">1 std of the last predicted centre</text>\n";
  }
  const double shift = withStd ? 24 : 0;  // the lines below move down by the std's key
  s += R"(<text x=")" + num(lx) + R"(" y=")" + num(top + 94 + shift) + "\">" + p.caption + "</text>\n";
  if (p.frame)
    s += R"(<text x=")" + num(lx) + R"(" y=")" + num(top + 110 + shift) + "\">frame " + metres(p.frame->width) +
         " x " + metres(p.frame->height) + " px</text>\n";
  s += "</g>\n";
  const double bar = niceStep(100 / g.scale);
  const double by = top + 130 + (p.frame ? 16 : 0) + shift;
  s += R"(<g class="scale"><line x1=")" + num(lx) + R"(" y1=")" + num(by) + R"(" x2=")" + num(lx + bar * g.scale) +
       R"(" y2=")" + num(by) + R"(" stroke="black" stroke-width="2" data-)" + (p.frame ? "px" : "metres") +
       R"(=")" + num(bar) + R"("/>)" + R"(<text x=")" + num(lx) + R"(" y=")" + num(by + 16) + "\">" + metres(bar) +
       " " + p.unit + "</text></g>\n";
  if (std::any_of(tracks.begin(), tracks.end(), [](const Track& t) { return t.crossing; }))
    s += R"(<text x=")" + num(lx) + R"(" y=")" + num(by + 40) +
         R"(" font-size="10" fill="#52606d">p: P(crossing) at the last step</text>)" "\n";
}

/// The drawing of the tracks in projection `p`.
std::string svg(const std::vector<Track>& tracks, const std::string& title, double width, const Projection& p) {
  Page g = pageOf(tracks, width, p);
  const std::vector<Label> labels = placeLabels(tracks, g);
  std::string s;
  drawRoot(s, g, title);
  drawAxes(s, g, title);
  // The tracks, then their labels over every track's boxes, so that no later track
  // covers an earlier one's label.
  std::string texts;
  for (std::size_t i = 0; i < tracks.size(); ++i) {
    drawTrack(s, g, tracks[i]);
    texts += labelText(g, tracks[i], labels[i]);
  }
  s += "<g class=\"labels\">\n" + texts + "</g>\n";
  drawLegend(s, g, tracks);
  s += "</svg>\n";
  return s;
}

/// The image a 2D plot outlines: a weights file's, as the model clamps to it
/// (--image-size, else the file's 'image_size'), else JAAD's 1920 x 1080.
ImageSize frameOf(const PlotArgs& a) {
  if (a.model.weights.empty()) return {};
  if (const auto o = a.model.load().imageSize) return *o;
  const SafetensorsFile file(a.model.weights);
  if (!file.meta("image_size").empty())
    return detail::parseImageSize(file.meta("image_size"), a.model.weights + ": metadata 'image_size'");
  return {};
}

/// A warning for each degenerate box of track k (a size <= 0): such a box is drawn
/// without area, so invisible.
void warnDegenerate(const InputStream& in, const Block& b, Eigen::Index k, const PredictionSource& src,
                    const Track& t, Warnings& warnings) {
  const CsvRecord& r = b.records[std::size_t(k)];
  const std::pair<const Batch*, std::string> parts[] = {
      {&t.observed, in.reader().where(r, in.observedColumn())},
      {&t.truth, in.reader().where(r, in.futureColumn())},
      {&t.predicted, src.where(in, b, k)}};
  const char* names[] = {"observed", "true future", "predicted"};
  for (int part = 0; part < 3; ++part)
    for (Eigen::Index c = 0; c < parts[part].first->cols(); ++c)
      if (isDegenerateBox(parts[part].first->col(c)))
        warnings.add(b.first + k, parts[part].second + ", step " + std::to_string(c) + ": degenerate " +
                                      names[part] + " box (a size <= 0), drawn without area");
}

/// Row `row` of block b as drawn, its predictions `pred` checked as evaluate checks them;
/// its degenerate boxes into `warnings`.
Track trackOf(const InputStream& input, const Block& block, const Prediction<double>& pred, Eigen::Index row,
              const PredictionSource& source, double threshold, Warnings& warnings) {
  const EvaluationSet& s = input.set();
  const Eigen::Index k = row - block.first;
  Track t;
  t.row = row;
  t.observed = block.observed.middleCols(k * s.observe, s.observe);
  t.truth = block.truth.middleCols(k * s.horizon, s.horizon);
  t.predicted = pred.boxes.middleCols(k * s.horizon, s.horizon);
  if (pred.std.cols() == block.n * s.horizon) {
    t.lastStd = pred.std.col(k * s.horizon + s.horizon - 1);
    if (!(t.lastStd.allFinite() && t.lastStd.minCoeff() > 0))
      throw Error(source.where(input, block, k, PredictionSource::Part::std) + ", step " +
                  std::to_string(s.horizon - 1) + ": predicted std is not a finite number > 0");
  }
  if (!t.predicted.allFinite()) throw Error(source.where(input, block, k) + ": non-finite predicted box");
  // Every step's probabilities, as evaluate reads them (attributes are not drawn).
  const auto checkSteps = [&](const Batch& p, PredictionSource::Part part, const char* what) {
    for (Eigen::Index step = 0; step < s.horizon; ++step)
      checkProbabilities(
          p, k * s.horizon + step,
          [&] { return source.where(input, block, k, part) + ", step " + std::to_string(step); }, what);
  };
  if (pred.attributes.cols() == block.n * s.horizon)
    checkSteps(pred.attributes, PredictionSource::Part::attribute, "attribute");
  if (pred.crossing.cols() == block.n * s.horizon && pred.crossing.rows() == 2) {
    const auto c = pred.crossing.col(k * s.horizon + s.horizon - 1);
    checkSteps(pred.crossing, PredictionSource::Part::crossing, "crossing");
    t.crossing = true;
    t.pCrossing = c(1);
    t.intention = pred.intention(k, s.horizon, threshold);
  }
  if (block.labels.cols() == block.n) {
    const double l = block.labels(0, k);
    if (l != 0 && l != 1)
      throw Error(input.reader().where(block.records[std::size_t(k)],
                                       std::size_t(input.reader().column(tracks_csv::kLabel))) +
                  ": label " + metres(l) + ", expected 0 (not crossing) or 1 (crossing)");
    t.label = int(l);
  }
  const Metrics m = [&] {
    try {
      return evaluate(t.predicted, t.truth, s.horizon);
    } catch (const Error& e) {
      throw Error(source.where(input, block, k) + ": " + e.what());
    }
  }();
  t.ade = m.ade;
  t.fde = m.fde;
  warnDegenerate(input, block, k, source, t, warnings);
  return t;
}

int plot(const PlotArgs& a) {
  const Limits limits;
  const bool defaultRows = a.rows.empty();
  const std::set<Eigen::Index> wanted = parseRows(defaultRows ? "0-2" : a.rows);
  InputStream input(a, limits);
  const std::unique_ptr<PredictionSource> source = makeSource(a, input, limits);
  const bool is2D = input.set().dim == 4;
  const Projection projection = is2D ? imagePlane(frameOf(a)) : birdsEye();
  AtomicFile out(a.output, {a.input, a.predictions, a.model.weights});
  const TemporaryGuard guard(out);
  std::vector<Track> tracks;
  Block block;
  Warnings warnings(0);
  const Eigen::Index last = *wanted.rbegin();
  // 2D: the crossing_true and label columns, for the true label.
  while (tracks.size() < wanted.size() && input.next(block, is2D)) {
    const auto first = wanted.lower_bound(block.first);
    if (first == wanted.end()) break;
    if (*first >= block.first + block.n) {  // no wanted row here
      source->skip(input, block);
      continue;
    }
    const Prediction<double> pred = source->predict(input, block);
    const double threshold = source->crossingThreshold(a.model.load());
    for (auto it = first; it != wanted.end() && *it < block.first + block.n; ++it)
      tracks.push_back(trackOf(input, block, pred, *it, *source, threshold, warnings));
    if (block.first + block.n > last) break;
  }
  warnings.print(std::cerr);
  if (tracks.size() < wanted.size() && !(defaultRows && !tracks.empty()))
    throw Error(a.input + ": --rows asks for row " + std::to_string(last) + ", but the input has " +
                std::to_string(input.set().n) + " rows (numbered from 0)");
  // File names only: a picture made for the docs must not carry this machine's directories.
  const auto base = [](const std::string& p) { return p.substr(p.find_last_of('/') + 1); };
  out.write(svg(tracks, base(source->name) + " on " + base(a.input), double(a.width), projection));
  out.commit();
  note("bboxpred plot: " + std::to_string(tracks.size()) + " tracks -> " + a.output);
  return 0;
}

}  // namespace

Command addPlot(CLI::App& top) {
  const auto a = std::make_shared<PlotArgs>();
  CLI::App* app = addCommand(
      top, "plot", "an SVG of chosen rows: observed, true and predicted boxes",
      "Draws the footprints of 3D boxes on the ground plane seen from above (x to the right, z forward, in "
      "metres), observed, true future and predicted boxes in three styles, with a legend, a metre scale and each "
      "row's ADE / FDE beside its track. The root element states the mapping (data-scale, data-x0, data-z1, "
      "data-left, data-top). 2D boxes (x, y, w, h in pixels) are drawn in the image plane (x to the right, y "
      "down) inside the frame's outline (a weights file's image size: --image-size, else its 'image_size', else "
      "1920 x 1080; other sources 1920 x 1080), with a pixel scale, ADE / FDE in pixels and, with crossing "
      "probabilities, the predicted intention and P(crossing) at the last step, and the input's label; the root "
      "states data-frame=\"image\", data-scale, data-x0, data-y0, data-left, data-top. Degenerate boxes (a size "
      "<= 0) are drawn without area and reported on standard error (the first ten, then their count).");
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
