// The library in a few lines: load a weights file, predict one pedestrian's future
// boxes, and score them, and constant velocity, against a known future.
//
//   predict_track [weights.safetensors]   (default: the shipped ETH/UCY model)
#include <bboxpred/baselines.hpp>
#include <bboxpred/error.hpp>
#include <bboxpred/metrics.hpp>
#include <bboxpred/pvlstm.hpp>

#include <cstdio>
#include <cstring>

int main(int argc, char** argv) {
  if (argc > 2 || (argc == 2 && argv[1][0] == '-')) {
    std::fprintf(stderr, "usage: predict_track [weights.safetensors]  (default, from the repository's root: "
                         "weights/pvlstm_ethucy_8x12.safetensors)\n");
    return argc == 2 && (!std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h")) ? 0 : 2;
  }
  try {
    // The file's self-test (PyTorch's output for a stored input) is checked while loading.
    const auto model = bboxpred::PVLSTM<float>::load(argc > 1 ? argv[1] : "weights/pvlstm_ethucy_8x12.safetensors");
    const Eigen::Index T = model.config().observe ? model.config().observe : 8, H = model.config().horizon;

    // One pedestrian walking forward and to the right at 1.2 m/s, seen at 2.5 frames/s,
    // who then slows down: columns (x, y, z, w, h, d), metres.
    bboxpred::TrackBatch<float> observed(6, T), truth(6, H);
    const auto walk = [](auto&& box, float s) { box << 0.6f * s, 1.6f, 8.0f + 0.8f * s, 0.6f, 1.7f, 0.5f; };
    for (Eigen::Index t = 0; t < T; ++t) walk(observed.col(t), 0.48f * float(t));
    for (Eigen::Index t = 0; t < H; ++t) walk(truth.col(t), 0.48f * float(T - 1) + 0.36f * float(t + 1));

    auto ws = model.makeWorkspace(1);  // once per thread: predict() then allocates nothing
    bboxpred::Prediction<float> out;
    model.predict(observed, T, H, ws, out);
    const auto cv = bboxpred::ConstantVelocity<float>().predict(observed, T, H);

    for (Eigen::Index t = 0; t < H; ++t)
      std::printf("step %2ld: x %6.2f  z %6.2f   (true x %6.2f  z %6.2f)\n", long(t), out.boxes(0, t), out.boxes(2, t),
                  truth(0, t), truth(2, t));
    const bboxpred::Metrics m = bboxpred::evaluate(out.boxes, truth, H), c = bboxpred::evaluate(cv.boxes, truth, H);
    std::printf("PV-LSTM:           ADE %.3f m  FDE %.3f m  AIOU %.3f\n", m.ade, m.fde, m.aiou);
    std::printf("constant velocity: ADE %.3f m  FDE %.3f m  AIOU %.3f\n", c.ade, c.fde, c.aiou);
    return 0;
  } catch (const bboxpred::Error& e) {  // the only exception the library throws
    std::fprintf(stderr, "predict_track: %s\n", e.what());
    return 1;
  }
}
