// Regression tests of the "safe to embed" contract (docs/errors.md): crafted files,
// absurd sizes, overflowing values and output files, each failing with a
// bboxpred::Error that names what is wrong, and never with a crash or another type.
#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <bboxpred/atomic_file.hpp>
#include <bboxpred/baselines.hpp>
#include <bboxpred/csv.hpp>
#include <bboxpred/python_literal.hpp>
#include <bboxpred/metrics.hpp>
#include <bboxpred/pvlstm.hpp>
#include <bboxpred/safetensors.hpp>

#include "crafted.hpp"

#include <doctest/doctest.h>

#include <sys/stat.h>

using namespace bboxpred;
using namespace crafted;

namespace {

bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

// A self-test with attribute probabilities, the attribute fixture's own.
RawFile attributeFixture() { return RawFile::read(kFixture); }

std::string tempDir() {
  std::string t = (std::filesystem::temp_directory_path() / ("bboxpred_hostile_" + std::to_string(::getpid()))).string();
  std::filesystem::create_directories(t);
  return t;
}

void writeText(const std::string& path, const std::string& text) { std::ofstream(path, std::ios::binary) << text; }

}  // namespace

TEST_CASE("a self-test contradicting the task is refused, not a crash") {
  SUBCASE("metadata task 3D_bounding_box with attribute probabilities in the self-test") {
    RawFile f = attributeFixture();
    f.header["__metadata__"]["task"] = "3D_bounding_box";
    CHECK(contains(loadError(f.bytes()), "contradicts itself"));
  }
  SUBCASE("no task metadata, --task 3D_bounding_box: the self-test runs as the attribute task") {
    RawFile f = attributeFixture();
    f.header["__metadata__"].erase("task");
    LoadOptions o;
    o.task = Task::Box3D;
    TempFile t(f.bytes());
    const auto model = PVLSTM<float>::load(t.path, o);
    CHECK(model.config().task == Task::Box3D);
    CHECK(model.checkSelfTest().passed());
    const auto out = model.predict(model.selfTest()->observed.cast<float>(), model.selfTest()->observe);
    CHECK(out.attributes.size() == 0);
    CHECK(out.boxes.cols() == model.selfTest()->count * model.config().horizon);
  }
  SUBCASE("attribute probabilities but no attribute tensors") {
    RawFile f = attributeFixture();
    f.header["__metadata__"].erase("task");
    f.erase("fc_attrib.0.weight");
    LoadOptions o;
    o.task = Task::Box3D;
    CHECK(contains(loadError(f.bytes(), o), "missing tensor 'fc_attrib.0.weight'"));
  }
}

TEST_CASE("self-test fields of the wrong JSON type name the field") {
  for (const char* bad : {"\"0.1\"", "null", "true", "-1", "[1]"}) {
    for (const char* key : {"f32_error", "f32_attr_error"}) {
      CAPTURE(bad);
      CAPTURE(key);
      RawFile f = attributeFixture();
      json st = json::parse(f.header["__metadata__"]["selftest"].get<std::string>());
      st[key] = json::parse(bad);
      f.header["__metadata__"]["selftest"] = st.dump();
      CHECK(contains(loadError(f.bytes()), std::string("'") + key + "'"));
    }
  }
  RawFile f = attributeFixture();
  f.header["__metadata__"]["selftest"] = "[1, 2, 3]";
  CHECK(contains(loadError(f.bytes()), "not a JSON object"));
  f.header["__metadata__"]["selftest"] = "{\"observed\": [[[1, 2, 3, 4, 5, \"x\"]]], \"predicted\": [[[1]]]}";
  CHECK(contains(loadError(f.bytes()), "non-number"));
}

