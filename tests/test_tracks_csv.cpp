// tracks_csv.hpp: the column names and widths of the tracks CSV and its predictions
// (a contract with the public repository's files), the box width of a cell, and the
// predicted_modes cell ([K][T][D]) read in place with positions in its messages.
#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <bboxpred/csv.hpp>
#include <bboxpred/tracks_csv.hpp>

#include <doctest/doctest.h>

#include <string>

using namespace bboxpred;
using Matrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic>;

namespace {

// The message of parseModesCell's refusal of `cell`, or "" when it is accepted.
std::string refusal(const std::string& cell, const ModesShape& shape) {
  try {
    parseModesCell<double>(cell, shape, 0, nullptr, "f.csv:2: row 0, column 'predicted_modes'");
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

ModesShape shape2D(Eigen::Index steps = 2) {
  ModesShape s;
  s.boxes.dim = 4;
  s.boxes.steps = steps;
  return s;
}

}  // namespace

TEST_CASE("the column names are the public repository's and predict's") {
  namespace t = tracks_csv;
  CHECK(std::string(t::kObserved) == "bounding_box");
  CHECK(std::string(t::kFuture) == "future_bounding_box");
  CHECK(std::string(t::kLabel) == "label");
  CHECK(std::string(t::kFutureLabel) == "future_label");
  CHECK(std::string(t::kCrossingTrue) == "crossing_true");
  CHECK(std::string(t::kIdentity[0]) + t::kIdentity[1] + t::kIdentity[2] == "IDsceneframe");
  CHECK(std::string(t::kRow) == "row");
  CHECK(std::string(t::kPredictedModes) == "predicted_modes");
  CHECK(std::string(t::kModeProbabilities) == "mode_probabilities");
  CHECK(t::kBoxWidth3D == 6);
  CHECK(t::kBoxWidth2D == 4);
  CHECK(t::kAttributeWidth == 3);
  CHECK(t::kCrossingWidth == 2);
  CHECK(t::predictionColumns(false, false, false) == "predicted_bounding_box");
  CHECK(t::predictionColumns(true, false, true) == "predicted_bounding_box,predicted_attribute,predicted_std");
  CHECK(t::predictionColumns(false, true, false) ==
        "predicted_bounding_box,predicted_crossing,predicted_intention");
}

TEST_CASE("a box cell's width is its first box's: 4 (2D) or 6 (3D)") {
  using tracks_csv::boxWidth;
  using tracks_csv::tracksBoxWidth;
  CHECK(boxWidth("[[1, 2, 3, 4], [5, 6, 7, 8]]") == 4);
  CHECK(boxWidth(" [ [1,2,3,4,5,6]]") == 6);
  CHECK(boxWidth("[[1, 2, 3]]") == 0);
  CHECK(boxWidth("[]") == 0);
  CHECK(boxWidth("1.5") == 0);
  CHECK(tracksBoxWidth("[[1, 2, 3, 4]]") == 4);
  CHECK(tracksBoxWidth("[[1, 2, 3, 4, 5, 6]]") == 6);
  CHECK(tracksBoxWidth("[[1, 2, 3]]") == 6);  // parsed as 3D, whose reader names the fault
}

TEST_CASE("a predictions CSV's header holds the names, and its reader finds them") {
  const std::string text = "row," + tracks_csv::predictionColumns(false, true, true) + "\n0,\"[[1.0, 2.0, 3.0, 4.0]]\"," +
                           "\"[[0.2, 0.8]]\",1,\"[[1.0, 1.0, 1.0, 1.0]]\"\n";
  const CsvTable t = parseCsv(text, "p.csv");
  CHECK(t.requireColumn(tracks_csv::kPredictedCrossing) == 2);
  CHECK(t.requireColumn(tracks_csv::kPredictedIntention) == 3);
  CHECK(t.requireColumn(tracks_csv::kPredictedStd) == 4);
  CHECK(tracks_csv::boxWidth(t.rows[0][1]) == 4);
}

TEST_CASE("parseModesCell reads K modes into place and counts them") {
  const std::string cell = "[[[1, 2, 3, 4], [5, 6, 7, 8]], [[9, 10, 11, 12], [13, 14, 15, 16.5]]]";
  ModesShape s = shape2D();
  CHECK(parseModesCell<double>(cell, s, 2, nullptr, "c") == 2);
  s.modes = 2;
  Matrix out = Matrix::Zero(4, 2 * 1);
  CHECK(parseModesCell(cell, s, 1, &out, "c") == 2);  // the first box of each mode
  CHECK(out(0, 0) == 1);
  CHECK(out(3, 1) == 12);
  Matrix all(4, 4);
  parseModesCell(cell, s, 2, &all, "c");
  CHECK(all(3, 3) == 16.5);
  CHECK(all(0, 2) == 9);
  Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic> f(4, 4);
  CHECK(parseModesCell(cell, s, 2, &f, "c") == 2);
  CHECK(f(1, 1) == 6.0f);
  s.boxes.steps = -1;
  s.boxes.minSteps = 1;
  CHECK(parseModesCell<double>(" [ [ [1,2,3,4] ] , [[5,6,7,8]] ] ", s, 0, nullptr, "c") == 2);
}

TEST_CASE("parseModesCell names the mode, the box and the character of a fault") {
  const std::string where = "f.csv:2: row 0, column 'predicted_modes': ";
  ModesShape s = shape2D(1);
  CHECK(refusal("[]", s) == where.substr(0, where.size() - 2) + ": no modes (an empty list)");
  CHECK(refusal("[[[1, 2, 3]]]", s) == where + "mode 0, box 0 has 3 values, not 4 at character 11 of the cell");
  CHECK(refusal("[[[1, 2, 3, 4, 5]]]", s) == where + "mode 0, box 0 has more than 4 values at character 14 of the cell");
  CHECK(refusal("[[[1, 2, 3, 4]], [[1, 2, 3, nan]]]", s) ==
        where + "non-finite value in mode 1, box 0 at character 29 of the cell");
  CHECK(refusal("[[[1, 2, 3, 4], [1, 2, 3, 4]]]", s) == where + "mode 0: 2 boxes, expected 1");
  CHECK(refusal("[[[1, 2, 3, 4]]] x", s) == where + "unexpected text after the list at character 18 of the cell");
  CHECK(refusal("[[[1, 2, 3, 4]]", s) == where + "expected ']' at character 16 of the cell");
  s.boxes.steps = -1;
  CHECK(refusal("[[[1, 2, 3, 4]], [[1, 2, 3, 4], [1, 2, 3, 4]]]", s) ==
        where + "mode 1: 2 boxes, but mode 0 has 1 (every mode as many)");
  s.modes = 1;
  s.modesWhy = "(like row 0)";
  CHECK(refusal("[[[1, 2, 3, 4]], [[1, 2, 3, 4]]]", s) ==
        where + "more than 1 mode (like row 0) at character 17 of the cell");
  s.modes = 3;
  CHECK(refusal("[[[1, 2, 3, 4]], [[1, 2, 3, 4]]]", s) == where + "2 modes, expected 3 (like row 0)");
  s.modes = -1;
  s.maxModes = 1;
  CHECK(refusal("[[[1, 2, 3, 4]], [[1, 2, 3, 4]]]", s) ==
        where + "more than 1 modes, the limit (Limits::maxBatch) at character 17 of the cell");
  s.maxModes = 10;
  s.boxes.maxSteps = 1;
  CHECK(refusal("[[[1, 2, 3, 4], [1, 2, 3, 4]]]", s) ==
        where + "mode 0: more than 1 boxes, the limit (Limits::maxSteps) at character 16 of the cell");
  s.boxes.maxSteps = 10;
  s.boxes.minSteps = 2;
  s.boxes.why = "(the horizon)";
  CHECK(refusal("[[[1, 2, 3, 4]]]", s) == where + "mode 0: 1 box, fewer than 2 (the horizon)");
}
