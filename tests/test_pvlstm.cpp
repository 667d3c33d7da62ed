#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <bboxpred/pvlstm.hpp>

#include "crafted.hpp"

#include <doctest/doctest.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <thread>
#include <vector>

using namespace bboxpred;
namespace fs = std::filesystem;

namespace {

// Run under BBOXPRED_KERNEL (CTest's test_pvlstm_<kernel>): skipped, exit 77, where this
// CPU or build lacks that kernel; the test_pvlstm_* names tell which one ran.
const bool kernelAvailable = [] {
  try {
    const KernelInfo k = kernelInfo();
    std::printf("kernel: %s (%d-bit)\n", k.name, k.floatBits);
  } catch (const Error& e) {
    std::printf("skipped: %s\n", e.what());
    std::exit(77);
  }
  return true;
}();

// Committed fixtures, plus those the test script regenerates live from PyTorch: the
// files with a self-test (a plain save_file(state_dict) twin has none).
std::vector<std::string> fixtures() {
  std::vector<std::string> out;
  for (const char* dir : {BBOXPRED_FIXTURE_DIR, BBOXPRED_LIVE_FIXTURE_DIR}) {
    if (!fs::is_directory(dir)) continue;
    for (const auto& e : fs::directory_iterator(dir))
      if (e.path().extension() == ".safetensors" && !SafetensorsFile(e.path().string()).meta("selftest").empty())
        out.push_back(e.path().string());
  }
  std::sort(out.begin(), out.end());
  return out;
}

LoadOptions noVerify() {
  LoadOptions o;
  o.verifySelfTest = false;
  return o;
}

template <typename Scalar, int H = Eigen::Dynamic>
SelfTestResult parity(const std::string& path) {
  return PVLSTM<Scalar, H>::load(path, noVerify()).checkSelfTest();
}

}  // namespace

TEST_CASE("double matches PyTorch float64 to 1e-9 on every fixture") {
  const auto files = fixtures();
  REQUIRE(files.size() >= 8);
  for (const auto& f : files) {
    CAPTURE(f);
    const auto model = PVLSTM<double>::load(f, noVerify());
    REQUIRE(model.selfTest());
    const SelfTestResult r = model.checkSelfTest();
    const double scale = std::max(1.0, model.selfTest()->predicted.cwiseAbs().maxCoeff());
    CHECK(r.boxError <= 1e-9 * scale);
    CHECK(r.attributeError <= 1e-9);
    MESSAGE(fs::path(f).filename().string() << ": double box error " << r.boxError << ", attribute error " << r.attributeError);
  }
}

TEST_CASE("float stays within 2x PyTorch's own float32 error") {
  for (const auto& f : fixtures()) {
    CAPTURE(f);
    const auto model = PVLSTM<float>::load(f, noVerify());
    const SelfTestResult r = model.checkSelfTest();
    const SelfTest& st = *model.selfTest();
    CHECK(r.boxError <= 2 * st.f32Error);
    if (st.attributes.size()) CHECK(r.attributeError <= std::max(2 * st.f32AttrError, 1e-6));
    if (st.crossing.size()) CHECK(r.attributeError <= std::max(2 * st.f32CrossingError, 1e-6));
    MESSAGE(fs::path(f).filename().string() << ": float box error " << r.boxError << " (PyTorch float32: "
                                            << st.f32Error << "), attribute " << r.attributeError);
  }
}

TEST_CASE("compile-time hidden sizes give the run-time results") {
  for (const auto& f : fixtures()) {
    const auto h = PVLSTM<double>::load(f, noVerify()).config().hiddenSize;
    const auto dyn = parity<double>(f).boxError;
    CAPTURE(f);
    if (h == 96) CHECK(parity<double, 96>(f).boxError == doctest::Approx(dyn).epsilon(1e-3));
    if (h == 100) CHECK(parity<float, 100>(f).passed());
    if (h == 512) CHECK(parity<float, 512>(f).passed());
    if (h != 96) CHECK_THROWS_AS((PVLSTM<double, 96>::load(f, noVerify())), Error);
  }
}

TEST_CASE("loading verifies the self-test and reads the configuration") {
  const std::string f = std::string(BBOXPRED_FIXTURE_DIR) + "/h100_o4p4_attr_feedback_plstm_used.safetensors";
  const auto model = PVLSTM<float>::load(f);  // verifies
  CHECK(model.config().hiddenSize == 100);
  CHECK(model.config().attribute());
  CHECK(!model.config().positionEncoder);
  CHECK(model.config().decoder == DecoderMode::Feedback);
  CHECK(model.config().horizon == 4);
  CHECK(model.config().observe == 4);
}