TEST_CASE("sizes from a file are bounded before anything is allocated") {
  SUBCASE("predict metadata") {
    for (const char* v : {"3000000", "100000000", "1000000000000", "99999999999999999999999"}) {
      CAPTURE(v);
      RawFile f = attributeFixture();
      f.header["__metadata__"]["predict"] = v;
      f.header["__metadata__"].erase("selftest");
      const std::string msg = loadError(f.bytes());
      CHECK((contains(msg, "'predict'") && (contains(msg, "Limits::maxSteps") || contains(msg, "not a positive"))));
    }
  }
  SUBCASE("a caller's horizon, hidden size and header limits") {
    RawFile f = attributeFixture();
    LoadOptions o;
    o.horizon = 1001;
    CHECK(contains(loadError(f.bytes(), o), "Limits::maxSteps"));
    o = LoadOptions();
    o.limits.maxHiddenSize = 64;
    CHECK(contains(loadError(f.bytes(), o), "hidden size = 96 exceeds the limit of 64"));
    o = LoadOptions();
    o.limits.maxHeaderBytes = 256;
    CHECK(contains(loadError(f.bytes(), o), "Limits::maxHeaderBytes"));
    o = LoadOptions();
    o.horizon = 1001;
    o.limits.maxSteps = 2000;
    CHECK(loadError(f.bytes(), o) == "no error");  // a caller may raise a limit
  }
  SUBCASE("workspace capacity and predict horizon") {
    TempFile t(attributeFixture().bytes());
    const auto model = PVLSTM<float>::load(t.path);
    CHECK_THROWS_WITH_AS(model.makeWorkspace(model.limits().maxBatch + 1), doctest::Contains("Limits::maxBatch"), Error);
    CHECK_THROWS_WITH_AS(model.makeWorkspace(0), doctest::Contains("must be positive"), Error);
    auto ws = model.makeWorkspace(2);
    Prediction<float> out;
    const TrackBatch<float> obs = model.selfTest()->observed.leftCols(8).cast<float>();
    CHECK_THROWS_WITH_AS(model.predict(obs, 4, 1000000, ws, out), doctest::Contains("Limits::maxSteps"), Error);
  }
}

TEST_CASE("a zero-element tensor reads as an empty matrix") {
  // One extra 0-element F32 tensor beside the model's: valid safetensors.
  RawFile f = attributeFixture();
  const std::size_t end = f.data.size();
  f.header["empty"] = {{"dtype", "F32"}, {"shape", {0}}, {"data_offsets", {end, end}}};
  f.header["empty2d"] = {{"dtype", "F64"}, {"shape", {3, 0}}, {"data_offsets", {end, end}}};
  TempFile t(f.bytes());
  const SafetensorsFile file(t.path);
  CHECK(file.matrix<float>("empty", 0).size() == 0);
  CHECK(file.matrix<double>("empty2d", 3, 0).size() == 0);
  CHECK(file.withMatrix<float>("empty2d", 3, 0, [](const auto& m) { return m.size(); }) == 0);
  // A zero dimension does not excuse a huge other one (fuzz_safetensors: a scan of 2^63
  // empty columns hung).
  RawFile g = attributeFixture();
  g.header["wide"] = {{"dtype", "F32"}, {"shape", {0, std::numeric_limits<std::int64_t>::max()}}, {"data_offsets", {end, end}}};
  CHECK(contains(loadError(g.bytes()), "'wide': shape too large"));
}

TEST_CASE("paths that are not regular files are named") {
  const std::string dir = tempDir();
  CHECK_THROWS_WITH_AS(SafetensorsFile{dir}, doctest::Contains("is a directory"), Error);
  CHECK_THROWS_WITH_AS(CsvReader{dir}, doctest::Contains("is a directory"), Error);
  CHECK_THROWS_WITH_AS(SafetensorsFile{dir + "/missing"}, doctest::Contains("No such file"), Error);
  const std::string fifo = dir + "/fifo";
  ::mkfifo(fifo.c_str(), 0600);
  CHECK_THROWS_WITH_AS(SafetensorsFile{fifo}, doctest::Contains("not a regular file"), Error);  // and does not block
  std::filesystem::remove_all(dir);
}

