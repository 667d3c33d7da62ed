// python_literal.hpp against Python itself: tests/fixtures/python_repr.txt holds
// doubles, floats and lists of boxes with the text Python writes for them
// (tools/make_python_repr_golden.py); bboxpred must write the same text and read it
// back to the same bits.
#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <bboxpred/csv.hpp>
#include <bboxpred/detections_csv.hpp>
#include <bboxpred/python_literal.hpp>

#include <doctest/doctest.h>

#include <cstdint>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

using namespace bboxpred;

namespace {

template <typename T, typename Bits>
T fromHex(const std::string& hex) {
  const Bits b = static_cast<Bits>(std::stoull(hex, nullptr, 16));
  T v;
  std::memcpy(&v, &b, sizeof v);
  return v;
}

struct Case {
  std::string kind, bits, text;
};

std::vector<Case> golden() {
  std::ifstream in(std::string(BBOXPRED_FIXTURE_DIR) + "/python_repr.txt");
  REQUIRE(in);
  std::vector<Case> out;
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ls(line);
    Case c;
    ls >> c.kind >> c.bits;
    std::getline(ls >> std::ws, c.text);
    out.push_back(c);
  }
  return out;
}

}  // namespace

TEST_CASE("floats are written as Python's repr() writes them") {
  int f64 = 0, f32 = 0;
  for (const Case& c : golden()) {
    CAPTURE(c.bits);
    CAPTURE(c.text);
    std::string s;
    if (c.kind == "f64") {
      appendPythonFloat(s, fromHex<double, std::uint64_t>(c.bits));
      ++f64;
    } else if (c.kind == "f32") {
      appendPythonFloat(s, fromHex<float, std::uint32_t>(c.bits));
      ++f32;
    } else {
      continue;
    }
    CHECK(s == c.text);
  }
  CHECK(f64 > 400);
  CHECK(f32 > 400);
}

TEST_CASE("lists of boxes are written as Python writes them and read back to the same bits") {
  int lists = 0;
  for (const Case& c : golden()) {
    if (c.kind != "list") continue;
    CAPTURE(c.text);
    Eigen::MatrixXd m(2, 3);
    std::istringstream bits(c.bits);
    std::string hex;
    for (Eigen::Index k = 0; k < m.size(); ++k) {
      REQUIRE(std::getline(bits, hex, ','));
      m.data()[k] = fromHex<double, std::uint64_t>(hex);
    }
    std::string s;
    appendNestedList(s, m);
    CHECK(s == c.text);
    const Eigen::MatrixXd back = parseNestedList<double>(c.text, 2, "golden");
    CHECK(back.rows() == 2);
    CHECK(back.cols() == 3);
    CHECK(std::memcmp(back.data(), m.data(), sizeof(double) * std::size_t(m.size())) == 0);
    ++lists;
  }
  CHECK(lists >= 10);
}

TEST_CASE("a written cell survives CSV quoting and the streaming reader") {
  Eigen::MatrixXd m(6, 2);
  m << 0.1, -2.5, 3e-7, 1e20, 5.0, 6.25, 7.0, 8.0, 9.5, -0.0, 11.0, 12.0;
  std::string cell, text = "row,bounding_box\n0,";
  appendNestedList(cell, m);
  appendCsvField(text, cell);
  text += "\n";
  const CsvTable t = parseCsv(text, "t.csv");
  REQUIRE(t.rows.size() == 1);
  CHECK(t.rows[0][1] == cell);
  CHECK((parseNestedList<double>(t.rows[0][1], 6, t.where(0, 1)) - m).cwiseAbs().maxCoeff() == 0);
  CHECK(t.where(0, 1) == "t.csv:2: row 0, column 'bounding_box'");
}