TEST_CASE("predict: horizon, chunking and the batch layout") {
  const std::string f = std::string(BBOXPRED_FIXTURE_DIR) + "/h96_o4p4_attr_last.safetensors";
  const auto model = PVLSTM<double>::load(f);
  const SelfTest& st = *model.selfTest();
  // A workspace smaller than the batch processes it in chunks with the same result.
  auto ws = model.makeWorkspace(2);
  Prediction<double> out;
  model.predict(st.observed, st.observe, -1, ws, out);
  CHECK((out.boxes - st.predicted).cwiseAbs().maxCoeff() < 1e-9);
  CHECK((out.attributes - st.attributes).cwiseAbs().maxCoeff() < 1e-9);
  // Each pedestrian alone gives its columns of the batch.
  for (Eigen::Index n = 0; n < st.count; ++n) {
    const TrackBatch<double> one = st.observed.middleCols(n * st.observe, st.observe);
    const auto p = model.predict(one, st.observe);
    CHECK((p.boxes - st.predicted.middleCols(n * st.horizon, st.horizon)).cwiseAbs().maxCoeff() < 1e-9);
  }
  // A longer horizon starts with the default one (the decoder is causal).
  const auto longer = model.predict(st.observed, st.observe, 9);
  REQUIRE(longer.boxes.cols() == 9 * st.count);
  CHECK((longer.boxes.middleCols(0, 4) - st.predicted.middleCols(0, 4)).cwiseAbs().maxCoeff() < 1e-9);
  // Attribute probabilities sum to one.
  CHECK((out.attributes.colwise().sum().array() - 1).abs().maxCoeff() < 1e-12);
}

TEST_CASE("predict rejects bad input with a message") {
  const auto model = PVLSTM<float>::load(std::string(BBOXPRED_FIXTURE_DIR) + "/h96_o4p4_attr_last.safetensors");
  TrackBatch<float> obs = TrackBatch<float>::Ones(6, 8);
  CHECK_THROWS_WITH_AS(model.predict(obs, 1), doctest::Contains("at least 2 boxes"), Error);
  CHECK_THROWS_WITH_AS(model.predict(obs, 3), doctest::Contains("not a multiple"), Error);
  CHECK_THROWS_AS(model.predict(TrackBatch<float>::Ones(4, 8), 4), Error);
  obs(2, 6) = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_WITH_AS(model.predict(obs, 4), doctest::Contains("pedestrian 1, step 2"), Error);
}

TEST_CASE("options: plain files need task and horizon; overrides apply") {
  const std::string f = std::string(BBOXPRED_FIXTURE_DIR) + "/h96_o4p4_last_minimal.safetensors";
  LoadOptions o;
  o.horizon = 7;
  o.clamp = false;
  const auto m = PVLSTM<float>::load(f, o);
  CHECK(m.config().horizon == 7);
  CHECK(!m.config().clamp);
  CHECK(m.checkSelfTest().passed());  // the self-test keeps the file's own settings
  LoadOptions attr;
  attr.task = Task::Box3DAttribute;
  CHECK_THROWS_WITH_AS(PVLSTM<float>::load(f, attr), doctest::Contains("attrib"), Error);
}

