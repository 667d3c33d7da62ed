// bboxpred bench: per-pedestrian latency of the model on this machine.
#include "cli.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <iostream>
#include <thread>

namespace bboxpred::cli {
namespace {

using Clock = std::chrono::steady_clock;

// Seconds per predict() of `batch` pedestrians on each of `threads` threads at once:
// the median over repetitions of about 0.2 s each.
double secondsPerBatch(const PVLSTM<float>& model, Eigen::Index batch, Eigen::Index observe, std::size_t threads,
                       double budget) {
  const Eigen::Index horizon = model.config().horizon;
  TrackBatch<float> obs(6, batch * observe);
  for (Eigen::Index n = 0; n < batch; ++n)
    for (Eigen::Index t = 0; t < observe; ++t)
      obs.col(n * observe + t) << 0.1f * float(n % 7) + 0.3f * float(t), 1.5f, 10.0f + 0.05f * float(t), 0.6f, 1.7f, 0.7f;
  std::vector<double> samples;
  const auto end = Clock::now() + std::chrono::duration<double>(budget);
  do {
    std::vector<double> took(threads);
    runThreads(threads, [&](std::size_t t) {
        auto ws = model.makeWorkspace(batch);
        Prediction<float> out;
        model.predict(obs, observe, horizon, ws, out);  // warm-up, sizes `out`
        int reps = 0;
        const auto t0 = Clock::now();
        do {
          model.predict(obs, observe, horizon, ws, out);
          ++reps;
        } while (Clock::now() - t0 < std::chrono::milliseconds(200));
        took[t] = std::chrono::duration<double>(Clock::now() - t0).count() / reps;
      });
    samples.push_back(*std::max_element(took.begin(), took.end()));
  } while (Clock::now() < end || samples.size() < 3);
  std::nth_element(samples.begin(), samples.begin() + samples.size() / 2, samples.end());
  return samples[samples.size() / 2];
}

}  // namespace

int runBench(int argc, char** argv) {
  const Args a(argc, argv, {"--weights", "--batch", "--threads", "--observe", "--horizon", "--hidden", "--seconds", "--task",
                "--kernel"},
               {"--json", "--bf16"});
  const Limits limits;
  std::string source;
  const PVLSTM<float> model = [&] {
    if (const auto w = a.get("--weights")) {
      source = *w;
      return PVLSTM<float>::load(*w, loadOptions(a));
    }
    // The paper's nuScenes setting, with random weights.
    ModelConfig c;
    c.task = Task::Box3DAttribute;
    if (a.get("--task")) c.task = *loadOptions(a).task;
    c.hiddenSize = a.positive("--hidden", 512, long(limits.maxHiddenSize));
    c.observe = a.positive("--observe", 4, long(limits.maxSteps));
    c.horizon = a.positive("--horizon", 4, long(limits.maxSteps));
    c.bf16Weights = a.flag("--bf16");
    c.kernel = loadOptions(a).kernel;
    source = "random weights, H = " + std::to_string(c.hiddenSize);
    return PVLSTM<float>::random(c, 1);
  }();
  const Eigen::Index observe =
      a.positive("--observe", model.config().observe ? model.config().observe : 4, long(limits.maxSteps));
  const std::size_t threads = std::size_t(a.positive("--threads", 1, limits.maxThreads));
  const double budget = double(a.positive("--seconds", 2, 3600));
  std::vector<Eigen::Index> batches;
  if (a.get("--batch")) batches = {a.positive("--batch", 1, long(limits.maxBatch))};
  else batches = {1, 8, 32, 64, 256};

  nlohmann::json results = nlohmann::json::array();
  const double flops = model.flopsPerPedestrian(observe);
  if (!a.flag("--json"))
    std::cout << "model: " << source << ", task " << taskName(model.config().task) << ", observe " << observe
              << ", horizon " << model.config().horizon << ", " << threads << " thread(s)"
              << (model.config().bf16Weights ? ", BF16 weights" : "") << ", kernel " << model.kernel().name << " ("
              << model.kernel().floatBits << "-bit)\n"
              << "batch  us/pedestrian  pedestrians/s  GFLOP/s\n";
  for (const Eigen::Index b : batches)
    if (double(threads) * model.workspaceBytes(b) > double(limits.maxWorkspaceBytes))
      throw UsageError("--batch " + std::to_string(b) + " with --threads " + std::to_string(threads) +
                       " needs more workspace memory than the limit of " +
                       std::to_string(limits.maxWorkspaceBytes >> 20) + " MiB");
  for (const Eigen::Index b : batches) {
    const double s = secondsPerBatch(model, b, observe, threads, budget);
    const double usPerPed = 1e6 * s / double(b);
    const double pedsPerSec = double(b) * double(threads) / s;
    const double gflops = pedsPerSec * flops * 1e-9;
    if (a.flag("--json")) {
      results.push_back({{"batch", b}, {"threads", threads}, {"us_per_pedestrian", usPerPed},
                         {"pedestrians_per_second", pedsPerSec}, {"gflops", gflops}});
    } else {
      std::printf("%5ld  %13.1f  %13.0f  %7.1f\n", long(b), usPerPed, pedsPerSec, gflops);
    }
  }
  if (a.flag("--json"))
    std::cout << nlohmann::json{{"model", source}, {"hidden_size", model.config().hiddenSize}, {"observe", observe},
                                {"horizon", model.config().horizon}, {"task", taskName(model.config().task)}, {"bf16_weights", model.config().bf16Weights},
                                {"kernel", model.kernel().name}, {"vector_bits", model.kernel().floatBits},
                                {"flops_per_pedestrian", flops}, {"results", results}}
                     .dump(2, ' ', false, nlohmann::json::error_handler_t::replace)
              << "\n";
  return 0;
}

}  // namespace bboxpred::cli
