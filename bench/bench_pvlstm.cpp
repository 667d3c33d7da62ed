// bboxpred benchmarks: per-pedestrian latency, GFLOP/s and fraction of peak of the
// PV-LSTM forward pass, plus the FMA-throughput micro-kernel that defines "peak".
//
// Environment:
//   BBOXPRED_BENCH_DATA    directory written by `tools/bench_torch.py make-data`:
//                          pvlstm_h<H>.safetensors (3D), pvlstm2d_h512.safetensors (2D)
//                          and inputs.safetensors, the same weights and tracks
//                          tools/bench_torch.py times PyTorch on.
//                          Unset: PVLSTM::random() weights and generated tracks.
//   BBOXPRED_PEAK_GFLOPS   one core's float peak in GFLOP/s (the double peak is taken
//                          as half, packets holding half as many doubles; override it
//                          with BBOXPRED_PEAK_GFLOPS_F64). Unset: measured once by the
//                          FMA micro-kernel below.
//
// Rows: pvlstm/<f32|f64|bf16|i8>/H<size>[dyn]/<shape>[/ws2]/batch:N[/threads:2]. Shapes:
// o4p4_attr and o15p60 are 3D (6-wide boxes in metres), o16p16_cross the public code's
// 2D task on JAAD (4-wide boxes in pixels, hardtanh velocities fed back, the crossing
// head). bf16 and i8 are
// the float model with LoadOptions::weights; ws2 is one predict() call on a
// workspace with a helper thread (makeWorkspace(batch, 2)); threads:2 is two
// independent batches at once, one per Google Benchmark thread.
//
// Counters: us_per_ped is wall time divided by the pedestrians processed by all
// threads (for ws2: wall time per call / batch); GFLOP/s counts flopsPerPedestrian()
// (the LSTM gate products) over all threads; pct_peak divides that by the cores in
// use (Google Benchmark threads x workspace threads) x the per-core peak. The
// console shows rate counters with a "/s" suffix and inverted ones with an SI prefix
// and "s" (us_per_ped=1.25ks is 1250 us); the JSON output holds the plain numbers.
#include <bboxpred/pvlstm.hpp>

#include <benchmark/benchmark.h>

#include <Eigen/Core>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>
#include <type_traits>
#include <vector>

