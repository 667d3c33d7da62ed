// bboxpred fuzzing — the bytes as a weights file loaded by PVLSTM<float> and
// PVLSTM<double>, then a small prediction with the loaded model.
//
// Input layout: 2 option bytes, then the file.
//   byte 0: bits 0-1 task override (none, 3D_bounding_box, 3D_bounding_box-attribute, none)
//           bits 2-3 horizon override (none, 1, 3, none)
//           bits 4-5 decoder override (none, last_velocity, feedback, none)
//           bit 6    bf16Weights (float model only; the double model always gets false)
//           bit 7    verifySelfTest = false (default true)
//   byte 1: bits 0-1 clamp override (none, true, false, none)
//           bits 2-3 observed boxes per pedestrian: 2 + (value % 3)
//           bit 4    a 2-thread workspace
//           bit 5    tracks at the +-100 m clamp instead of near the camera
//           bit 6    also run the file's self-test through checkSelfTest()
//           bit 7    tight LoadOptions::limits (hidden size 3, 3 steps, batch 2, 4 KiB
//                    header), when the headers have bboxpred/limits.hpp
// tools/make_fuzz_corpus.py writes seeds in this layout.
//
// Only bboxpred::Error is caught: whatever the file holds, the library promises no
// other exception, crash or undefined behaviour.

#include <bboxpred/pvlstm.hpp>

#include "fuzz_common.hpp"

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <string>

#if __has_include(<bboxpred/limits.hpp>)
#define BBOXPRED_FUZZ_LIMITS 1
#else
#define BBOXPRED_FUZZ_LIMITS 0
#endif

namespace {

struct Choice {
  bboxpred::LoadOptions options;
  Eigen::Index observe = 2;
  int threads = 1;
  bool nearClamp = false;
  bool selfTest = false;
};

Choice choose(std::uint8_t a, std::uint8_t b) {
  Choice c;
  switch (a & 3) {
    case 1: c.options.task = bboxpred::Task::Box3D; break;
    case 2: c.options.task = bboxpred::Task::Box3DAttribute; break;
    default: break;
  }
  switch ((a >> 2) & 3) {
    case 1: c.options.horizon = 1; break;
    case 2: c.options.horizon = 3; break;
    default: break;
  }
  switch ((a >> 4) & 3) {
    case 1: c.options.decoder = bboxpred::DecoderMode::LastVelocity; break;
    case 2: c.options.decoder = bboxpred::DecoderMode::Feedback; break;
    default: break;
  }
  c.options.bf16Weights = (a >> 6) & 1;
  c.options.verifySelfTest = !((a >> 7) & 1);
  switch (b & 3) {
    case 1: c.options.clamp = true; break;
    case 2: c.options.clamp = false; break;
    default: break;
  }
  c.observe = 2 + ((b >> 2) & 3) % 3;
  c.threads = (b >> 4) & 1 ? 2 : 1;
  c.nearClamp = (b >> 5) & 1;
  c.selfTest = (b >> 6) & 1;
#if BBOXPRED_FUZZ_LIMITS
  if ((b >> 7) & 1) {
    c.options.limits.maxHiddenSize = 3;
    c.options.limits.maxSteps = 3;
    c.options.limits.maxBatch = 2;
    c.options.limits.maxHeaderBytes = 4096;
  }
#endif
  return c;
}

template <typename Scalar>
bboxpred::TrackBatch<Scalar> tracks(Eigen::Index observe, bool nearClamp) {
  bboxpred::TrackBatch<Scalar> obs(6, 2 * observe);
  for (Eigen::Index n = 0; n < 2; ++n)
    for (Eigen::Index t = 0; t < observe; ++t) {
      const double x0 = nearClamp ? (n ? -99.5 : 99.5) : (n ? -3.0 : 1.0);
      const double vx = nearClamp ? (n ? -0.6 : 0.6) : (n ? 0.0 : 0.6);
      const double vz = n ? -0.6 : 0.1;
      const double v[6] = {x0 + vx * double(t), 1.5 - 0.5 * double(n), 10.0 + 10.0 * double(n) + vz * double(t),
                           0.6, 1.7, 0.7};
      for (int d = 0; d < 6; ++d) obs(d, n * observe + t) = Scalar(v[d]);
    }
  return obs;
}

template <typename Scalar>
void run(const std::string& path, const Choice& c) {
  bboxpred::LoadOptions options = c.options;
  if (!std::is_same<Scalar, float>::value) options.bf16Weights = false;
  try {
    const auto model = bboxpred::PVLSTM<Scalar>::load(path, options);
    const bboxpred::ModelConfig& cfg = model.config();
    if (cfg.hiddenSize <= 0 || cfg.horizon <= 0) std::abort();
    bboxpred_fuzz::say(std::string(sizeof(Scalar) == 4 ? "float" : "double") + " model loaded: hidden " +
                       std::to_string(cfg.hiddenSize) + ", horizon " + std::to_string(cfg.horizon) +
                       (model.selfTest() ? ", self-test present" : ""));
    if (c.selfTest && model.selfTest()) {
      const bboxpred::SelfTestResult r = model.checkSelfTest();
      bboxpred_fuzz::say(std::string("checkSelfTest: ") + (r.passed() ? "passed" : "failed"));
    }
    auto ws = model.makeWorkspace(2, c.threads);
    bboxpred::Prediction<Scalar> out;
    const auto obs = tracks<Scalar>(c.observe, c.nearClamp);
    model.predict(obs, c.observe, -1, ws, out);
    if (out.boxes.rows() != 6 || out.boxes.cols() != 2 * cfg.horizon) std::abort();
    if (cfg.attribute() ? out.attributes.cols() != 2 * cfg.horizon : out.attributes.size() != 0) std::abort();
    // Twice: the second call reuses `out` and the workspace, as a caller's loop does.
    model.predict(obs, c.observe, 1, ws, out);
    if (out.boxes.cols() != 2) std::abort();
  } catch (const bboxpred::Error& x) {
    bboxpred_fuzz::note(sizeof(Scalar) == 4 ? "PVLSTM<float>" : "PVLSTM<double>", x);
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  bboxpred_fuzz::Bytes in{data, size};
  const std::uint8_t a = in.take(), b = in.take();
  const Choice c = choose(a, b);
  const std::string& path = bboxpred_fuzz::ScratchFile::instance().write(in.data, in.size);
  run<float>(path, c);
  run<double>(path, c);
  return 0;
}
