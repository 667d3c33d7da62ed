// bboxpred — the tracks CSV of the public repository (docs/cli.md): a pedestrian's track
// a row, its boxes as Python list literals, x,y,z,w,h,d (3D, metres) or x,y,w,h (2D,
// pixels); and the predictions CSV of a tracks CSV (what `bboxpred predict` writes, and
// `evaluate` and `plot` read), a row per input row in its order. Their column names and
// widths are a contract with those files and the Python tools: never renamed. The
// cells are read by csv.hpp and python_literal.hpp; the K-mode cell, here.
#pragma once

#include <bboxpred/detail/warnings.hpp>
#include <bboxpred/error.hpp>
#include <bboxpred/limits.hpp>
#include <bboxpred/python_literal.hpp>

#include <Eigen/Core>

#include <string>
#include <string_view>

BBOXPRED_WARNINGS_PUSH

namespace bboxpred {

/// The column names and list widths of a tracks CSV and of its predictions CSV.
namespace tracks_csv {

// The tracks: observed and future boxes of D numbers (kBoxWidth3D or kBoxWidth2D).
inline constexpr const char* kObserved = "bounding_box";       ///< [T_obs][D] boxes
inline constexpr const char* kFuture = "future_bounding_box";  ///< [T_pred][D] boxes
/// 3D attribute task: [T_obs][3] one-hot actions of the observed frames (the public
/// loader's targets); 2D task: the track's intention, 0 (not crossing) or 1 (crossing).
inline constexpr const char* kLabel = "label";
inline constexpr const char* kFutureLabel = "future_label";    ///< 3D: [T_pred][3] one-hot actions
inline constexpr const char* kCrossingTrue = "crossing_true";  ///< 2D: [T_pred] crossing states, 0 / 1
/// The identity columns; those both files have must agree row by row.
inline constexpr const char* kIdentity[] = {"ID", "scene", "frame"};

// The predictions, absolute boxes of the tracks' D numbers.
inline constexpr const char* kRow = "row";  ///< the tracks' 0-based data row
inline constexpr const char* kPredictedBox = "predicted_bounding_box";     ///< [T][D] boxes
inline constexpr const char* kPredictedAttribute = "predicted_attribute";  ///< 3D: [T][3] action probabilities
inline constexpr const char* kPredictedCrossing = "predicted_crossing";    ///< 2D: [T][2] P(not crossing), P(crossing)
inline constexpr const char* kPredictedIntention = "predicted_intention";  ///< 2D: 0 / 1
inline constexpr const char* kPredictedStd = "predicted_std";              ///< [T][D] std of kPredictedBox
inline constexpr const char* kPredictedModes = "predicted_modes";          ///< [K][T][D] boxes of K modes
inline constexpr const char* kModeProbabilities = "mode_probabilities";    ///< [K] probabilities of the modes

// The numbers of an inner list.
inline constexpr int kBoxWidth3D = 6;     ///< x, y, z, w, h, d (metres)
inline constexpr int kBoxWidth2D = 4;     ///< x, y, w, h (pixels: centre and size)
inline constexpr int kAttributeWidth = 3; ///< one per action class
inline constexpr int kCrossingWidth = 2;  ///< not crossing, crossing

/// The box width of a box list cell, from its first box: kBoxWidth2D or kBoxWidth3D,
/// 0 when that box holds another count or the cell is no nested list (its parse then
/// names what is wrong).
inline int boxWidth(std::string_view cell) {
  const int w = nestedListWidth(cell);
  return w == kBoxWidth2D || w == kBoxWidth3D ? w : 0;
}

/// The box width of a tracks CSV, fixed by row 0's kObserved cell: 2D when its first box
/// holds 4 numbers, else 3D.
inline int tracksBoxWidth(std::string_view firstObserved) {
  return boxWidth(firstObserved) == kBoxWidth2D ? kBoxWidth2D : kBoxWidth3D;
}

/// The prediction columns after the key columns (predict's "row", replay's "timestamp,id"):
/// kPredictedBox, then kPredictedAttribute (the attribute task) or kPredictedCrossing and
/// kPredictedIntention (the 2D task), then kPredictedStd (a calibrated model).
inline std::string predictionColumns(bool attribute, bool crossing, bool withStd) {
  std::string h = kPredictedBox;
  if (attribute) h += std::string(",") + kPredictedAttribute;
  else if (crossing) h += std::string(",") + kPredictedCrossing + "," + kPredictedIntention;
  if (withStd) h += std::string(",") + kPredictedStd;
  return h;
}

}  // namespace tracks_csv

/// What a predicted_modes cell must hold: `modes` modes (any count from 1 to `maxModes`
/// when -1; `modesWhy` ends the message of a wrong count), each a list of boxes as
/// `boxes` states (dim, steps, minSteps, maxSteps, why), every mode of a cell as many
/// boxes as its mode 0.
struct ModesShape {
  Eigen::Index modes = -1;
  Eigen::Index maxModes = Limits().maxBatch;
  std::string modesWhy;
  ListShape boxes;
};

namespace detail {

inline std::string countOf(Eigen::Index n, const char* one, const char* many) {
  return std::to_string(n) + " " + (n == 1 ? one : many);
}

// Box t of mode m, "[x, y, ...]", its numbers into out->col(m * keep + t) when t < keep.
template <typename Scalar>
void parseModeBox(PythonLexer& lex, int dim, const std::string& noun, Eigen::Index t, Eigen::Index m,
                  Eigen::Index keep, Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic>* out) {
  lex.expect('[');
  for (int d = 0; d < dim; ++d) {
    if (d) {
      if (lex.at(']'))
        lex.fail(noun + " " + std::to_string(t) + " has " + std::to_string(d) + " values, not " + std::to_string(dim));
      lex.expect(',');
    }
    const Scalar v = lex.number<Scalar>(noun.c_str(), std::size_t(t));
    if (out && t < keep) (*out)(d, m * keep + t) = v;
  }
  if (lex.at(',')) lex.fail(noun + " " + std::to_string(t) + " has more than " + std::to_string(dim) + " values");
  lex.expect(']');
}

// Mode m, "[[...], ...]": its count of boxes, checked against `b` (but for mode 0's count).
template <typename Scalar>
Eigen::Index parseMode(PythonLexer& lex, const ListShape& b, Eigen::Index m, Eigen::Index keep,
                       Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic>* out) {
  const std::string mode = "mode " + std::to_string(m), noun = mode + ", box";
  lex.expect('[');
  Eigen::Index t = 0;
  if (!lex.accept(']')) {
    do {
      if (t == b.maxSteps)
        lex.fail(mode + ": more than " + std::to_string(b.maxSteps) + " boxes, the limit (Limits::maxSteps)");
      parseModeBox(lex, b.dim, noun, t++, m, keep, out);
    } while (lex.accept(','));
    lex.expect(']');
  }
  const std::string n = mode + ": " + countOf(t, "box", "boxes"), why = b.why.empty() ? "" : " " + b.why;
  if (b.steps >= 0 && t != b.steps) throw Error(lex.where + ": " + n + ", expected " + std::to_string(b.steps) + why);
  if (t < b.minSteps) throw Error(lex.where + ": " + n + ", fewer than " + std::to_string(b.minSteps) + why);
  return t;
}

}  // namespace detail

/// Parses a predicted_modes cell, the Python list literal of a [K][T][D] array,
/// "[[[x, y, ...], ...], ...]" (K modes of T boxes of D numbers), checked against
/// `shape`; returns K. With `out` (D x (K * keep), K = shape.modes), the first `keep`
/// boxes of mode m go to out->middleCols(m * keep, keep) as they are read, the rest
/// are only checked: nothing is allocated, so a cell is parsed once without `out` to
/// learn its K before its buffer is sized. Messages begin with `where` and name the
/// mode and box, and the character of the cell for a syntax error, as parseNestedList's.
template <typename Scalar>
Eigen::Index parseModesCell(std::string_view s, const ModesShape& shape, Eigen::Index keep,
                            Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic>* out, const std::string& where) {
  detail::PythonLexer lex{s, where};
  const std::string modesWhy = shape.modesWhy.empty() ? "" : " " + shape.modesWhy;
  lex.expect('[');
  if (lex.at(']')) throw Error(where + ": no modes (an empty list)");
  Eigen::Index m = 0, steps0 = 0;
  do {
    if (m == shape.modes) lex.fail("more than " + detail::countOf(shape.modes, "mode", "modes") + modesWhy);
    if (m == shape.maxModes)
      lex.fail("more than " + std::to_string(shape.maxModes) + " modes, the limit (Limits::maxBatch)");
    const Eigen::Index t = detail::parseMode(lex, shape.boxes, m, keep, out);
    if (m == 0) steps0 = t;
    else if (t != steps0)
      throw Error(where + ": mode " + std::to_string(m) + ": " + detail::countOf(t, "box", "boxes") + ", but mode 0 has " +
                  std::to_string(steps0) + " (every mode as many)");
    ++m;
  } while (lex.accept(','));
  lex.expect(']');
  if (shape.modes >= 0 && m != shape.modes)
    throw Error(where + ": " + detail::countOf(m, "mode", "modes") + ", expected " + std::to_string(shape.modes) + modesWhy);
  lex.end();
  return m;
}

}  // namespace bboxpred

BBOXPRED_WARNINGS_POP