TEST_CASE("parseListCell checks the count of entries and names the cell") {
  const std::string two = "[[1, 2, 3, 4, 5, 6], [7, 8, 9, 10, 11, 12]]";
  ListShape s;
  CHECK(parseListCell<double>(two, s, "f.csv:2").cols() == 2);
  s.steps = 2;
  CHECK(parseListCell<double>(two, s, "f.csv:2")(0, 1) == 7);
  s.steps = 3;
  s.why = "(like row 0)";
  CHECK_THROWS_WITH_AS(parseListCell<double>(two, s, "f.csv:2"), "f.csv:2: 2 entries, expected 3 (like row 0)", Error);
  s = {};
  s.minSteps = 3;
  CHECK_THROWS_WITH_AS(parseListCell<double>("[[1, 2, 3, 4, 5, 6]]", s, "f.csv:3"), "f.csv:3: 1 entry, fewer than 3",
                       Error);
  s = {};
  s.maxSteps = 1;
  CHECK_THROWS_WITH_AS(parseListCell<float>(two, s, "f.csv:4"),
                       "f.csv:4: 2 entries exceed the limit of 1 (Limits::maxSteps)", Error);
  s = {};
  s.dim = 3;
  CHECK_THROWS_AS(parseListCell<double>(two, s, "f.csv:5"), Error);  // six numbers where three belong
  CHECK(parseListCell<double>("[[0, 1, 0]]", s, "f.csv:6").rows() == 3);
}

namespace {

// The message of a DetectionsReader's refusal of `text` for boxes of `dim` numbers, or "".
std::string detectionsRefusal(const std::string& text, Eigen::Index dim) {
  CsvReader in(text, "d.csv");
  try {
    DetectionsReader<float> reader(in, dim, 8, "the model's task T");
    DetectionFrame<float> f;
    while (reader.next(f)) {
    }
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST_CASE("a detections header of the other dimension's box columns is refused, naming them") {
  const std::string d3 = "timestamp,id,x,y,z,w,h,d\n0,a,0,0,8,1,1,1\n", d2 = "timestamp,id,x,y,w,h\n0,a,0,0,1,1\n";
  CHECK(detectionsRefusal(d3, 6).empty());
  CHECK(detectionsRefusal(d2, 4).empty());
  // A 2D reader would read x,y,w,h of a 3D file and ignore z and d.
  CHECK(detectionsRefusal(d3, 4) ==
        "d.csv: the header has the 3D box columns x,y,z,w,h,d, but the model's task T takes 2D boxes, x,y,w,h "
        "(a 3D detections file)");
  CHECK(detectionsRefusal(d2, 6) ==
        "d.csv: the header has the 2D box columns x,y,w,h and no column 'z', but the model's task T takes 3D "
        "boxes, x,y,z,w,h,d (a 2D detections file)");
  CHECK(detectionsRefusal("timestamp,id,x,y,z,w,h\n0,a,0,0,8,1,1\n", 6).find("no column 'd'") != std::string::npos);
  // Other columns are ignored: a 2D file with a 'z' of its own, or without 'h', is not taken for the other task's.
  CHECK(detectionsRefusal("timestamp,id,x,y,w,h,z\n0,a,0,0,1,1,5\n", 4).empty());
  CHECK(detectionsRefusal("timestamp,id,x,y,w\n0,a,0,0,1\n", 6) == "d.csv: no column 'z' in the header");
}

TEST_CASE("a column looked up by name and named twice in the header is refused, naming it") {
  // A reader would take the first and ignore the second: bounding_box twice in predict's input.
  const std::string text = ",bounding_box,other,bounding_box\n0,a,b,c\n";
  CsvReader in(text, "t.csv");
  CHECK_THROWS_WITH_AS(in.requireColumn("bounding_box"), "t.csv: the header names column 'bounding_box' more than once",
                       Error);
  CHECK_THROWS_WITH_AS(in.column("bounding_box"), "t.csv: the header names column 'bounding_box' more than once", Error);
  CHECK(in.requireColumn("other") == 2);
  CHECK(in.column("future_bounding_box") == -1);
  CsvReader again(text, "t.csv");
  const CsvTable table = detail::readTable(again);
  CHECK_THROWS_WITH_AS(table.column("bounding_box"), "t.csv: the header names column 'bounding_box' more than once",
                       Error);
  CHECK(table.requireColumn("other") == 2);
  // Columns nobody asks for may repeat (pandas' unnamed index column, say).
  CsvReader unnamed(",,bounding_box\n0,1,a\n", "u.csv");
  CHECK(unnamed.requireColumn("bounding_box") == 2);
}
