// The streaming Tracker on a real scene, frame by frame, beside predict() on the same
// active sets in the same run (scripts/bench.sh -> docs/benchmarks.md).
//
// BBOXPRED_REPLAY_DETECTIONS: a detections CSV (tools/ethucy_to_detections.py); without
// it the benchmark reports an error and runs nothing. BBOXPRED_REPLAY_WEIGHTS: the model
// (default the shipped ETH/UCY file). Each iteration replays the whole scene with a new
// Tracker: per frame, update() is timed, then predict() on the histories the frame
// predicted from (TrackerFrame::observed()), with its own workspace. The manual time is
// update()'s alone. Counters, over every frame of every iteration with a prediction:
//   update_p50_us, update_p99_us, predict_p50_us, predict_p99_us;
//   bookkeeping_p50: the median of (update - predict) / predict per frame;
//   ratio_p99: the 99th percentile of update / predict per frame;
//   frames_per_s: frames replayed per second of update(), beside stream_rate_hz, the
//   scene's own rate.
#include <bboxpred/detections_csv.hpp>
#include <bboxpred/tracker.hpp>

#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <memory>
#include <string>
#include <vector>

namespace {

using namespace bboxpred;

struct Scene {
  std::vector<DetectionFrame<float>> frames;
  std::vector<std::vector<std::int64_t>> ids;
};

Scene readScene(const std::string& path, Eigen::Index dim) {
  CsvReader in(path);
  DetectionsReader<float> reader(in, dim, 4096);
  Scene s;
  std::unordered_map<std::string, std::int64_t> numbers;
  for (DetectionFrame<float> f; reader.next(f);) {
    s.ids.emplace_back();
    for (const auto& id : f.ids) s.ids.back().push_back(numbers.emplace(id, std::int64_t(numbers.size())).first->second);
    f.boxes.conservativeResize(dim, f.size());
    s.frames.push_back(f);
  }
  return s;
}

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, std::size_t(p * double(v.size())))];
}

double seconds(std::chrono::steady_clock::time_point a, std::chrono::steady_clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

void replayScene(benchmark::State& state) {
  const char* det = std::getenv("BBOXPRED_REPLAY_DETECTIONS");
  if (!det) return state.SkipWithError("BBOXPRED_REPLAY_DETECTIONS (a detections CSV) is not set");
  const char* w = std::getenv("BBOXPRED_REPLAY_WEIGHTS");
  const std::string weights = w ? w : BBOXPRED_SOURCE_DIR "/weights/pvlstm_ethucy_8x12.safetensors";
  const auto model = std::make_shared<const PVLSTM<float>>(PVLSTM<float>::load(weights));
  const Scene scene = readScene(det, model->config().boxDim());
  TrackerOptions options;
  options.capacity = 1024;
  auto ws = model->makeWorkspace(options.capacity);
  Prediction<float> out;
  std::vector<double> update, predict, bookkeeping, ratio;
  double updateTotal = 0;
  for (auto _ : state) {
    Tracker<float> tracker(model, options);
    double iteration = 0;
    for (std::size_t i = 0; i < scene.frames.size(); ++i) {
      const auto& d = scene.frames[i];
      const auto t0 = std::chrono::steady_clock::now();
      const auto& f = tracker.update(d.timestamp, scene.ids[i], d.boxes);
      const auto t1 = std::chrono::steady_clock::now();
      iteration += seconds(t0, t1);
      if (f.size() == 0) continue;
      const auto t2 = std::chrono::steady_clock::now();
      model->predict(f.observed(), tracker.observe(), tracker.horizon(), ws, out);
      const auto t3 = std::chrono::steady_clock::now();
      benchmark::DoNotOptimize(out.boxes.data());
      update.push_back(seconds(t0, t1));
      predict.push_back(seconds(t2, t3));
      bookkeeping.push_back((update.back() - predict.back()) / predict.back());
      ratio.push_back(update.back() / predict.back());
    }
    state.SetIterationTime(iteration);
    updateTotal += iteration;
  }
  const double span = scene.frames.back().timestamp - scene.frames.front().timestamp;
  state.counters["frames"] = double(scene.frames.size());
  state.counters["update_p50_us"] = 1e6 * percentile(update, 0.5);
  state.counters["update_p99_us"] = 1e6 * percentile(update, 0.99);
  state.counters["predict_p50_us"] = 1e6 * percentile(predict, 0.5);
  state.counters["predict_p99_us"] = 1e6 * percentile(predict, 0.99);
  state.counters["bookkeeping_p50"] = percentile(bookkeeping, 0.5);
  state.counters["ratio_p99"] = percentile(ratio, 0.99);
  state.counters["frames_per_s"] = double(scene.frames.size()) * double(state.iterations()) / updateTotal;
  state.counters["stream_rate_hz"] = span > 0 ? double(scene.frames.size() - 1) / span : 0;
}

BENCHMARK(replayScene)->Name("replay/scene")->UseManualTime()->Unit(benchmark::kMillisecond)->Iterations(3);

}  // namespace