TEST_CASE("input frame last_observed: the model sees tracks relative to their last centre") {
  const std::string f = std::string(BBOXPRED_FIXTURE_DIR) + "/h96_o8p12_attr_last_relative.safetensors";
  const auto model = PVLSTM<double>::load(f);  // the self-test, computed by PyTorch in that frame, passes
  CHECK(model.config().inputFrame == InputFrame::LastObserved);
  const SelfTest& st = *model.selfTest();
  // Translating a track translates its prediction and nothing else.
  TrackBatch<double> moved = st.observed;
  moved.row(0).array() += 37.25;
  moved.row(2).array() -= 12.5;
  const Prediction<double> a = model.predict(st.observed, st.observe), b = model.predict(moved, st.observe);
  TrackBatch<double> back = b.boxes;
  back.row(0).array() -= 37.25;
  back.row(2).array() += 12.5;
  CHECK((back - a.boxes).cwiseAbs().maxCoeff() < 1e-9);
  CHECK((b.attributes - a.attributes).cwiseAbs().maxCoeff() < 1e-12);
  // The frame matters: the same weights read in the other frame miss PyTorch's output.
  const auto miss = [](const PVLSTM<double>& m, const SelfTest& t) {
    return (m.predict(t.observed, t.observe, t.horizon).boxes - t.predicted).cwiseAbs().maxCoeff();
  };
  CHECK(miss(model, st) < 1e-9);
  LoadOptions absolute;
  absolute.inputFrame = InputFrame::Absolute;
  const auto wrong = PVLSTM<double>::load(f, absolute);
  CHECK(wrong.config().inputFrame == InputFrame::Absolute);
  CHECK(miss(wrong, st) > 1e-3);
  LoadOptions relative;
  relative.inputFrame = InputFrame::LastObserved;
  const auto plain = PVLSTM<double>::load(crafted::kFixture);
  CHECK(plain.config().inputFrame == InputFrame::Absolute);
  CHECK(miss(plain, *plain.selfTest()) < 1e-9);
  CHECK(miss(PVLSTM<double>::load(crafted::kFixture, relative), *plain.selfTest()) > 1e-3);
  // A frame the library does not know is refused by name.
  crafted::RawFile raw = crafted::RawFile::read(crafted::kFixture);
  raw.header["__metadata__"]["input_frame"] = "first_observed";
  const crafted::TempFile bad(raw.bytes());
  CHECK_THROWS_WITH_AS(PVLSTM<float>::load(bad.path),
                       doctest::Contains("metadata: unknown input frame 'first_observed' (absolute, last_observed)"),
                       Error);
  // Empty is not absent: read as absolute it would fail the self-test, or pass unseen without one.
  raw.header["__metadata__"]["input_frame"] = "";
  const crafted::TempFile empty(raw.bytes());
  CHECK_THROWS_WITH_AS(PVLSTM<float>::load(empty.path),
                       doctest::Contains("metadata: unknown input frame '' (absolute, last_observed)"), Error);
  raw.header["__metadata__"].erase("selftest");
  const crafted::TempFile emptyUntested(raw.bytes());
  CHECK_THROWS_WITH_AS(PVLSTM<float>::load(emptyUntested.path),
                       doctest::Contains("metadata: unknown input frame ''"), Error);
}

namespace {
// A random 2D model (PyTorch's initialisation: velocities of a fraction of a pixel).
ModelConfig config2D(double limit) {
  ModelConfig c;
  c.task = Task::Box2DIntention;
  c.hiddenSize = 24;
  c.horizon = 6;
  c.decoder = DecoderMode::Feedback;
  c.hardtanhLimit = limit;
  return c;
}
TrackBatch<double> tracks2D(Eigen::Index n, Eigen::Index T) {
  TrackBatch<double> obs(4, n * T);
  for (Eigen::Index k = 0; k < n; ++k)
    for (Eigen::Index t = 0; t < T; ++t)  // near the image's corners and moving out of it
      obs.col(k * T + t) << (k % 2 ? 1900.0 + 7 * t : 15.0 - 4 * t), (k % 3 ? 1070.0 + 3 * t : 20.0 - 2 * t),
          40.0 + k, 100.0 + t;
  return obs;
}
}  // namespace

