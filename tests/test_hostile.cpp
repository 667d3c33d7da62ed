// Regression tests of the "safe to embed" contract (docs/errors.md): crafted files,
// absurd sizes, overflowing values and output files, each failing with a
// bboxpred::Error that names what is wrong, and never with a crash or another type.
#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <bboxpred/atomic_file.hpp>
#include <bboxpred/baselines.hpp>
#include <bboxpred/csv.hpp>
#include <bboxpred/python_literal.hpp>
#include <bboxpred/metrics.hpp>
#include <bboxpred/oriented_iou.hpp>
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

TEST_CASE("a CSV header is bounded by Limits::maxColumns, and a row's extra fields are counted, not kept") {
  Limits few;
  few.maxColumns = 3;
  CHECK(parseCsv("a,b,c\n1,2,3\n", "ok.csv", few).rows.size() == 1);
  CHECK_THROWS_WITH_AS(parseCsv("a,b,c,d\n", "w.csv", few),
                       doctest::Contains("w.csv:1: a header of 4 columns exceeds the limit of 3 (Limits::maxColumns)"), Error);
  // A row of a million empty fields under a 2-column header: its count is exact, and
  // the reader keeps 2 of them (fields beyond the header's are never stored).
  const std::string wide = "a,b\n1,2\n" + std::string(1000000, ',') + "\n";
  CsvReader in(wide, "wide.csv");
  CsvRecord r;
  CHECK(in.next(r));
  CHECK_THROWS_WITH_AS(in.next(r), doctest::Contains("wide.csv:3: row 1 has 1000001 fields, the header has 2"), Error);
  CHECK(r.fields.capacity() < 64);
  CHECK_THROWS_WITH_AS(parseCsv("a,b,c\n1\n", "n.csv"), doctest::Contains("row 0 has 1 fields, the header has 3"), Error);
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

// ---- the 2D task (JAAD): files, options and cells that contradict themselves ----------

namespace {
RawFile fixture2D() { return RawFile::read(kFixture2D); }
}  // namespace

TEST_CASE("2D metadata that contradicts the tensors or is no number is refused by key") {
  const auto refused = [](const char* key, const char* value, const std::string& part) {
    INFO(std::string(key));
    INFO(std::string(value));
    RawFile f = fixture2D();
    f.meta()[key] = value;
    const std::string msg = loadError(f.bytes());
    CHECK(contains(msg, part));
    CHECK(msg.find('\n') == std::string::npos);
  };
  refused("task", "3D_bounding_box", "metadata task '3D_bounding_box' has 6-wide boxes, but the tensors take 4");
  refused("task", "3D_bounding_box-attribute", "the file contradicts itself");
  refused("box_dim", "6", "metadata 'box_dim' = 6 but the tensors say 4");
  refused("box_dim", "x", "metadata 'box_dim' = x");
  for (const char* v : {"0", "-1", "nan", "inf", "-inf", "1e999", "abc", "2 px", "0x1p3", "1e-400"})
    refused("hardtanh_limit", v, "metadata 'hardtanh_limit'");
  for (const char* v : {"0x0", "x", "1920", "1920x", "x1080", "-1x5", "1e999x1080", "1920x1e999", "nanx5", "1920x1080x3"})
    refused("image_size", v, "metadata 'image_size'");
  refused("image_size", (std::string(400, '9') + "x1080").c_str(), "metadata 'image_size' (width)");
  refused("image_size", "1920\n1080", "metadata 'image_size' = '1920?1080' is not <width>x<height>");
  refused("image_size", "19\r20x1080", "metadata 'image_size' (width) = '19?20' is not a finite positive number");
  refused("box_dim", "4\n", "metadata 'box_dim' = 4? but the tensors say 4");
  refused("input_frame", "last_observed", "the 2D task takes absolute image coordinates only");
  refused("hidden_size", "100000", "hidden_size");
  refused("observe", "1000000", "metadata 'observe'");

  // 2D keys in a 3D file, and a crossing self-test in a 3D file.
  for (const char* key : {"hardtanh_limit", "image_size"}) {
    RawFile f = attributeFixture();
    f.meta()[key] = std::string(key) == "image_size" ? "1920x1080" : "100";
    CHECK(contains(loadError(f.bytes()), std::string("metadata '") + key + "' belongs to the 2D task"));
  }
  RawFile g = attributeFixture();
  json st = g.selfTest();
  st.erase("attributes");
  st.erase("f32_attr_error");
  st["crossing"] = json::array();
  for (const auto& track : st["predicted"]) {
    json t = json::array();
    for (std::size_t k = 0; k < track.size(); ++k) t.push_back({0.5, 0.5});
    st["crossing"].push_back(t);
  }
  g.meta()["task"] = "3D_bounding_box";
  g.setSelfTest(st);
  CHECK(contains(loadError(g.bytes()), "holds crossing probabilities, but the tensors are of a 3D task"));
}

TEST_CASE("2D self-tests that do not fit the file are refused by key") {
  SUBCASE("attribute probabilities in a 2D file without a task") {
    RawFile f = fixture2D();
    f.meta().erase("task");
    json st = f.selfTest();
    st.erase("crossing");
    st.erase("f32_crossing_error");
    st["attributes"] = json::array();
    for (const auto& track : st["predicted"]) {
      json t = json::array();
      for (std::size_t k = 0; k < track.size(); ++k) t.push_back({0.2, 0.3, 0.5});
      st["attributes"].push_back(t);
    }
    st["f32_attr_error"] = 1e-7;
    f.setSelfTest(st);
    // Once made the model of the attribute task (6-wide boxes) over 4-wide tensors, only
    // the self-test check caught it; without the check the model ran so.
    CHECK(contains(loadError(f.bytes()), "metadata 'selftest' holds attribute probabilities, but the tensors are of the 2D task"));
    LoadOptions o;
    o.verifySelfTest = false;
    CHECK(contains(loadError(f.bytes(), o), "holds attribute probabilities, but the tensors are of the 2D task"));
  }
  SUBCASE("crossing pairs of three, boxes of six, a crossing length of its own") {
    RawFile f = fixture2D();
    json st = f.selfTest();
    st["crossing"][0][0] = {0.2, 0.3, 0.5};
    f.setSelfTest(st);
    CHECK(contains(loadError(f.bytes()), "metadata 'selftest'"));
    f = fixture2D();
    st = f.selfTest();
    for (auto& track : st["observed"])
      for (auto& b : track) b.push_back(1.0), b.push_back(1.0);
    f.setSelfTest(st);
    CHECK(contains(loadError(f.bytes()), "metadata 'selftest'"));
    f = fixture2D();
    st = f.selfTest();
    for (auto& track : st["crossing"]) track.erase(track.size() - 1);
    f.setSelfTest(st);
    CHECK(contains(loadError(f.bytes()), "'crossing' and 'predicted' lengths differ"));
  }
  SUBCASE("a tampered crossing probability fails the check, naming the crossing") {
    RawFile f = fixture2D();
    json st = f.selfTest();
    st["crossing"][1][3][0] = st["crossing"][1][3][0].get<double>() + 0.01;
    f.setSelfTest(st);
    CHECK(contains(loadError(f.bytes()), "self-test FAILED"));
    CHECK(contains(loadError(f.bytes()), "crossing by"));
  }
}

TEST_CASE("2D files without the crossing head, or with its tensors misshapen, name the tensor") {
  for (const char* name : {"crossing_decoder.weight_ih", "crossing_decoder.weight_hh", "crossing_decoder.bias_ih",
                           "crossing_decoder.bias_hh", "fc_crossing.0.weight", "fc_crossing.0.bias",
                           "pos_embedding.0.weight", "pos_embedding.0.bias", "fc_speed.bias"}) {
    const std::string tensor = name;
    CAPTURE(tensor);
    RawFile f = fixture2D();
    f.erase(name);
    CHECK(contains(loadError(f.bytes()), std::string("missing tensor '") + name + "'"));
  }
  // The attribute head is not read by the 2D task: without it the file loads.
  RawFile a = fixture2D();
  for (const char* name : {"attrib_decoder.weight_ih", "attrib_decoder.weight_hh", "attrib_decoder.bias_ih",
                           "attrib_decoder.bias_hh", "fc_attrib.0.weight", "fc_attrib.0.bias"})
    a.erase(name);
  CHECK(loadError(a.bytes()) == "no error");
  // Same element count, wrong shape: a consistent file whose tensor is misshapen.
  const auto misshapen = [](const std::string& name, std::initializer_list<std::int64_t> shape, const std::string& part) {
    RawFile f = fixture2D();
    f.reshape(name, shape);
    const std::string msg = loadError(f.bytes());
    INFO(msg);
    CHECK(contains(msg, part));
  };
  misshapen("fc_crossing.0.weight", {3, 14}, "tensor 'fc_crossing.0.weight' has shape [3, 14], expected [2, 21]");
  misshapen("fc_crossing.0.weight", {42}, "tensor 'fc_crossing.0.weight' has shape [42]");
  misshapen("fc_crossing.0.bias", {1, 2}, "tensor 'fc_crossing.0.bias'");
  misshapen("pos_embedding.0.weight", {6, 14}, "tensor 'pos_embedding.0.weight' has shape [6, 14], expected [4, 21]");
  misshapen("pos_embedding.0.weight", {21, 4}, "tensor 'pos_embedding.0.weight' has shape [21, 4], expected [4, 21]");
  misshapen("crossing_decoder.weight_ih", {84, 2, 2}, "tensor 'crossing_decoder.weight_ih'");
  misshapen("fc_speed.weight", {6, 14}, "tensor 'fc_speed.weight' has shape [6, 14], expected [4, 21]");
  misshapen("speed_encoder.weight_ih_l0", {42, 8}, "speed_encoder.weight_ih_l0");
  misshapen("speed_encoder.weight_ih_l0", {56, 6}, "metadata task '2D_bounding_box-intention' has 4-wide boxes, but the tensors take 6");
  // A crossing head of the 3D width in a 2D file (decoder inputs 6 wide).
  misshapen("crossing_decoder.weight_ih", {56, 6}, "tensor 'crossing_decoder.weight_ih' has shape [56, 6], expected [84, 4]");
}

TEST_CASE("2D hidden sizes are bounded before anything is allocated") {
  LoadOptions o;
  o.limits.maxHiddenSize = 16;
  CHECK(contains(loadError(fixture2D().bytes(), o), "hidden size = 21 exceeds the limit of 16 (Limits::maxHiddenSize)"));
  // A header that claims an enormous recurrent weight: refused from the header alone.
  for (const std::int64_t h : {std::int64_t(1) << 20, std::int64_t(1) << 40, std::int64_t(1) << 60}) {
    CAPTURE(h);
    RawFile f = fixture2D();
    f.reshape("speed_encoder.weight_hh_l0", {4 * h, h});
    const std::string msg = loadError(f.bytes());
    CHECK(contains(msg, "speed_encoder.weight_hh_l0"));
  }
}

TEST_CASE("2D options out of range are refused, in the model and for 3D files") {
  const auto optionError = [](const std::string& bytes, const LoadOptions& o) { return loadError(bytes, o); };
  const std::string f2 = fixture2D().bytes();
  for (const double v : {0.0, -1.0, std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(),
                         -std::numeric_limits<double>::infinity(), -0.0}) {
    CAPTURE(v);
    LoadOptions o;
    o.hardtanhLimit = v;
    CHECK(contains(optionError(f2, o), "the hardtanh limit must be a finite number > 0"));
  }
  for (const ImageSize s : {ImageSize{0, 0}, ImageSize{1920, 0}, ImageSize{-1, 5},
                            ImageSize{std::numeric_limits<double>::quiet_NaN(), 5},
                            ImageSize{5, std::numeric_limits<double>::infinity()}}) {
    LoadOptions o;
    o.imageSize = s;
    CHECK(contains(optionError(f2, o), "the image size must be finite and > 0"));
  }
  LoadOptions o;
  o.hardtanhLimit = 5;
  CHECK(contains(optionError(attributeFixture().bytes(), o), "belong to the 2D task and the file is 3D"));
  o = LoadOptions();
  o.task = Task::Box3DAttribute;
  CHECK(contains(optionError(f2, o), "task 3D_bounding_box-attribute asked, but the tensors take 4-wide boxes"));
  o = LoadOptions();
  o.task = Task::Box2DIntention;
  CHECK(contains(optionError(attributeFixture().bytes(), o), "task 2D_bounding_box-intention asked, but the tensors take 6-wide boxes"));
  o = LoadOptions();
  o.inputFrame = InputFrame::LastObserved;
  CHECK(contains(optionError(f2, o), "the 2D task takes absolute image coordinates only"));
  // Extreme but valid: a huge limit and image run, within the model's scalar, and stay finite.
  o = LoadOptions();
  o.hardtanhLimit = 3e38;
  o.imageSize = ImageSize{3e38, 3e38};
  TempFile t(f2);
  const auto model = PVLSTM<float>::load(t.path, o);
  const auto out = model.predict(model.selfTest()->observed.cast<float>(), model.selfTest()->observe);
  CHECK(out.boxes.allFinite());
  CHECK(out.crossing.allFinite());
  o.hardtanhLimit = 1e300;
  o.imageSize = ImageSize{1e300, 1e300};
  CHECK_NOTHROW(PVLSTM<double>::load(t.path, o));
  // Checked in the scalar it runs in: 1e-46 is 0 in float, 1e39 and 3.5e38 infinite.
  for (const double v : {1e-46, 1e39, 3.5e38, 1e-4}) {
    CAPTURE(v);
    LoadOptions bad;
    bad.hardtanhLimit = v;
    CHECK(contains(optionError(f2, bad), "the hardtanh limit must be a finite number > 0, at least 1e-3 px per frame and within float"));
    bad = LoadOptions();
    bad.imageSize = ImageSize{v, 1080};
    CHECK(contains(optionError(f2, bad), "at least 1 x 1 px and within float"));
  }
  RawFile tiny = fixture2D();
  tiny.meta()["hardtanh_limit"] = "1e-46";
  CHECK(contains(loadError(tiny.bytes()), "metadata 'hardtanh_limit': the hardtanh limit must be"));
}

TEST_CASE("the C++ API misused as an integrator would: an Error, never a crash") {
  TempFile t(attributeFixture().bytes());
  const auto model = PVLSTM<float>::load(t.path);
  const TrackBatch<float> obs = model.selfTest()->observed.cast<float>();
  const Eigen::Index T = model.selfTest()->observe;
  SUBCASE("a workspace of another layout: float or BF16 on int8, threads, another size") {
    LoadOptions i8;
    i8.weights = WeightsForm::Int8;
    const auto q = PVLSTM<float>::load(t.path, i8);
    Prediction<float> out;
    for (int threads : {1, 2}) {
      auto ws = model.makeWorkspace(8, threads);
      CHECK_THROWS_WITH_AS(q.predict(obs, T, -1, ws, out), doctest::Contains("workspace not made by this model"), Error);
    }
    LoadOptions bf;
    bf.weights = WeightsForm::Bf16;
    auto wsb = PVLSTM<float>::load(t.path, bf).makeWorkspace(8);
    CHECK_THROWS_AS(q.predict(obs, T, -1, wsb, out), Error);
    i8.kernel = Kernel::avx2;
    if (kernelInfo(Kernel::automatic).int8Products) {
      try {
        const auto widened = PVLSTM<float>::load(t.path, i8);
        auto vnni = q.makeWorkspace(8);
        CHECK_THROWS_AS(widened.predict(obs, T, -1, vnni, out), Error);
      } catch (const Error& e) {
        MESSAGE("no avx2 kernel here: " << e.what());
      }
    }
    // The same layout serves: a second load of the file.
    auto same = PVLSTM<float>::load(t.path).makeWorkspace(8);
    CHECK_NOTHROW(model.predict(obs, T, -1, same, out));
  }
  SUBCASE("a moved-from model refuses every call") {
    PVLSTM<float> a = PVLSTM<float>::load(t.path);
    auto ws = a.makeWorkspace(4);
    const PVLSTM<float> b = std::move(a);
    Prediction<float> out;
    CHECK_THROWS_WITH_AS(a.predict(obs, T, -1, ws, out), doctest::Contains("an empty model (moved from)"), Error);
    CHECK_THROWS_AS(a.predict(obs, T), Error);
    CHECK_THROWS_AS(a.makeWorkspace(4), Error);
    CHECK_THROWS_AS(a.checkSelfTest(), Error);
    CHECK_NOTHROW(b.predict(obs, T, -1, ws, out));
  }
  SUBCASE("observe beyond Limits::maxSteps, out-of-range enums, a path with a NUL") {
    const TrackBatch<float> longTrack = TrackBatch<float>::Ones(6, 5000);
    CHECK_THROWS_WITH_AS(model.predict(longTrack, 5000), doctest::Contains("observe = 5000 exceeds the limit of 1000"), Error);
    LoadOptions o;
    o.kernel = static_cast<Kernel>(42);
    CHECK_THROWS_WITH_AS(PVLSTM<float>::load(t.path, o), doctest::Contains("Kernel(42): not a Kernel value"), Error);
    o = LoadOptions();
    o.task = static_cast<Task>(42);
    CHECK_THROWS_WITH_AS(PVLSTM<float>::load(t.path, o), doctest::Contains("Task(42): not a Task value"), Error);
    ModelConfig c;
    c.hiddenSize = 4;
    c.horizon = 2;
    c.decoder = static_cast<DecoderMode>(-1);
    CHECK_THROWS_AS(PVLSTM<float>::random(c), Error);
    c.decoder = DecoderMode::LastVelocity;
    c.crossingThreshold = std::numeric_limits<double>::quiet_NaN();
    CHECK_THROWS_WITH_AS(PVLSTM<float>::random(c), doctest::Contains("crossingThreshold must be in (0, 1)"), Error);
    CHECK_THROWS_WITH_AS(PVLSTM<float>::load(t.path + std::string("\0.x", 3)), doctest::Contains("embedded NUL"), Error);
    CHECK_THROWS_WITH_AS(CsvReader(std::string("a\0b", 3)), doctest::Contains("embedded NUL"), Error);
  }
  SUBCASE("a self-test whose work exceeds Limits::maxSelfTestFlops is refused before it runs") {
    LoadOptions o;
    o.limits.maxSelfTestFlops = 1e3;
    CHECK_THROWS_WITH_AS(PVLSTM<float>::load(t.path, o), doctest::Contains("Limits::maxSelfTestFlops"), Error);
  }
  SUBCASE("a weight that BF16 rounds to infinity is refused at load, naming the tensors") {
    RawFile f = attributeFixture();
    f.f32("speed_decoder.weight_hh")[3] = std::numeric_limits<float>::max();
    LoadOptions o;
    o.weights = WeightsForm::Bf16;
    o.verifySelfTest = false;
    CHECK(contains(loadError(f.bytes(), o), "tensors 'speed_decoder.weight_*': a weight of"));
    CHECK(contains(loadError(f.bytes(), o), "rounds to infinity in BF16"));
  }
  SUBCASE("Prediction::intention outside a 2D prediction") {
    const auto p = model.predict(obs, T);
    CHECK_THROWS_AS(p.intention(0, model.config().horizon), Error);
    Prediction<float> two;
    two.crossing = TrackBatch<float>::Constant(2, 8, 0.5f);
    CHECK_NOTHROW(two.intention(1, 4));
    CHECK_THROWS_AS(two.intention(2, 4), Error);
    CHECK_THROWS_AS(two.intention(-1, 4), Error);
    CHECK_THROWS_AS(two.intention(0, 0), Error);
    CHECK_THROWS_AS(two.intention((1L << 24) - 2, 1L << 40), Error);  // (n + 1) * horizon wraps
    CHECK_THROWS_AS(two.intention(1, std::numeric_limits<Eigen::Index>::max()), Error);
  }
}

TEST_CASE("single-box functions refuse vectors of the wrong size in every build") {
  const Eigen::VectorXd six = Eigen::VectorXd::Ones(6), four = Eigen::VectorXd::Ones(4), five = Eigen::VectorXd::Ones(5);
  CHECK_THROWS_AS(iou3(four, four), Error);
  CHECK_THROWS_AS(iou2(six, six), Error);
  CHECK_THROWS_AS(isDegenerateBox(five), Error);
  CHECK_THROWS_AS(isDegenerateBox3(four), Error);
  CHECK_THROWS_WITH_AS(centerDistance(six, four), doctest::Contains("boxes of 6 and 4 entries"), Error);
  CHECK_THROWS_AS(centerDistance3(six, four), Error);
  CHECK_THROWS_AS(Box3d::fromVector(five), Error);
  CHECK_THROWS_AS(Box2d::fromVector(five), Error);
  CHECK_THROWS_AS(OrientedBox3<double>::fromVector(six), Error);
  CHECK_THROWS_WITH_AS(Box3d::fromPoints(Eigen::Matrix3Xd(3, 0)), doctest::Contains("no points"), Error);
  Eigen::VectorXd box = five;
  CHECK_THROWS_AS(clampPosition(box, PositionClamp::Reference3D), Error);
  CHECK_THROWS_AS(clampPosition(box, PositionClamp::Image2D), Error);
  Eigen::MatrixXd narrow(6, 1), vel = Eigen::MatrixXd::Ones(6, 3);
  CHECK_THROWS_WITH_AS(integrate(six, vel, PositionClamp::None, narrow), doctest::Contains("integrate: boxes must have"), Error);
  Eigen::MatrixXd out(6, 3);
  CHECK_THROWS_AS(integrate(four, vel, PositionClamp::None, out), Error);
  const OrientedBox3<double> b(Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones(), 0.3);
  CHECK_THROWS_WITH_AS(orientedIou(b, b, 3), doctest::Contains("vertical axis 3"), Error);
  CHECK_THROWS_AS(orientedIou(b, b, -1), Error);
  CHECK_THROWS_AS(orientedIntersectionVolume(b, b, 7), Error);
}

TEST_CASE("the oriented IoU of a box with itself is 1 at any scale, as iou3's") {
  for (const double size : {1e-110, 1e-20, 1.0, 1e13, 1e103, 1e250}) {
    CAPTURE(size);
    const OrientedBox3<double> b(Eigen::Vector3d(3 * size, -size, 1e5 * size), Eigen::Vector3d(size, 2 * size, 0.5 * size), 0.7);
    CHECK(orientedIou(b, b) == doctest::Approx(1.0));
    const OrientedBox3<double> shifted(b.center + Eigen::Vector3d(size / 2, 0, 0), b.size, 0.0);
    CHECK(orientedIou(b, shifted) == doctest::Approx(orientedIou(
        OrientedBox3<double>(b.center / size, b.size / size, b.yaw), OrientedBox3<double>(shifted.center / size, shifted.size / size, 0.0))));
  }
  for (const float size : {1e-20f, 1e13f, 1e30f}) {
    CAPTURE(size);
    const OrientedBox3<float> b(Eigen::Vector3f(size, 0, 2 * size), Eigen::Vector3f(size, size, size), 0.4f);
    CHECK(orientedIou(b, b) == doctest::Approx(1.0f));
  }
}

TEST_CASE("the baselines name a non-finite observed box") {
  TrackBatch<double> obs = TrackBatch<double>::Ones(6, 8);
  obs(2, 7) = std::numeric_limits<double>::quiet_NaN();
  TrackBatch<double> out(6, 6);
  CHECK_THROWS_WITH_AS(ZeroVelocity<double>().predict(obs, 4, 3, out), doctest::Contains("pedestrian 1, step 3: non-finite observed box"), Error);
  CHECK_THROWS_WITH_AS(ConstantVelocity<double>().predict(obs, 4, 3, out), doctest::Contains("pedestrian 1, step 3: non-finite observed box"), Error);
}

TEST_CASE("a 2D model refuses 6-row tracks and non-finite boxes with an Error") {
  TempFile t(fixture2D().bytes());
  const auto model = PVLSTM<double>::load(t.path);
  CHECK(model.config().boxDim() == 4);
  const TrackBatch<double> six = TrackBatch<double>::Ones(6, 8);
  CHECK_THROWS_AS(model.predict(six, 4), Error);
  TrackBatch<double> four = model.selfTest()->observed;
  four(2, 5) = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_AS(model.predict(four, model.selfTest()->observe), Error);
  four(2, 5) = 1e300;  // finite: runs, or the caller sees non-finite output (predict names the row)
  CHECK_NOTHROW(model.predict(four, model.selfTest()->observe));
}

TEST_CASE("2D cells: flat lists, number cells and the width probe refuse hostile text") {
  using F = Eigen::Matrix<double, 1, Eigen::Dynamic>;
  CHECK(parseFlatList<double>("[0.0, 1.0, 1.0]", "c") == (F(3) << 0, 1, 1).finished());
  CHECK(parseFlatList<double>(" [ ] ", "c").size() == 0);
  for (const char* bad : {"", "[", "[1, 2", "[1,]", "[,]", "[1 2]", "[1], 2", "[nan]", "[inf]", "[-inf, 0]",
                          "[1e400]", "[[0, 1]]", "['1']", "1, 2", "[0x10]", "[1;2]", "[1, 2]]"}) {
    INFO(std::string(bad));
    CHECK_THROWS_WITH_AS(parseFlatList<double>(bad, "f.csv:4: row 2, column 'crossing_true'"),
                         doctest::Contains("f.csv:4: row 2, column 'crossing_true': "), Error);
  }
  CHECK_THROWS_WITH_AS(parseFlatList<float>("[0, 1e300]", "c"), doctest::Contains("out of range of float in entry 1"), Error);
  CHECK(parseNumberCell<double>(" 1.0 ", "c") == 1.0);
  for (const char* bad : {"", " ", "yes", "1.0.0", "[1.0]", "1 2", "nan", "inf", "1e999", "0x1", "1,"}) {
    INFO(std::string(bad));
    CHECK_THROWS_WITH_AS(parseNumberCell<double>(bad, "f.csv:4: row 2, column 'label'"),
                         doctest::Contains("f.csv:4: row 2, column 'label': "), Error);
  }
  CHECK_THROWS_WITH_AS(parseNumberCell<float>("1e300", "c"), doctest::Contains("out of range of float"), Error);
  CHECK(nestedListWidth("[[1, 2, 3, 4], [5, 6, 7, 8, 9, 10]]") == 4);
  CHECK(nestedListWidth(" [ [1,2,3,4,5,6]]") == 6);
  for (const char* s : {"", "[", "[[", "[1, 2]", "[[1, 2", "[[[1]]]", "x[[1]]"}) {
    INFO(std::string(s));
    CHECK(nestedListWidth(s) == 0);
  }
  // Mixed widths in one cell: the first box fixes the width, the next is refused by number.
  CHECK_THROWS_WITH_AS(parseNestedList<double>("[[1, 2, 3, 4], [1, 2, 3, 4, 5, 6]]", 4, "c"),
                       doctest::Contains("box 1 has more than 4 values"), Error);
  CHECK_THROWS_WITH_AS(parseNestedList<double>("[[1, 2, 3, 4, 5, 6], [1, 2, 3, 4]]", 6, "c"),
                       doctest::Contains("expected ','"), Error);
}