namespace {

using bboxpred::Prediction;
using bboxpred::PVLSTM;
using bboxpred::TrackBatch;
using Eigen::Index;

// ---------------------------------------------------------------------------------
// Peak: a register-blocked loop of independent FMAs on Eigen packets.

// More independent accumulators than FMA latency x FMA ports (4 x 2 on current x86
// cores), so that the loop is bound by FMA throughput rather than latency.
constexpr int kFmaChains = 16;

// a*x + b with |a| < 1 converges, so the values stay normal (no denormal slowdown,
// no overflow). The DoNotOptimize inside makes the function impure: otherwise GCC
// proves it const and hoists the call out of the timing loop.
template <typename Scalar>
EIGEN_DONT_INLINE Scalar fmaRounds(std::int64_t rounds) {
  using namespace Eigen::internal;
  using Packet = typename packet_traits<Scalar>::type;
  Packet acc[kFmaChains];
  for (int i = 0; i < kFmaChains; ++i) acc[i] = pset1<Packet>(Scalar(0.01) * Scalar(i));
  const Packet a = pset1<Packet>(Scalar(0.999)), b = pset1<Packet>(Scalar(0.001));
  for (std::int64_t r = 0; r < rounds; ++r)
    for (int i = 0; i < kFmaChains; ++i) acc[i] = pmadd(acc[i], a, b);
  for (int i = 1; i < kFmaChains; ++i) acc[0] = padd(acc[0], acc[i]);
  // Every lane is stored and summed, so none of the work is dead. (Not predux():
  // GCC 12 warns about its own AVX-512 extract intrinsics there.)
  alignas(64) Scalar lanes[packet_traits<Scalar>::size];
  pstore(lanes, acc[0]);
  Scalar sum = 0;
  for (const Scalar x : lanes) sum += x;
  benchmark::DoNotOptimize(sum);
  return sum;
}

#if BBOXPRED_X86_DISPATCH
// The same loop on the registers of the run-time kernel that float models use, so that
// a build without -march=native (SSE2 packets) measures the peak of the code it runs.
// The body is a macro because each copy must be compiled under its own target.
#define BBOXPRED_FMA_ROUNDS(Ops, N)                                                   \
  Ops::V acc[N];                                                                     \
  for (int i = 0; i < N; ++i) acc[i] = Ops::set1(0.01f * float(i));                \
  const Ops::V a = Ops::set1(0.999f), b = Ops::set1(0.001f);                          \
  for (std::int64_t r = 0; r < rounds; ++r)                                          \
    for (int i = 0; i < N; ++i) acc[i] = Ops::fma(acc[i], a, b);                    \
  for (int i = 1; i < N; ++i) acc[0] = Ops::add(acc[0], acc[i]);                    \
  alignas(64) float lanes[Ops::lanes];                                               \
  Ops::store(lanes, acc[0]);                                                         \
  float sum = 0;                                                                     \
  for (const float x : lanes) sum += x;                                              \
  benchmark::DoNotOptimize(sum);                                                     \
  return sum;
// AVX2 has 16 registers: 12 chains leave room for the two constants and still cover
// FMA latency x ports. Its flops are counted per chain, so fewer chains are fair.
constexpr int kFmaChainsAvx2 = 12;
BBOXPRED_TARGET_AVX2 EIGEN_DONT_INLINE float fmaRoundsAvx2(std::int64_t rounds) {
  BBOXPRED_FMA_ROUNDS(bboxpred::detail::x86::Avx2Ops, kFmaChainsAvx2)
}
BBOXPRED_TARGET_AVX512 EIGEN_DONT_INLINE float fmaRoundsAvx512(std::int64_t rounds) {
  BBOXPRED_FMA_ROUNDS(bboxpred::detail::x86::Avx512Ops, kFmaChains)
}
#undef BBOXPRED_FMA_ROUNDS
#endif

/// The kernel float models get by default; a bad BBOXPRED_KERNEL ends the program.
bboxpred::KernelInfo defaultKernel() {
  try {
    return bboxpred::kernelInfo();
  } catch (const bboxpred::Error& e) {
    std::fprintf(stderr, "bench_pvlstm: %s\n", e.what());
    std::exit(2);
  }
}

/// fmaRounds() on the registers of the kernel a Scalar model gets by default (double
/// models run the baseline); sets the flops of one round.
template <typename Scalar>
Scalar kernelFmaRounds(std::int64_t rounds, double& flopsPerRound) {
#if BBOXPRED_X86_DISPATCH
  if constexpr (std::is_same_v<Scalar, float>) {
    const bboxpred::Kernel k = defaultKernel().kernel;
    if (k == bboxpred::Kernel::avx2) {
      flopsPerRound = 2.0 * kFmaChainsAvx2 * 8;
      return fmaRoundsAvx2(rounds);
    }
    if (k == bboxpred::Kernel::avx512 || k == bboxpred::Kernel::avx512bf16) {
      flopsPerRound = 2.0 * kFmaChains * 16;
      return fmaRoundsAvx512(rounds);
    }
  }
#endif
  flopsPerRound = 2.0 * kFmaChains * Eigen::internal::packet_traits<Scalar>::size;
  return fmaRounds<Scalar>(rounds);
}

// Enough rounds for a few milliseconds: long against timer resolution and loop
// set-up, short enough that a sample rarely straddles a preemption.
constexpr std::int64_t kPeakRounds = std::int64_t(1) << 18;

template <typename Scalar>
double measurePeakGflops() {
  using Clock = std::chrono::steady_clock;
  double best = 0;
  const auto end = Clock::now() + std::chrono::milliseconds(300);
  int samples = 0;
  // The best sample: interference only ever slows the kernel down.
  while (Clock::now() < end || samples < 5) {
    const auto t0 = Clock::now();
    double flops = 0;
    benchmark::DoNotOptimize(kernelFmaRounds<Scalar>(kPeakRounds, flops));
    const double s = std::chrono::duration<double>(Clock::now() - t0).count();
    best = std::max(best, flops * double(kPeakRounds) / s * 1e-9);
    ++samples;
  }
  return best;
}

double envDouble(const char* name) {
  const char* v = std::getenv(name);
  if (!v || !*v) return 0;
  char* end = nullptr;
  const double x = std::strtod(v, &end);
  if (*end || !(x > 0)) throw bboxpred::Error(std::string(name) + " = '" + v + "' is not a positive number");
  return x;
}

/// One core's peak GFLOP/s for Scalar: from the environment, else measured once.
template <typename Scalar>
double peakGflops() {
  static const double peak = [] {
    constexpr bool isDouble = std::is_same_v<Scalar, double>;
    if (const double p = envDouble(isDouble ? "BBOXPRED_PEAK_GFLOPS_F64" : "BBOXPRED_PEAK_GFLOPS")) return p;
    if (isDouble)
      if (const double p = envDouble("BBOXPRED_PEAK_GFLOPS")) return p / 2;
    return measurePeakGflops<Scalar>();
  }();
  return peak;
}

template <typename Scalar>
void BM_PeakFma(benchmark::State& state) {
  double flops = 0;
  for (auto _ : state) benchmark::DoNotOptimize(kernelFmaRounds<Scalar>(kPeakRounds, flops));
  state.counters["GFLOP/s"] = benchmark::Counter(flops * double(kPeakRounds) * 1e-9,
                                                 benchmark::Counter::kIsIterationInvariantRate |
                                                     benchmark::Counter::kAvgThreads);
}

#if BBOXPRED_X86_KERNELS
// The rooflines of the reduced-precision kernels: 24 independent chains (their register
// tile) of vpdpbusd (64 int8 multiply-adds each) or vdpbf16ps (32 BF16 multiply-adds
// into 16 floats). A multiply-add counts as 2 operations, as GFLOP/s does. Named
// registers in one asm statement: an array of accumulators would live in memory.
#define BBOXPRED_DOT12(op)                                                                   \
  op " %12, %13, %0\n\t" op " %12, %13, %1\n\t" op " %12, %13, %2\n\t" op " %12, %13, %3\n\t"   \
  op " %12, %13, %4\n\t" op " %12, %13, %5\n\t" op " %12, %13, %6\n\t" op " %12, %13, %7\n\t"   \
  op " %12, %13, %8\n\t" op " %12, %13, %9\n\t" op " %12, %13, %10\n\t" op " %12, %13, %11"
#define BBOXPRED_DOT_ROUNDS(name, target, op)                                                                   \
  target __attribute__((noinline)) std::int32_t name(long rounds) {                                             \
    __m512i a0 = _mm512_set1_epi32(0), a1 = a0, a2 = a0, a3 = a0, a4 = a0, a5 = a0, a6 = a0, a7 = a0, a8 = a0, \
            a9 = a0, a10 = a0, a11 = a0, b0 = a0, b1 = a0, b2 = a0, b3 = a0, b4 = a0, b5 = a0, b6 = a0,         \
            b7 = a0, b8 = a0, b9 = a0, b10 = a0, b11 = a0;                                                     \
    const __m512i x = _mm512_set1_epi8(3), w = _mm512_set1_epi8(-2);                                            \
    for (long r = 0; r < rounds; ++r) {                                                                         \
      __asm__ volatile(BBOXPRED_DOT12(op)                                                                       \
                       : "+v"(a0), "+v"(a1), "+v"(a2), "+v"(a3), "+v"(a4), "+v"(a5), "+v"(a6), "+v"(a7),       \
                         "+v"(a8), "+v"(a9), "+v"(a10), "+v"(a11)                                               \
                       : "v"(w), "v"(x));                                                                       \
      __asm__ volatile(BBOXPRED_DOT12(op)                                                                       \
                       : "+v"(b0), "+v"(b1), "+v"(b2), "+v"(b3), "+v"(b4), "+v"(b5), "+v"(b6), "+v"(b7),       \
                         "+v"(b8), "+v"(b9), "+v"(b10), "+v"(b11)                                               \
                       : "v"(w), "v"(x));                                                                       \
    }                                                                                                           \
    for (const __m512i v : {a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, a11, b0, b1, b2, b3, b4, b5, b6, b7, b8,  \
                            b9, b10, b11})                                                                      \
      a0 = _mm512_xor_si512(a0, v);                                                                             \
    return _mm512_reduce_add_epi32(a0);                                                                         \
  }
BBOXPRED_DOT_ROUNDS(vnniRounds, BBOXPRED_TARGET_AVX512VNNI, "vpdpbusd")
BBOXPRED_DOT_ROUNDS(bf16Rounds, BBOXPRED_TARGET_AVX512BF16, "vdpbf16ps")
#undef BBOXPRED_DOT_ROUNDS
#undef BBOXPRED_DOT12

// multiplyAdds: per instruction; `rounds` runs 24 instructions per round.
template <std::int32_t (*Rounds)(long), int MultiplyAdds>
void BM_PeakDot(benchmark::State& state, bool supported, const char* missing) {
  if (!supported) {
    state.SkipWithError(missing);
    return;
  }
  for (auto _ : state) benchmark::DoNotOptimize(Rounds(kPeakRounds));
  state.counters["GOP/s"] = benchmark::Counter(double(kPeakRounds) * 24 * MultiplyAdds * 2 * 1e-9,
                                               benchmark::Counter::kIsIterationInvariantRate |
                                                   benchmark::Counter::kAvgThreads);
}
#endif

// ---------------------------------------------------------------------------------
// Streaming read: at batch 1 every weight is used once per step, so the forward pass
// can be no faster than reading its weights (`PVLSTM::flopsPerPedestrian` / 2 floats
// per call, 64 MB at H = 512). This reads a buffer of the same kind (a huge-page
// offered PackedBuffer) of `MiB` with independent accumulators, over and over.
void BM_StreamRead(benchmark::State& state) {
  using namespace Eigen::internal;
  using Packet = packet_traits<float>::type;
  constexpr int P = packet_traits<float>::size, Acc = 8;
  const std::size_t n = std::size_t(state.range(0)) << 18;  // MiB -> floats
  bboxpred::detail::PackedBuffer<float> buf(n);
  for (std::size_t i = 0; i < n; ++i) buf[i] = float(i % 7) * 1e-3f;
  for (auto _ : state) {
    Packet acc[Acc];
    for (auto& a : acc) a = pset1<Packet>(0.0f);
    for (std::size_t i = 0; i + Acc * P <= n; i += Acc * P)
      for (int k = 0; k < Acc; ++k) acc[k] = padd(acc[k], pload<Packet>(buf.data() + i + k * P));
    for (int k = 1; k < Acc; ++k) acc[0] = padd(acc[0], acc[k]);
    benchmark::DoNotOptimize(acc[0]);
  }
  state.counters["GB/s"] = benchmark::Counter(double(n * sizeof(float)) * 1e-9,
                                              benchmark::Counter::kIsIterationInvariantRate |
                                                  benchmark::Counter::kAvgThreads);
}

// ---------------------------------------------------------------------------------
// Model and inputs.

struct Shape {
  const char* name;
  Index observe, horizon;
  bboxpred::Task task;  // also fixes the box dimension (6 in 3D, 4 in 2D)
};
// The paper's nuScenes setting (15 LSTM steps), a long horizon (89 steps) and the 2D
// paper's JAAD setting (observe 16 / predict 16: 63 steps with the crossing decoder).
constexpr Shape kShapes[] = {{"o4p4_attr", 4, 4, bboxpred::Task::Box3DAttribute},
                             {"o15p60", 15, 60, bboxpred::Task::Box3D},
                             {"o16p16_cross", 16, 16, bboxpred::Task::Box2DIntention}};
constexpr int kNuScenes = 0, kLong = 1, kJaad = 2;
constexpr Index kMaxBatch = 256;
constexpr unsigned kRandomSeed = 1;

std::string dataDir() {
  const char* d = std::getenv("BBOXPRED_BENCH_DATA");
  return d && *d ? std::string(d) : std::string();
}

bool is2D(const Shape& shape) { return shape.task == bboxpred::Task::Box2DIntention; }

/// The weights file of make-data for a task's shapes: the 2D task has its own (4-wide
/// boxes, its hardtanh limit and image size in the metadata).
std::string weightsFile(const std::string& dir, const Shape& shape, Index hidden) {
  return dir + (is2D(shape) ? "/pvlstm2d_h" : "/pvlstm_h") + std::to_string(hidden) + ".safetensors";
}

// The weights' form of a float model (LoadOptions::weights).
using Form = bboxpred::WeightsForm;
constexpr Form kFloat = Form::Float, kBf16 = Form::Bf16, kInt8 = Form::Int8;

template <typename Scalar, int Hidden>
PVLSTM<Scalar, Hidden> makeModel(const Shape& shape, Index hidden, Form form) {
  const bboxpred::Task task = shape.task;
  const std::string dir = dataDir();
  if (dir.empty()) {
    bboxpred::ModelConfig c;
    c.task = task;
    // The 2D branch of the public code feeds its velocities back (a file's metadata
    // says so; random() takes the config as given). Hardtanh 100 and 1920 x 1080 are
    // ModelConfig's defaults, the public code's.
    if (is2D(shape)) c.decoder = bboxpred::DecoderMode::Feedback;
    c.hiddenSize = hidden;
    c.observe = shape.observe;
    c.horizon = shape.horizon;
    c.weights = form;
    return PVLSTM<Scalar, Hidden>::random(c, kRandomSeed);
  }
  // The task and horizon are fixed per model object, so each shape loads its own;
  // loading also checks the file's self-test, i.e. that this build computes what
  // PyTorch computes on these weights (for BF16, before the conversion).
  bboxpred::LoadOptions o;
  o.task = task;
  o.horizon = shape.horizon;
  o.weights = form;
  return PVLSTM<Scalar, Hidden>::load(weightsFile(dir, shape, hidden), o);
}

// Loaded once per (scalar, size, shape, weight type) and shared by every batch size
// and thread: predict() is const, the model is immutable.
template <typename Scalar, int Hidden, int HSize, int S, Form F>
const PVLSTM<Scalar, Hidden>& model() {
  static_assert(F == kFloat || std::is_same_v<Scalar, float>, "BF16 and int8 weights are for float models");
  static const PVLSTM<Scalar, Hidden> m = makeModel<Scalar, Hidden>(kShapes[S], HSize, F);
  return m;
}

// Deterministic jitter, uniform in [-amplitude / 2, amplitude / 2): a linear
// congruential generator, so that every run and machine times the same tracks.
struct Jitter {
  std::uint32_t state;
  float amplitude;
  float operator()() {
    state = state * 1664525u + 1013904223u;
    return (float(state >> 8) / float(1u << 24) - 0.5f) * amplitude;
  }
};

// Plausible walking tracks for when there is no data directory: 1.3 m/s at 2 fps in
// a per-pedestrian direction, with small deterministic jitter.
TrackBatch<float> generatedTracks(Index observe) {
  TrackBatch<float> m(6, kMaxBatch * observe);
  Jitter jitter{12345, 0.02f};
  for (Index n = 0; n < kMaxBatch; ++n) {
    const float heading = 0.7f * float(n), step = 0.65f;
    for (Index t = 0; t < observe; ++t)
      m.col(n * observe + t) << float(n % 16) - 8 + step * std::cos(heading) * float(t) + jitter(),
          1.0f + jitter(), 10.0f + float(n % 30) + step * std::sin(heading) * float(t) + jitter(), 0.6f, 1.7f, 0.7f;
  }
  return m;
}

// The 2D counterpart in pixels of a 1920 x 1080 frame: boxes 90 to 380 px tall
// walking about 1.3 m/s (0.76 heights per second) at 30 fps, sideways.
TrackBatch<float> generatedTracks2D(Index observe) {
  TrackBatch<float> m(4, kMaxBatch * observe);
  Jitter jitter{54321, 0.6f};
  for (Index n = 0; n < kMaxBatch; ++n) {
    const float h = 90.0f + 10.0f * float(n % 30), w = 0.4f * h;
    const float step = (n % 2 ? 1.0f : -1.0f) * 0.76f * h / 30.0f;
    for (Index t = 0; t < observe; ++t)
      m.col(n * observe + t) << 200.0f + 6.0f * float(n % 256) + step * float(t) + jitter(),
          500.0f + float(n % 50) + 0.1f * step * float(t) + jitter(), w + jitter(), h + jitter();
  }
  return m;
}

// kMaxBatch tracks of `observe` boxes: tensor observed_o<T> (3D, [N * T, 6]) or
// observed2d_o<T> (2D, [N * T, 4]) of inputs.safetensors, pedestrian-major rows, so
// its transpose is the TrackBatch layout.
const TrackBatch<float>& allTracks(Index observe, Index dim) {
  const auto read = [](Index t, Index d) {
    const std::string dir = dataDir();
    if (dir.empty()) return d == 4 ? generatedTracks2D(t) : generatedTracks(t);
    const bboxpred::SafetensorsFile f(dir + "/inputs.safetensors");
    const std::string name = (d == 4 ? "observed2d_o" : "observed_o") + std::to_string(t);
    return TrackBatch<float>(f.matrix<float>(name, kMaxBatch * t, d).transpose());
  };
  if (dim == 6 && observe == 4) {
    static const TrackBatch<float> o4 = read(4, 6);
    return o4;
  }
  if (dim == 6 && observe == 15) {
    static const TrackBatch<float> o15 = read(15, 6);
    return o15;
  }
  if (dim == 4 && observe == 16) {
    static const TrackBatch<float> o16 = read(16, 4);
    return o16;
  }
  throw bboxpred::Error("no benchmark tracks of " + std::to_string(observe) + " boxes of " + std::to_string(dim));
}

// ---------------------------------------------------------------------------------

template <typename Scalar, int Hidden, int HSize, int S, Form F>
void BM_PVLSTM(benchmark::State& state, int workspaceThreads) {
  const Shape& shape = kShapes[S];
  const Index batch = state.range(0);
  try {
    const auto& m = model<Scalar, Hidden, HSize, S, F>();
    // The first `batch` tracks, so that every batch size and PyTorch see the same ones.
    const TrackBatch<Scalar> obs = allTracks(shape.observe, m.config().boxDim()).leftCols(batch * shape.observe).template cast<Scalar>();
    const double flops = m.flopsPerPedestrian(shape.observe, shape.horizon);
    const double peak = peakGflops<Scalar>();
    // Made outside the loop: a ws2 row times the calls, not the helper thread's start.
    auto ws = m.makeWorkspace(batch, workspaceThreads);
    Prediction<Scalar> out;
    m.predict(obs, shape.observe, shape.horizon, ws, out);  // sizes `out`: the loop allocates nothing

    for (auto _ : state) {
      m.predict(obs, shape.observe, shape.horizon, ws, out);
      benchmark::DoNotOptimize(out.boxes.data());
      benchmark::DoNotOptimize(out.attributes.data());
      benchmark::DoNotOptimize(out.crossing.data());
      benchmark::ClobberMemory();
    }

    using C = benchmark::Counter;
    // Each thread reports its own batch; averaging over threads and multiplying by the
    // iterations of all threads gives totals per second of wall time.
    const auto perSecond = C::kIsIterationInvariantRate | C::kAvgThreads;
    const double peds = double(batch);
    state.counters["us_per_ped"] = C(peds * 1e-6, perSecond | C::kInvert);
    state.counters["GFLOP/s"] = C(peds * flops * 1e-9, perSecond);
    const double cores = double(state.threads()) * double(ws.threads());
    state.counters["pct_peak"] = C(100 * peds * flops * 1e-9 / (peak * cores), perSecond);
    state.counters["peak_GFLOPs"] = C(peak, C::kAvgThreads);  // per core: the reference of pct_peak
  } catch (const std::exception& e) {
    state.SkipWithError(e.what());
  }
}

// ---------------------------------------------------------------------------------
// Registration.

const std::vector<long> kBatches = {1, 8, 32, 64, 256};

template <typename Scalar>
const char* scalarName() {
  return std::is_same_v<Scalar, float> ? "f32" : "f64";
}

// threads: Google Benchmark threads, each with its own batch; workspaceThreads: the
// threads of each predict() call's workspace.
template <typename Scalar, int Hidden, int HSize, int S, Form F = kFloat>
void add(const std::vector<long>& batches, int threads = 1, int workspaceThreads = 1) {
  const std::string name = std::string("pvlstm/") + (F == kBf16 ? "bf16" : F == kInt8 ? "i8" : scalarName<Scalar>()) + "/H" +
                           std::to_string(HSize) + (Hidden == Eigen::Dynamic ? "dyn" : "") + "/" + kShapes[S].name +
                           (workspaceThreads > 1 ? "/ws" + std::to_string(workspaceThreads) : std::string());
  auto* b = benchmark::RegisterBenchmark(name.c_str(), [workspaceThreads](benchmark::State& state) {
    BM_PVLSTM<Scalar, Hidden, HSize, S, F>(state, workspaceThreads);
  });
  b->ArgName("batch")->UseRealTime()->Unit(benchmark::kMicrosecond);
  for (const long n : batches) b->Arg(n);
  if (threads > 1) b->Threads(threads);
}

const bool registered = [] {
  for (const int t : {1, 2})
    for (auto* p : {benchmark::RegisterBenchmark("peak_fma/f32", &BM_PeakFma<float>),
                    benchmark::RegisterBenchmark("peak_fma/f64", &BM_PeakFma<double>)}) {
      p->UseRealTime()->Unit(benchmark::kMicrosecond);
      if (t > 1) p->Threads(t);
    }
#if BBOXPRED_X86_KERNELS
  const auto cpu = bboxpred::detail::x86::cpuFeatures();
  benchmark::RegisterBenchmark("peak_vnni/i8", [cpu](benchmark::State& s) {
    BM_PeakDot<vnniRounds, 64>(s, cpu.avx512vnni, "this CPU has no AVX512-VNNI");
  })->UseRealTime()->Unit(benchmark::kMicrosecond);
  benchmark::RegisterBenchmark("peak_dpbf16/bf16", [cpu](benchmark::State& s) {
    BM_PeakDot<bf16Rounds, 32>(s, cpu.avx512bf16, "this CPU has no AVX512-BF16");
  })->UseRealTime()->Unit(benchmark::kMicrosecond);
#endif
  // 16 MiB: the H = 512 model's float weights (all four cells); 64 MiB: more than the
  // last-level cache of most CPUs.
  for (const long mib : {16, 64})
    benchmark::RegisterBenchmark("stream_read/f32", &BM_StreamRead)->ArgName("MiB")->Arg(mib)->UseRealTime()->Unit(
        benchmark::kMicrosecond);
  add<float, 64, 64, kNuScenes>(kBatches);
  add<float, 128, 128, kNuScenes>(kBatches);
  add<float, 256, 256, kNuScenes>(kBatches);
  add<float, 512, 512, kNuScenes>(kBatches);
  add<float, Eigen::Dynamic, 512, kNuScenes>(kBatches);
  add<double, 512, 512, kNuScenes>({1, 64});
  add<float, 512, 512, kLong>(kBatches);
  // BF16 weights: half the weight bytes per step, at the accuracy cost that
  // scripts/bench.sh measures with `bboxpred predict --bf16`.
  add<float, 512, 512, kNuScenes, kBf16>(kBatches);
  add<float, 512, 512, kLong, kBf16>(kBatches);
  add<float, 256, 256, kNuScenes, kBf16>(kBatches);
  // Two threads on one call (latency): the workspace's helper takes half the batch,
  // or at small batches one encoder and one decoder.
  add<float, 512, 512, kNuScenes>(kBatches, 1, 2);
  add<float, 512, 512, kNuScenes, kBf16>({1, 64}, 1, 2);
  // Two threads: two independent batches at once, one per core (throughput).
  add<float, 512, 512, kNuScenes>(kBatches, 2);
  add<float, 512, 512, kLong>({1, 64}, 2);
  // The 2D task, last so that the 3D rows run as before: float and BF16
  // weights, one thread, the 3D batches.
  add<float, 512, 512, kJaad>(kBatches);
  add<float, 512, 512, kJaad, kBf16>(kBatches);
  // int8 recurrent weights (VNNI products where the CPU has them), last again.
  add<float, 512, 512, kNuScenes, kInt8>(kBatches);
  add<float, 512, 512, kLong, kInt8>(kBatches);
  add<float, 512, 512, kJaad, kInt8>(kBatches);
  add<float, 512, 512, kNuScenes, kInt8>({1, 64}, 1, 2);

  benchmark::AddCustomContext("bboxpred_weights", dataDir().empty()
                                                      ? "PVLSTM::random(seed " + std::to_string(kRandomSeed) + ")"
                                                      : dataDir() + "/pvlstm_h<H>.safetensors");
  benchmark::AddCustomContext("bboxpred_weights_2d", dataDir().empty()
                                                         ? "PVLSTM::random(seed " + std::to_string(kRandomSeed) +
                                                               "), feedback decoder, hardtanh 100, 1920x1080"
                                                         : dataDir() + "/pvlstm2d_h512.safetensors");
  benchmark::AddCustomContext("bboxpred_inputs", dataDir().empty() ? std::string("generated in bench_pvlstm.cpp")
                                                                   : dataDir() + "/inputs.safetensors");
  const char* peakEnv = std::getenv("BBOXPRED_PEAK_GFLOPS");
  benchmark::AddCustomContext("bboxpred_peak", peakEnv && *peakEnv ? std::string("BBOXPRED_PEAK_GFLOPS=") + peakEnv
                                                                   : std::string("measured (peak_fma kernel)"));
  // The bound the library documents for BF16 self-tests, against which the report
  // judges the measured BF16 error (taken from here so that it cannot drift).
  benchmark::AddCustomContext("bboxpred_bf16_box_tolerance", std::to_string(bboxpred::kBf16BoxTolerance));
  benchmark::AddCustomContext("bboxpred_int8_box_tolerance", std::to_string(bboxpred::kInt8BoxTolerance));
  benchmark::AddCustomContext("bboxpred_int8_products", defaultKernel().int8Products ? "true" : "false");
  benchmark::AddCustomContext("bboxpred_simd_floats", std::to_string(defaultKernel().floatBits / 32));
  benchmark::AddCustomContext("bboxpred_kernel", defaultKernel().name);
  return true;
}();

}  // namespace