TEST_CASE("CSV values are checked after narrowing to the scalar type") {
  const std::string cell = "[[1e300, 0.0, 10.0, 0.5, 1.7, 0.4]]";
  CHECK(parseNestedList<double>(cell, 6, "f.csv:2")(0, 0) == 1e300);
  CHECK_THROWS_WITH_AS(parseNestedList<float>(cell, 6, "f.csv:2"),
                       doctest::Contains("f.csv:2: value out of range of float in box 0"), Error);
  CHECK_THROWS_WITH_AS(parseNestedList<double>("[[1e400, 0, 0, 1, 1, 1]]", 6, "f.csv:3"),
                       doctest::Contains("f.csv:3: number out of range of double in box 0"), Error);
}

TEST_CASE("the streaming CSV reader equals the whole-file parser and bounds a record") {
  const std::string text = "a,b\r\n1,\"x,\ny\"\n\n2,\"q\"\"\"\n";
  const CsvTable whole = parseCsv(text, "t.csv");
  CsvReader in(text, "t.csv");
  CsvRecord r;
  std::size_t n = 0;
  while (in.next(r)) {
    CHECK(r.fields == whole.rows[n]);
    CHECK(r.lines == whole.lines[n]);
    ++n;
  }
  CHECK(n == 2);
  CHECK(whole.where(1, 1) == "t.csv:5: row 1, column 'b'");  // after a two-line cell and a blank line
  Limits small;
  small.maxRecordBytes = 8;
  CHECK_THROWS_WITH_AS(parseCsv("a,b\n1,123456789\n", "t.csv", small), doctest::Contains("t.csv:2: record longer than 8 bytes"), Error);
  CHECK_THROWS_WITH_AS(parseCsv("", "e.csv"), doctest::Contains("e.csv: empty file"), Error);
  CHECK_THROWS_WITH_AS(parseCsv("a\n\"open\n", "q.csv"), doctest::Contains("q.csv:2: unterminated"), Error);
  CHECK(parseCsv("a,b\n", "h.csv").rows.empty());  // a header alone is a valid table
}

TEST_CASE("metrics never give NaN for finite boxes") {
  TrackBatch<double> p(6, 1), g(6, 1);
  p << 1e300, 0, 0, 1, 1, 1;
  g << -1e300, 0, 0, 1, 1, 1;
  const Metrics m = evaluate(p, g, 1);
  CHECK(m.ade == doctest::Approx(2e300));
  CHECK(ade(p, g, 1) == doctest::Approx(2e300));
  p(0) = 1.7e308;
  g(0) = -1.7e308;  // the difference itself overflows double
  CHECK_THROWS_WITH_AS(evaluate(p, g, 1), doctest::Contains("track 0, step 0 (0-based) overflows"), Error);
  CHECK_THROWS_WITH_AS(ade(p, g, 1), doctest::Contains("overflows"), Error);
  // Each distance is finite, their sum is not.
  TrackBatch<double> p2(6, 2), g2(6, 2);
  p2 << 1.5e308, 1.5e308, 0, 0, 0, 0, 1, 1, 1, 1, 1, 1;
  g2.setZero();
  g2.bottomRows(3).setOnes();
  CHECK_THROWS_WITH_AS(evaluate(p2, g2, 1), doctest::Contains("overflow"), Error);
  TrackBatch<float> pf(6, 1), gf(6, 1);
  pf << 3e38f, 0, 0, 1, 1, 1;
  gf << -3e38f, 0, 0, 1, 1, 1;
  CHECK_THROWS_AS(evaluate(pf, gf, 1), Error);
  pf(0) = 1e30f;
  gf(0) = -1e30f;  // float squares overflow, the distance does not
  CHECK(evaluate(pf, gf, 1).ade == doctest::Approx(2e30));
}