TEST_CASE("2D task: box dimension 4, crossing probabilities, hardtanh and image clamp") {
  const auto model = PVLSTM<double>::random(config2D(100), 3);
  CHECK(model.config().boxDim() == 4);
  CHECK(model.config().crossing());
  const Eigen::Index n = 5, T = 6, P = model.config().horizon;
  const TrackBatch<double> obs = tracks2D(n, T);
  const Prediction<double> p = model.predict(obs, T);
  REQUIRE(p.boxes.rows() == 4);
  REQUIRE(p.boxes.cols() == n * P);
  CHECK(p.attributes.size() == 0);
  REQUIRE(p.crossing.rows() == 2);
  REQUIRE(p.crossing.cols() == n * P);
  CHECK((p.crossing.colwise().sum().array() - 1).abs().maxCoeff() < 1e-12);
  CHECK(p.crossing.minCoeff() >= 0);
  for (Eigen::Index k = 0; k < n; ++k) {
    const int i = p.intention(k, P);
    CHECK(i == (p.crossing(1, k * P + P - 1) > p.crossing(0, k * P + P - 1) ? 1 : 0));
  }
  // Centres stay in the image; sizes are not clamped.
  CHECK(p.boxes.row(0).minCoeff() >= 0);
  CHECK(p.boxes.row(0).maxCoeff() <= 1920);
  CHECK(p.boxes.row(1).minCoeff() >= 0);
  CHECK(p.boxes.row(1).maxCoeff() <= 1080);

  // A hardtanh limit below the head's velocities bounds every step (without the clamp).
  ModelConfig c = config2D(0.05);
  c.clamp = false;
  const auto tight = PVLSTM<double>::random(c, 3);
  const Prediction<double> q = tight.predict(obs, T);
  double largest = 0;
  for (Eigen::Index k = 0; k < n; ++k) {
    TrackBatch<double> seq(4, P + 1);
    seq.col(0) = obs.col(k * T + T - 1);
    seq.rightCols(P) = q.boxes.middleCols(k * P, P);
    largest = std::max(largest, (seq.rightCols(P) - seq.leftCols(P)).cwiseAbs().maxCoeff());
  }
  CHECK(largest <= 0.05 + 1e-12);
  CHECK(largest > 0.05 - 1e-12);  // saturated
  // (the same weights unbounded take a larger step somewhere)
  ModelConfig loose = c;
  loose.hardtanhLimit = 100;
  const Prediction<double> l = PVLSTM<double>::random(loose, 3).predict(obs, T);
  double largestLoose = 0;
  for (Eigen::Index k = 0; k < n; ++k)
    largestLoose = std::max(largestLoose, (l.boxes.col(k * P) - obs.col(k * T + T - 1)).cwiseAbs().maxCoeff());
  CHECK(largestLoose > 0.1);
  // The clamp of the unbounded model moved some centres: it was active.
  ModelConfig free = config2D(100);
  free.clamp = false;
  const Prediction<double> u = PVLSTM<double>::random(free, 3).predict(obs, T);
  CHECK((u.boxes - p.boxes).cwiseAbs().maxCoeff() > 0);
  CHECK((u.boxes.bottomRows(2) - p.boxes.bottomRows(2)).cwiseAbs().maxCoeff() == 0);
  CHECK(u.boxes.row(0).maxCoeff() > 1920);

  // 6-row (3D) input is refused by name; the float model agrees with the double one.
  CHECK_THROWS_WITH_AS(model.predict(TrackBatch<double>::Zero(6, T), T),
                       doctest::Contains("observed has 6 rows, 4 expected (2D_bounding_box-intention)"), Error);
  ModelConfig lo = config2D(100);
  lo.inputFrame = InputFrame::LastObserved;
  CHECK_THROWS_WITH_AS(PVLSTM<double>::random(lo, 3), doctest::Contains("absolute image coordinates"), Error);
  ModelConfig nan = config2D(std::nan(""));
  CHECK_THROWS_AS(PVLSTM<double>::random(nan, 3), Error);
}

