// bboxpred bench: per-pedestrian latency of the model on this machine.
#include "cli.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <iostream>
#include <memory>
#include <thread>

namespace bboxpred::cli {
namespace {

using Clock = std::chrono::steady_clock;

// Observed boxes of `batch` pedestrians walking, `observe` each.
TrackBatch<float> walkers(const PVLSTM<float>& model, Eigen::Index batch, Eigen::Index observe) {
  const bool is2D = model.config().boxDim() == 4;
  TrackBatch<float> obs(model.config().boxDim(), batch * observe);
  for (Eigen::Index n = 0; n < batch; ++n)
    for (Eigen::Index t = 0; t < observe; ++t)
      if (is2D)  // pixels of a 1920 x 1080 frame: a 200 px tall pedestrian walking sideways at 30 fps
        obs.col(n * observe + t) << 300.0f + 50.0f * float(n % 7) + 5.0f * float(t), 600.0f + 0.5f * float(t), 80.0f, 200.0f;
      else
        obs.col(n * observe + t) << 0.1f * float(n % 7) + 0.3f * float(t), 1.5f, 10.0f + 0.05f * float(t), 0.6f, 1.7f, 0.7f;
  return obs;
}

// This machine's gate-product operations per second (flopsPerPedestrian), measured on
// short tracks (2 observed boxes, 1 predicted) in batches doubled up to `batch` until a
// call takes 10 ms: a bounded moment even at H = 4096, and no faster than the full
// batch runs.
double flopsPerSecond(const PVLSTM<float>& model, Eigen::Index batch) {
  for (Eigen::Index n = 1;; n = std::min(batch, 2 * n)) {
    const TrackBatch<float> obs = walkers(model, n, 2);
    auto ws = model.makeWorkspace(n);
    Prediction<float> out;
    const auto t0 = Clock::now();
    model.predict(obs, 2, 1, ws, out);
    const double took = std::chrono::duration<double>(Clock::now() - t0).count();
    if (took >= 0.01 || n == batch) return double(n) * model.flopsPerPedestrian(2, 1) / std::max(took, 1e-9);
  }
}

// Seconds per predict() of `batch` pedestrians on each of `threads` threads at once:
// the median over repetitions of about 0.2 s each, within `budget` seconds once the
// first call is made (`estimate`: that call's expected seconds; a call of more than
// 50 ms runs without a warm-up).
double secondsPerBatch(const PVLSTM<float>& model, Eigen::Index batch, Eigen::Index observe, std::size_t threads,
                       double budget, double estimate) {
  const Eigen::Index horizon = model.config().horizon;
  const TrackBatch<float> obs = walkers(model, batch, observe);
  std::vector<double> samples;
  const auto end = Clock::now() + std::chrono::duration<double>(budget);
  do {
    std::vector<double> took(threads);
    runThreads(threads, [&](std::size_t t) {
        auto ws = model.makeWorkspace(batch);
        Prediction<float> out;
        if (estimate < 0.05) model.predict(obs, observe, horizon, ws, out);  // warm-up, sizes `out`
        int reps = 0;
        const auto t0 = Clock::now();
        do {
          model.predict(obs, observe, horizon, ws, out);
          ++reps;
        } while (Clock::now() - t0 < std::chrono::milliseconds(200) && Clock::now() < end);
        took[t] = std::chrono::duration<double>(Clock::now() - t0).count() / reps;
      });
    samples.push_back(*std::max_element(took.begin(), took.end()));
  } while (Clock::now() < end);
  std::nth_element(samples.begin(), samples.begin() + samples.size() / 2, samples.end());
  return samples[samples.size() / 2];
}

}  // namespace

struct BenchArgs {
  ModelOptions model;
  long batch = 0;  // 0: 1, 8, 32, 64, 256
  long threads = 1, observe = 0, hidden = 512, seconds = 2;
  bool json = false;
};

// The model bench times: --weights', else a random one of the paper's setting;
// `source` names it.
PVLSTM<float> benchModel(const BenchArgs& a, const LoadOptions& options, std::string& source) {
  if (!a.model.weights.empty()) {
    source = a.model.weights;
    return loadModel<float>(a.model, options);
  }
  // The paper's nuScenes setting, with random weights; with --task
  // 2D_bounding_box-intention the 2D paper's JAAD setting (observe 16, predict 16,
  // its branch's feedback decoder, hardtanh 100 and 1920 x 1080 unless overridden).
  ModelConfig c;
  c.task = options.task.value_or(Task::Box3DAttribute);
  const bool is2D = c.task == Task::Box2DIntention;
  c.hiddenSize = a.hidden;
  c.observe = a.observe ? a.observe : is2D ? 16 : 4;
  c.horizon = options.horizon.value_or(is2D ? 16 : 4);
  if (!is2D && (options.hardtanhLimit || options.imageSize))
    throw UsageError(std::string(options.hardtanhLimit ? "--hardtanh-limit" : "--image-size") +
                     ": applies to the 2D task, and the random model is of the task " + taskName(c.task) +
                     " (--task 2D_bounding_box-intention)");
  if (is2D) {
    c.decoder = DecoderMode::Feedback;
    if (options.hardtanhLimit) c.hardtanhLimit = *options.hardtanhLimit;
    if (options.imageSize) c.imageSize = *options.imageSize;
  }
  c.weights = options.weights;
  c.kernel = options.kernel;
  c.inputFrame = options.inputFrame.value_or(InputFrame::Absolute);
  source = "random weights, H = " + std::to_string(c.hiddenSize);
  return PVLSTM<float>::random(c, 1);
}

// The seconds one call of each batch size takes, estimated from the machine's rate; a
// UsageError for a call over the budget (--seconds).
std::vector<double> callEstimates(const PVLSTM<float>& model, const std::vector<Eigen::Index>& batches,
                                  const BenchArgs& a, Eigen::Index observe) {
  const std::size_t threads = std::size_t(a.threads);
  const double budget = double(a.seconds), flops = model.flopsPerPedestrian(observe);
  const Eigen::Index horizon = model.config().horizon;
  std::vector<double> estimates;
  const double rate = flopsPerSecond(model, batches.back());
  for (const Eigen::Index b : batches) {
    // Threads beyond the cores share them.
    const double share = std::max(1.0, double(threads) / std::max(1u, std::thread::hardware_concurrency()));
    estimates.push_back(double(b) * flops / rate * share);
    if (estimates.back() > budget)
      throw UsageError("--batch " + std::to_string(b) + ", --observe " + std::to_string(observe) + " and horizon " +
                       std::to_string(horizon) + ": one call takes about " + fixed(estimates.back(), 1) +
                       " s on this machine, over --seconds " + std::to_string(a.seconds) +
                       " (raise --seconds, or lower --batch, --observe or --horizon)");
  }
  return estimates;
}

int bench(const BenchArgs& a) {
  const Limits limits;
  if (a.model.useDouble) throw UsageError("--double: bench times float models (float64 is in bench_pvlstm)");
  if (a.model.strict && a.model.weights.empty()) throw UsageError("--strict applies only to --weights");
  if (a.model.noSelfTest && a.model.weights.empty()) throw UsageError("--no-self-test applies only to --weights");
  const LoadOptions options = a.model.load();
  std::string source;
  const PVLSTM<float> model = benchModel(a, options, source);
  const Eigen::Index observe = a.observe ? a.observe : model.config().observe ? model.config().observe
                                                      : model.config().crossing() ? 16 : 4;
  // As predict and evaluate: another length than the file's warns, or --strict refuses it.
  ObserveCheck(model.config().observe, a.model.strict)(observe, "--observe");
  const std::size_t threads = std::size_t(a.threads);
  const double budget = double(a.seconds);
  std::vector<Eigen::Index> batches;
  if (a.batch) batches = {a.batch};
  else batches = {1, 8, 32, 64, 256};

  nlohmann::json results = nlohmann::json::array();
  const double flops = model.flopsPerPedestrian(observe);
  // The budget bounds the memory (workspaces, the observed boxes, each thread's output)
  // and the time: a single call longer than --seconds is refused before it runs.
  const Eigen::Index horizon = model.config().horizon;
  const double outRows = double(model.config().boxDim()) + (model.config().attribute() ? 3 : model.config().crossing() ? 2 : 0);
  for (const Eigen::Index b : batches)
    checkWorkspaces(model, long(b), long(threads), limits, outRows * double(b * horizon) * sizeof(float),
                    double(model.config().boxDim()) * double(b * observe) * sizeof(float),
                    ", --observe " + std::to_string(observe) + " and horizon " + std::to_string(horizon));
  const std::vector<double> estimates = callEstimates(model, batches, a, observe);
  if (!a.json)
    std::cout << "model: " << shown(source) << ", task " << taskName(model.config().task) << ", observe " << observe
              << ", horizon " << model.config().horizon << ", " << threads << " thread(s), " << describeWeights(model)
              << ", " << model.kernel().floatBits << "-bit vectors\n"
              << "batch  us/pedestrian  pedestrians/s  GFLOP/s\n";
  for (std::size_t i = 0; i < batches.size(); ++i) {
    const Eigen::Index b = batches[i];
    const double s = secondsPerBatch(model, b, observe, threads, budget, estimates[i]);
    const double usPerPed = 1e6 * s / double(b);
    const double pedsPerSec = double(b) * double(threads) / s;
    const double gflops = pedsPerSec * flops * 1e-9;
    if (a.json) {
      results.push_back({{"batch", b}, {"threads", threads}, {"us_per_pedestrian", usPerPed},
                         {"pedestrians_per_second", pedsPerSec}, {"gflops", gflops}});
    } else {
      std::printf("%5ld  %13.1f  %13.0f  %7.1f\n", long(b), usPerPed, pedsPerSec, gflops);
    }
  }
  if (a.json)
    std::cout << nlohmann::json{{"model", source}, {"hidden_size", model.config().hiddenSize}, {"observe", observe},
                                {"horizon", model.config().horizon}, {"task", taskName(model.config().task)}, {"bf16_weights", model.config().weights == WeightsForm::Bf16},
                                {"int8_weights", model.config().weights == WeightsForm::Int8}, {"int8_products", model.kernel().int8Products},
                                {"kernel", model.kernel().name}, {"vector_bits", model.kernel().floatBits},
                                {"flops_per_pedestrian", flops}, {"results", results}}
                     .dump(2, ' ', false, nlohmann::json::error_handler_t::replace)
              << "\n";
  return 0;
}

Command addBench(CLI::App& top) {
  const auto a = std::make_shared<BenchArgs>();
  CLI::App* app = addCommand(
      top, "bench", "per-pedestrian latency of the model on this machine",
      "The median over repetitions of predict() on a batch, in microseconds per pedestrian. Without --weights: "
      "random weights, H = 512, observe 4, predict 4, attribute head (the paper's nuScenes setting); with --task "
      "2D_bounding_box-intention: observe 16, predict 16, crossing head, hardtanh velocities fed back (the JAAD "
      "setting). "
      "docs/benchmarks.md compares it with PyTorch.");
  a->model.declare(*app, false);
  const Limits limits;
  addCount(*app, "--batch", a->batch, "pedestrians per call (default: 1, 8, 32, 64 and 256 in turn)",
           long(limits.maxBatch), "Limits::maxBatch");
  addCount(*app, "--threads", a->threads, "threads calling the model at once, each on its own workspace",
           long(limits.maxThreads), "Limits::maxThreads")
      ->capture_default_str();
  addCount(*app, "--observe", a->observe, "observed boxes per pedestrian (default: the file's, else 4)",
           long(limits.maxSteps), "Limits::maxSteps", 2);
  addCount(*app, "--hidden", a->hidden, "hidden size of the random model", long(limits.maxHiddenSize),
           "Limits::maxHiddenSize")
      ->capture_default_str()
      ->excludes("--weights");
  addCount(*app, "--seconds", a->seconds, "time budget per batch size", 3600)->capture_default_str();
  app->add_flag("--json", a->json, "one JSON object on stdout (with the kernel and its vector width)");
  return {app, [a] { return bench(*a); }};
}

}  // namespace bboxpred::cli