TEST_CASE("an output never replaces an input, a read-only file or a non-file") {
  const std::string dir = tempDir();
  const std::string input = dir + "/in.csv", out = dir + "/out.csv";
  writeText(input, "input\n");
  CHECK_THROWS_WITH_AS((AtomicFile{input, {input}}), doctest::Contains("same file as the input"), Error);
  std::filesystem::create_hard_link(input, dir + "/hard.csv");
  CHECK_THROWS_WITH_AS((AtomicFile{dir + "/hard.csv", {input}}), doctest::Contains("same file"), Error);
  std::filesystem::create_symlink(input, dir + "/link.csv");
  CHECK_THROWS_WITH_AS((AtomicFile{dir + "/link.csv", {input}}), doctest::Contains("same file"), Error);
  CHECK(readBytes(input) == "input\n");

  writeText(out, "old\n");
  ::chmod(out.c_str(), 0444);
  CHECK_THROWS_WITH_AS((AtomicFile{out}), doctest::Contains("read-only"), Error);
  CHECK(readBytes(out) == "old\n");
  ::chmod(out.c_str(), 0640);
  CHECK_THROWS_WITH_AS((AtomicFile{dir}), doctest::Contains("not a regular file"), Error);
  std::filesystem::create_symlink(dir + "/nowhere", dir + "/dangling.csv");
  CHECK_THROWS_WITH_AS((AtomicFile{dir + "/dangling.csv"}), doctest::Contains("dangling symlink"), Error);
  CHECK_THROWS_WITH_AS((AtomicFile{dir + "/no/such/dir/out.csv"}), doctest::Contains("cannot create a temporary file"), Error);

  {  // not committed: the temporary goes, the old content stays
    AtomicFile f(out);
    f.write("half");
    CHECK(std::filesystem::exists(f.temporaryPath()));
    CHECK(f.temporaryPath() != AtomicFile{out}.temporaryPath());  // unique names
  }
  CHECK(readBytes(out) == "old\n");
  std::size_t entries = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir)) entries += e.path().filename().string()[0] == '.';
  CHECK(entries == 0);  // no temporary left behind

  writeFileAtomic(out, "new\n");
  CHECK(readBytes(out) == "new\n");
  struct stat st;
  ::stat(out.c_str(), &st);
  CHECK((st.st_mode & 0777) == 0640);  // the replaced file's mode is kept

  // A symlinked output: the link stays, its target gets the content.
  std::filesystem::create_symlink(out, dir + "/outlink.csv");
  writeFileAtomic(dir + "/outlink.csv", "via link\n");
  CHECK(std::filesystem::is_symlink(dir + "/outlink.csv"));
  CHECK(readBytes(out) == "via link\n");
  std::filesystem::remove_all(dir);
}

TEST_CASE("sizes from callers are bounded: accumulators, baselines, workspace bytes, JSON depth") {
  CHECK_THROWS_WITH_AS(MetricsAccumulator<double>(-1), doctest::Contains("must be positive"), Error);
  CHECK_THROWS_WITH_AS(MetricsAccumulator<double>(Eigen::Index(1) << 40), doctest::Contains("Limits::maxSteps"), Error);
  const TrackBatch<double> obs = TrackBatch<double>::Ones(6, 4);
  CHECK_THROWS_AS(ZeroVelocity<double>().predict(obs, 2, -1), Error);
  CHECK_THROWS_WITH_AS(ZeroVelocity<double>().predict(obs, 2, Eigen::Index(1) << 40), doctest::Contains("Limits::maxSteps"), Error);
  TempFile t(attributeFixture().bytes());
  LoadOptions o;
  o.limits.maxWorkspaceBytes = 1 << 20;
  const auto model = PVLSTM<float>::load(t.path, o);
  CHECK(model.workspaceBytes(64) < double(1 << 20));
  CHECK_NOTHROW(model.makeWorkspace(64));
  CHECK_THROWS_WITH_AS(model.makeWorkspace(4096), doctest::Contains("Limits::maxWorkspaceBytes"), Error);
  const std::string deep(100000, '[');
  CHECK_THROWS_WITH_AS(detail::parseJson(deep.data(), deep.data() + deep.size(), "x"),
                       doctest::Contains("x: JSON nested deeper than 16 levels"), Error);
}