TEST_CASE("2D task: a plain save_file(state_dict) file is the 2D task; it needs the horizon") {
  const std::string dir = BBOXPRED_FIXTURE_DIR;
  const std::string plain = dir + "/h21_o16p16_2d_feedback_plain.safetensors";
  const auto twin = PVLSTM<double>::load(dir + "/h21_o16p16_2d_feedback.safetensors");
  REQUIRE(SafetensorsFile(plain).meta("task").empty());
  CHECK_THROWS_WITH_AS(PVLSTM<double>::load(plain), doctest::Contains("give the horizon"), Error);
  LoadOptions o;
  o.horizon = twin.config().horizon;
  const auto model = PVLSTM<double>::load(plain, o);
  CHECK(model.config().task == Task::Box2DIntention);
  CHECK(model.config().decoder == DecoderMode::Feedback);  // the 2D branch's default
  CHECK(model.config().hardtanhLimit == 100);
  const SelfTest& st = *twin.selfTest();
  const Prediction<double> p = model.predict(st.observed, st.observe);
  CHECK((p.boxes - st.predicted).cwiseAbs().maxCoeff() < 1e-9 * std::max(1.0, st.predicted.cwiseAbs().maxCoeff()));
  CHECK((p.crossing - st.crossing).cwiseAbs().maxCoeff() < 1e-9);
  // A 3D task on 4-wide tensors is refused by name, as are 3D-only and bad options.
  LoadOptions three = o;
  three.task = Task::Box3D;
  CHECK_THROWS_WITH_AS(PVLSTM<double>::load(plain, three), doctest::Contains("the tensors take 4-wide boxes"), Error);
  LoadOptions frame = o;
  frame.inputFrame = InputFrame::LastObserved;
  CHECK_THROWS_WITH_AS(PVLSTM<double>::load(plain, frame), doctest::Contains("absolute image coordinates"), Error);
  LoadOptions limit = o;
  limit.hardtanhLimit = -1;
  CHECK_THROWS_WITH_AS(PVLSTM<double>::load(plain, limit), doctest::Contains("hardtanh limit"), Error);
  LoadOptions image = o;
  image.imageSize = ImageSize{1920, 0};
  CHECK_THROWS_WITH_AS(PVLSTM<double>::load(plain, image), doctest::Contains("image size"), Error);
  LoadOptions on3D;
  on3D.hardtanhLimit = 5;
  CHECK_THROWS_WITH_AS(PVLSTM<double>::load(crafted::kFixture, on3D), doctest::Contains("belong to the 2D task"), Error);
  // Overrides apply: a smaller image clamps harder, a smaller limit changes the boxes.
  LoadOptions small = o;
  small.imageSize = ImageSize{640, 360};
  const Prediction<double> q = PVLSTM<double>::load(plain, small).predict(st.observed, st.observe);
  CHECK(q.boxes.row(0).maxCoeff() <= 640);
  CHECK(q.boxes.row(1).maxCoeff() <= 360);
  CHECK(p.boxes.row(0).maxCoeff() > 640);
}

TEST_CASE("2D task: workspace reuse, chunks and threads give the one-call result") {
  const auto model = PVLSTM<float>::random(config2D(100), 5);
  const Eigen::Index n = 37, T = 5, P = model.config().horizon;
  const TrackBatch<float> obs = tracks2D(n, T).cast<float>();
  const Prediction<float> whole = model.predict(obs, T);
  auto ws = model.makeWorkspace(4, 2);
  Prediction<float> chunked;
  model.predict(obs, T, -1, ws, chunked);
  CHECK((chunked.boxes - whole.boxes).cwiseAbs().maxCoeff() == 0);
  CHECK((chunked.crossing - whole.crossing).cwiseAbs().maxCoeff() == 0);
  for (Eigen::Index k = 0; k < n; k += 9) {
    const Prediction<float> one = model.predict(obs.middleCols(k * T, T), T);
    CHECK((one.boxes - whole.boxes.middleCols(k * P, P)).cwiseAbs().maxCoeff() == 0);
  }
}

TEST_CASE("one model shared by threads gives identical results") {
  const auto model = PVLSTM<float>::load(std::string(BBOXPRED_FIXTURE_DIR) + "/h96_o15p60_attr_last_bf16.safetensors");
  const SelfTest& st = *model.selfTest();
  TrackBatch<float> obs(6, st.observe * 40);
  for (int r = 0; r < 8; ++r) obs.middleCols(r * 5 * st.observe, 5 * st.observe) = st.observed.cast<float>();
  const Prediction<float> expected = model.predict(obs, st.observe);
  std::vector<Prediction<float>> results(4);
  std::vector<std::thread> threads;
  for (auto& r : results)
    threads.emplace_back([&] {
      auto ws = model.makeWorkspace(7);
      for (int rep = 0; rep < 5; ++rep) model.predict(obs, st.observe, -1, ws, r);
    });
  for (auto& t : threads) t.join();
  for (const auto& r : results) {
    CHECK(r.boxes == expected.boxes);
    CHECK(r.attributes == expected.attributes);
  }
}

