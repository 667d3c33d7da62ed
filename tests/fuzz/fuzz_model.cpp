// bboxpred fuzzing — the bytes as a weights file loaded by PVLSTM<float> and
// PVLSTM<double>, then a small prediction with the loaded model (3D tracks in metres,
// or 2D tracks in pixels for a 2D file).
//
// Input layout: 2 option bytes, then the file.
//   byte 0: bits 0-1 task override (none, 3D_bounding_box, 3D_bounding_box-attribute,
//                    2D_bounding_box-intention)
//           bits 2-3 horizon override (none, 1, 3, or 3: none, and bit 6 asks for
//                    int8 weights rather than BF16)
//           bits 4-5 decoder override (none, last_velocity, feedback, or 3: no decoder
//                    override but a hardtanh limit of 0.5 px, the 2D task's)
//           bit 6    a reduced weights form, BF16 or int8 (above) (float model only; the double
//                    model always gets false)
//           bit 7    verifySelfTest = false (default true)
//   byte 1: bits 0-1 clamp override (none, true, false, or 3: no clamp override but an
//                    image size of 64 x 48 px, the 2D task's)
//           bits 2-3 observed boxes per pedestrian: 2 + (value % 3)
//           bit 4    a 2-thread workspace
//           bit 5    tracks at the clamp (+-100 m; 2D: the image's edges) instead of
//                    near the camera (2D: inside the image)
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
    case 3: c.options.task = bboxpred::Task::Box2DIntention; break;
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
    case 3: c.options.hardtanhLimit = 0.5; break;
    default: break;
  }
  const bool reduced = (a >> 6) & 1, int8 = ((a >> 2) & 3) == 3;
  c.options.weights = !reduced ? bboxpred::WeightsForm::Float : int8 ? bboxpred::WeightsForm::Int8 : bboxpred::WeightsForm::Bf16;
  c.options.verifySelfTest = !((a >> 7) & 1);
  switch (b & 3) {
    case 1: c.options.clamp = true; break;
    case 2: c.options.clamp = false; break;
    case 3: c.options.imageSize = bboxpred::ImageSize{64, 48}; break;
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

// 2 pedestrians of `observe` boxes: (x, y, z, w, h, d) in metres for a 3D model, (x, y,
// w, h) in pixels of `image` for a 2D one, walking out of it when nearClamp.
template <typename Scalar>
bboxpred::TrackBatch<Scalar> tracks2D(Eigen::Index observe, bool nearClamp, const bboxpred::ImageSize& image) {
  bboxpred::TrackBatch<Scalar> obs(4, 2 * observe);
  for (Eigen::Index n = 0; n < 2; ++n)
    for (Eigen::Index t = 0; t < observe; ++t) {
      const double x0 = nearClamp ? (n ? 1.0 : image.width - 1.0) : (n ? 0.25 : 0.75) * image.width;
      const double vx = nearClamp ? (n ? -3.0 : 3.0) : (n ? 0.0 : 2.5);
      const double y0 = nearClamp ? image.height - 0.5 : 0.6 * image.height;
      const double v[4] = {x0 + vx * double(t), y0 + 1.5 * double(t), 40.0 + double(n), 100.0 - 0.25 * double(t)};
      for (int d = 0; d < 4; ++d) obs(d, n * observe + t) = Scalar(v[d]);
    }
  return obs;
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
  if (!std::is_same<Scalar, float>::value) options.weights = bboxpred::WeightsForm::Float;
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
    const Eigen::Index dim = cfg.boxDim();
    if (dim != 4 && dim != 6) std::abort();
    const auto obs = dim == 4 ? tracks2D<Scalar>(c.observe, c.nearClamp, cfg.imageSize) : tracks<Scalar>(c.observe, c.nearClamp);
    model.predict(obs, c.observe, -1, ws, out);
    if (out.boxes.rows() != dim || out.boxes.cols() != 2 * cfg.horizon) std::abort();
    if (cfg.attribute() ? out.attributes.cols() != 2 * cfg.horizon : out.attributes.size() != 0) std::abort();
    if (cfg.crossing() ? out.crossing.rows() != 2 || out.crossing.cols() != 2 * cfg.horizon : out.crossing.size() != 0)
      std::abort();
    if (cfg.crossing()) {
      // Finite probabilities are probabilities; a finite 2D centre is in the image, and a
      // finite velocity within the hardtanh limit.
      for (Eigen::Index k = 0; k < out.crossing.cols(); ++k)
        if (out.crossing.col(k).allFinite() &&
            (out.crossing.col(k).minCoeff() < 0 || std::abs(double(out.crossing.col(k).sum()) - 1) > 1e-3))
          std::abort();
      for (Eigen::Index k = 0; k < out.boxes.cols(); ++k) {
        const double x = double(out.boxes(0, k)), y = double(out.boxes(1, k));
        if (cfg.clamp && std::isfinite(x) && (x < 0 || x > double(Scalar(cfg.imageSize.width)))) std::abort();
        if (cfg.clamp && std::isfinite(y) && (y < 0 || y > double(Scalar(cfg.imageSize.height)))) std::abort();
      }
      for (Eigen::Index n = 0; n < 2; ++n)
        for (Eigen::Index t = 1; t < cfg.horizon; ++t)
          for (Eigen::Index d = 2; d < 4; ++d) {  // w, h: never clamped, so their steps are the velocities
            const double step = double(out.boxes(d, n * cfg.horizon + t)) - double(out.boxes(d, n * cfg.horizon + t - 1));
            const double bound = cfg.hardtanhLimit * (1 + 1e-5) + 1e-3 * std::abs(double(out.boxes(d, n * cfg.horizon + t)));
            if (std::isfinite(step) && std::abs(step) > bound) std::abort();
          }
      for (Eigen::Index n = 0; n < 2; ++n) (void)out.intention(n, cfg.horizon);
    }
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
