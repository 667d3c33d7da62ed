// Counts heap allocations made during predict(): the hot path must make none.
#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <bboxpred/pvlstm.hpp>
#include <bboxpred/tracker.hpp>
#include <bboxpred/baselines.hpp>

#include <doctest/doctest.h>

#include <atomic>
#include <cstdlib>

namespace {
std::atomic<long> allocations{0};
}

// Eigen allocates through malloc (aligned by hand), operator new does too in
// libstdc++: counting at glibc's malloc sees both. Sanitizers own malloc, so there
// the test is skipped.
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define BBOXPRED_COUNT_ALLOCATIONS 0
#else
#define BBOXPRED_COUNT_ALLOCATIONS 1
extern "C" {
void* __libc_malloc(std::size_t);
void* __libc_calloc(std::size_t, std::size_t);
void* __libc_realloc(void*, std::size_t);
void* __libc_memalign(std::size_t, std::size_t);
void __libc_free(void*);
void* malloc(std::size_t n) {
  ++allocations;
  return __libc_malloc(n);
}
void* calloc(std::size_t a, std::size_t b) {
  ++allocations;
  return __libc_calloc(a, b);
}
void* realloc(void* p, std::size_t n) {
  ++allocations;
  return __libc_realloc(p, n);
}
int posix_memalign(void** out, std::size_t align, std::size_t n) {
  ++allocations;
  *out = __libc_memalign(align, n);
  return *out ? 0 : 12;  // ENOMEM
}
void* aligned_alloc(std::size_t align, std::size_t n) {
  ++allocations;
  return __libc_memalign(align, n);
}
void free(void* p) { __libc_free(p); }
}
#endif

using namespace bboxpred;

template <typename Scalar, int H = Eigen::Dynamic>
long allocationsDuringPredict(const std::string& file, Eigen::Index batch, Eigen::Index capacity, int threads = 1,
                              WeightsForm form = WeightsForm::Float) {
  LoadOptions o;
  o.weights = form;
  const auto model = PVLSTM<Scalar, H>::load(file, o);
  const SelfTest& st = *model.selfTest();
  TrackBatch<Scalar> obs(st.observed.rows(), batch * st.observe);
  for (Eigen::Index n = 0; n < batch; ++n)
    obs.middleCols(n * st.observe, st.observe) =
        st.observed.middleCols((n % st.count) * st.observe, st.observe).template cast<Scalar>();
  auto ws = model.makeWorkspace(capacity, threads);
  Prediction<Scalar> out;
  model.predict(obs, st.observe, -1, ws, out);  // sizes `out` once
  const long before = allocations.load();
  for (int rep = 0; rep < 3; ++rep) model.predict(obs, st.observe, -1, ws, out);
  return allocations.load() - before;
}

TEST_CASE("the counter sees Eigen's allocations" * doctest::skip(!BBOXPRED_COUNT_ALLOCATIONS)) {
  const long before = allocations.load();
  Eigen::MatrixXf m(100, 100);
  m.setZero();
  CHECK(allocations.load() > before);
}

TEST_CASE("predict allocates nothing once workspace and result exist" * doctest::skip(!BBOXPRED_COUNT_ALLOCATIONS)) {
  const std::string dir = BBOXPRED_FIXTURE_DIR;
  CHECK(allocationsDuringPredict<float>(dir + "/h96_o4p4_attr_last.safetensors", 64, 64) == 0);
  CHECK(allocationsDuringPredict<float>(dir + "/h96_o4p4_attr_last.safetensors", 37, 8) == 0);
  CHECK(allocationsDuringPredict<double>(dir + "/h100_o4p4_attr_feedback_plstm_used.safetensors", 1, 1) == 0);
  CHECK(allocationsDuringPredict<float, 100>(dir + "/h100_o15p60_last.safetensors", 5, 64) == 0);
  CHECK(allocationsDuringPredict<float>(dir + "/h96_o15p60_attr_feedback_f64_used.safetensors", 20, 6) == 0);
  CHECK(allocationsDuringPredict<float>(dir + "/h96_o4p4_attr_last.safetensors", 1, 4, 2) == 0);
  CHECK(allocationsDuringPredict<float>(dir + "/h96_o4p4_attr_last.safetensors", 40, 16, 2) == 0);
  // Every weights form, on whatever kernel this CPU runs, and the 2D task.
  for (const WeightsForm form : {WeightsForm::Bf16, WeightsForm::Int8}) {
    CAPTURE(weightsFormName(form));
    CHECK(allocationsDuringPredict<float>(dir + "/h96_o4p4_attr_last.safetensors", 37, 8, 1, form) == 0);
    CHECK(allocationsDuringPredict<float>(dir + "/h96_o4p4_attr_last.safetensors", 40, 16, 2, form) == 0);
    CHECK(allocationsDuringPredict<float>(dir + "/h21_o16p16_2d_feedback.safetensors", 9, 8, 1, form) == 0);
  }
  CHECK(allocationsDuringPredict<float>(dir + "/h21_o16p16_2d_feedback.safetensors", 9, 8) == 0);
  CHECK(allocationsDuringPredict<double>(dir + "/h21_o16p16_2d_feedback.safetensors", 3, 2, 2) == 0);
}

TEST_CASE("a Tracker's update allocates nothing once its capacity is reached" * doctest::skip(!BBOXPRED_COUNT_ALLOCATIONS)) {
  const std::string dir = BBOXPRED_FIXTURE_DIR;
  const auto model = std::make_shared<const PVLSTM<float>>(PVLSTM<float>::load(dir + "/h96_o4p4_attr_last.safetensors"));
  TrackerOptions o;
  o.fps = 10;
  o.capacity = 16;
  Tracker<float> tracker(model, o);
  // 16 live tracks with churn: each frame one id leaves for good and a new one comes,
  // and every frame's order differs, with jittered timestamps and a dropped sample.
  std::vector<std::int64_t> ids(12);
  TrackBatch<float> boxes = TrackBatch<float>::Random(6, 12);
  long during = 0;
  for (int f = 0; f < 200; ++f) {
    for (int i = 0; i < 12; ++i) ids[std::size_t(i)] = (f + i * 7) % 12 + f / 3;
    boxes.array() += 0.01f;
    const double t = 0.1 * f + (f % 3 ? 0.003 : 0.0);
    const long before = allocations.load();
    const auto& frame = tracker.update(t, ids.data(), f % 5 == 4 ? 11 : 12, boxes.leftCols(f % 5 == 4 ? 11 : 12));
    if (f >= 20) during += allocations.load() - before;
    if (f == 100) CHECK(frame.size() > 0);
  }
  CHECK(during == 0);
}

TEST_CASE("the baselines' predict into a caller's block allocates nothing" * doctest::skip(!BBOXPRED_COUNT_ALLOCATIONS)) {
  const TrackBatch<double> obs = TrackBatch<double>::Random(6, 40);
  TrackBatch<double> out(6, 30);
  const ZeroVelocity<double> zero;
  const ConstantVelocity<double> cv;
  zero.predict(obs, 4, 3, out);
  const long before = allocations.load();
  for (int rep = 0; rep < 3; ++rep) {
    zero.predict(obs, 4, 3, out);
    cv.predict(obs, 4, 3, out);
  }
  CHECK(allocations.load() - before == 0);
}