TEST_CASE("BF16 weights: within the documented bound, and really rounded") {
  for (const auto& f : fixtures()) {
    CAPTURE(f);
    LoadOptions o;
    o.weights = WeightsForm::Bf16;
    const auto model = PVLSTM<float>::load(f, o);
    CHECK(model.config().weights == WeightsForm::Bf16);
    const SelfTestResult r = model.checkSelfTest();
    CHECK(r.passed());
    // Random weights keep BF16 well inside the bound the library states for any file
    // (2D boxes are pixels, hundreds of them: a larger absolute error).
    const bool is2D = model.config().crossing();
    CHECK(r.boxError < (is2D ? 0.5 : 1e-2));
    CHECK(r.attributeError < (is2D ? 2e-2 : 2e-3));
    // Really rounded: the predictions differ from the float model's, except where nothing
    // is rounded (weights already BF16 in the file, on a kernel that widens them to
    // float). (Not "a larger error than float's": with pixel coordinates float's own
    // rounding can be the larger one.)
    const SelfTest& st = *model.selfTest();
    const TrackBatch<float> in = st.observed.cast<float>();
    const double moved = (model.predict(in, st.observe, st.horizon).boxes -
                          PVLSTM<float>::load(f).predict(in, st.observe, st.horizon).boxes)
                             .cwiseAbs()
                             .maxCoeff();
    if (model.kernel().bf16Inputs || SafetensorsFile(f).entry("speed_decoder.weight_hh").dtype != DType::BF16)
      CHECK(moved > 0);
    else
      CHECK(moved == 0);  // widening BF16 is exact
    MESSAGE(fs::path(f).filename().string() << ": BF16 box error " << r.boxError << ", attribute " << r.attributeError);
  }
  CHECK_THROWS_AS(PVLSTM<double>::random([] {
                    ModelConfig c;
                    c.hiddenSize = 8;
                    c.horizon = 2;
                    c.weights = WeightsForm::Bf16;
                    return c;
                  }()),
                  Error);
}

TEST_CASE("int8 weights: within the documented bound, really quantized, and the same on every kernel") {
  for (const auto& f : fixtures()) {
    CAPTURE(f);
    LoadOptions o;
    o.weights = WeightsForm::Int8;
    const auto model = PVLSTM<float>::load(f, o);
    CHECK(model.config().weights == WeightsForm::Int8);
    const SelfTestResult r = model.checkSelfTest();
    CHECK(r.passed());
    const bool is2D = model.config().crossing();
    CHECK(r.boxError < (is2D ? 1.0 : 2e-2));
    CHECK(r.attributeError < (is2D ? 2e-2 : 1e-2));
    const SelfTest& st = *model.selfTest();
    const TrackBatch<float> in = st.observed.cast<float>();
    const Prediction<float> got = model.predict(in, st.observe, st.horizon);
    CHECK((got.boxes - PVLSTM<float>::load(f).predict(in, st.observe, st.horizon).boxes).cwiseAbs().maxCoeff() > 0);
    // Widened (avx2) and int8 products give the same numbers up to float rounding.
    if (model.kernel().int8Products) {
      o.kernel = Kernel::avx2;
      const Prediction<float> widened = PVLSTM<float>::load(f, o).predict(in, st.observe, st.horizon);
      CHECK((widened.boxes - got.boxes).cwiseAbs().maxCoeff() <= 1e-4 * std::max(1.0f, got.boxes.cwiseAbs().maxCoeff()));
    }
    MESSAGE(fs::path(f).filename().string() << ": int8 box error " << r.boxError << ", attribute " << r.attributeError);
  }
  ModelConfig c;
  c.hiddenSize = 8;
  c.horizon = 2;
  c.weights = WeightsForm::Int8;
  CHECK_THROWS_AS(PVLSTM<double>::random(c), Error);
  CHECK(PVLSTM<float>::random(c).config().weights == WeightsForm::Int8);
  // The one place two switches make a form (the command line's and Python's).
  CHECK_THROWS_WITH_AS(weightsFormOf(true, true, "--bf16 and --int8"),
                       doctest::Contains("--bf16 and --int8: give one reduced precision (BF16 and int8 exclude each other)"),
                       Error);
  CHECK(weightsFormOf(false, true, "") == WeightsForm::Int8);
  CHECK(weightsFormOf(true, false, "") == WeightsForm::Bf16);
  CHECK(weightsFormOf(false, false, "") == WeightsForm::Float);
  // A form cast from an integer out of range is refused, by the loader and by random().
  c.weights = static_cast<WeightsForm>(7);
  CHECK_THROWS_WITH_AS(PVLSTM<float>::random(c), doctest::Contains("WeightsForm(7): not a WeightsForm value"), Error);
  LoadOptions bad;
  bad.weights = static_cast<WeightsForm>(-1);
  CHECK_THROWS_WITH_AS(PVLSTM<float>::load(fixtures().front(), bad), doctest::Contains("WeightsForm(-1)"), Error);
}

