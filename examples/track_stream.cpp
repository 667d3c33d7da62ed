// A tracker's frames into bboxpred::Tracker: docs/cpp-api.md's streaming example, compiled.
// usage: track_stream [weights]   (default the shipped ETH/UCY model, fps 2.5)
#include <bboxpred/tracker.hpp>

#include <cstdio>
#include <memory>
#include <vector>

int main(int argc, char** argv) try {
  const char* path = argc > 1 ? argv[1] : "weights/pvlstm_ethucy_8x12.safetensors";
  auto model = std::make_shared<const bboxpred::PVLSTM<float>>(bboxpred::PVLSTM<float>::load(path));
  bboxpred::Tracker<float> tracker(model);  // time base: the file's 'fps'; TrackerOptions for the rest

  for (int frame = 0; frame < 30; ++frame) {  // your tracker's output, at any rate
    const double t = 0.13 * frame;            // seconds
    const std::vector<std::int64_t> ids = {7, 42};
    bboxpred::TrackBatch<float> boxes(6, 2);  // (x, y, z, w, h, d), m, one column per id
    boxes.col(0) << 1.2f * float(t), 0, 8, 0.6f, 1.7f, 0.7f;
    boxes.col(1) << -3, 0, 5 + 0.8f * float(t), 0.6f, 1.7f, 0.7f;

    const auto& f = tracker.update(t, ids, boxes);  // one model call for the complete tracks
    for (Eigen::Index i = 0; i < f.size(); ++i) {
      const auto last = f.boxes().col(i * f.horizon() + f.horizon() - 1);
      std::printf("t %.2f s: id %lld at %.2f s: x %.2f z %.2f\n", t, static_cast<long long>(f.id(i)),
                  f.futureTimestamp(f.horizon() - 1), last(0), last(2));
    }
  }
} catch (const bboxpred::Error& e) {
  std::fprintf(stderr, "track_stream: %s\n", e.what());
  return 1;
}