TEST_CASE("BF16 and int8 models are checked against the self-test at load, within their sanity bounds") {
  // Boxes 0.3 m off, with a float tolerance (twice f32_error) that lets the float model
  // pass: only the reduced models' check can refuse the file.
  crafted::RawFile raw = crafted::RawFile::read(crafted::kFixture);
  nlohmann::json st = nlohmann::json::parse(raw.header["__metadata__"]["selftest"].get<std::string>());
  const std::function<void(nlohmann::json&)> shift = [&](nlohmann::json& j) {
    if (j.is_array())
      for (auto& e : j) shift(e);
    else
      j = j.get<double>() + 0.3;
  };
  shift(st["predicted"]);
  st["f32_error"] = 0.2;
  raw.header["__metadata__"]["selftest"] = st.dump();
  const crafted::TempFile off(raw.bytes());
  CHECK(PVLSTM<float>::load(off.path).checkSelfTest().passed());
  for (const bool int8 : {false, true}) {
    CAPTURE(int8);
    LoadOptions o;
    o.weights = int8 ? WeightsForm::Int8 : WeightsForm::Bf16;
    CHECK_THROWS_WITH_AS(PVLSTM<float>::load(off.path, o),
                         doctest::Contains((off.path + ": self-test FAILED with " + (int8 ? "int8" : "BF16") +
                                            " weights: the boxes differ from PyTorch's by 0.3").c_str()),
                         Error);
    o.verifySelfTest = false;
    CHECK(!PVLSTM<float>::load(off.path, o).checkSelfTest().passed());
    o.verifySelfTest = true;
    CHECK(PVLSTM<float>::load(crafted::kFixture, o).checkSelfTest().passed());
    CHECK_THROWS_WITH_AS(PVLSTM<double>::load(crafted::kFixture, o),
                         doctest::Contains((crafted::kFixture + ": " + (int8 ? "int8" : "BF16") +
                                            " weights need a float model (PVLSTM<float>, not double)").c_str()),
                         Error);
  }
}

TEST_CASE("two-thread workspaces give the one-thread results") {
  for (const char* name : {"/h96_o4p4_attr_last.safetensors", "/h100_o4p4_attr_feedback_plstm_used.safetensors",
                           "/h100_o15p60_last.safetensors"}) {
    const auto model = PVLSTM<float>::load(std::string(BBOXPRED_FIXTURE_DIR) + name);
    const SelfTest& st = *model.selfTest();
    for (Eigen::Index n : {1, 5, 40}) {
      CAPTURE(name);
      CAPTURE(n);
      TrackBatch<float> obs(6, n * st.observe);
      for (Eigen::Index j = 0; j < n; ++j)
        obs.middleCols(j * st.observe, st.observe) = st.observed.middleCols((j % st.count) * st.observe, st.observe).cast<float>();
      auto one = model.makeWorkspace(16, 1);
      auto two = model.makeWorkspace(16, 2);
      CHECK(two.threads() == 2);
      Prediction<float> a, b;
      model.predict(obs, st.observe, -1, one, a);
      for (int rep = 0; rep < 3; ++rep) model.predict(obs, st.observe, -1, two, b);
      CHECK(a.boxes == b.boxes);
      CHECK(a.attributes == b.attributes);
    }
  }
}

TEST_CASE("the shipped weights load, pass their PyTorch self-test and say how they were trained") {
  std::vector<std::string> files;
  for (const auto& e : fs::directory_iterator(std::string(BBOXPRED_SOURCE_DIR) + "/weights"))
    if (e.path().extension() == ".safetensors") files.push_back(e.path().string());
  REQUIRE(files.size() >= 2);
  for (const auto& f : files) {
    CAPTURE(f);
    const SafetensorsFile file(f);
    for (const char* key : {"task", "observe", "predict", "training"}) {
      CAPTURE(key);
      CHECK(!file.meta(key).empty());
    }
    // load() verifies the self-test and throws on a mismatch; a file without one
    // would pass that silently.
    const auto f32 = PVLSTM<float>::load(f);
    REQUIRE(f32.selfTest());
    CHECK(f32.checkSelfTest().passed());
    CHECK(PVLSTM<double>::load(f).checkSelfTest().passed());
    LoadOptions bf16;
    bf16.weights = WeightsForm::Bf16;
    CHECK(PVLSTM<float>::load(f, bf16).checkSelfTest().passed());
    LoadOptions int8;
    int8.weights = WeightsForm::Int8;
    CHECK(PVLSTM<float>::load(f, int8).checkSelfTest().passed());
  }
}
