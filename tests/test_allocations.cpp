// Counts heap allocations made during predict(): the hot path must make none.
#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <bboxpred/pvlstm.hpp>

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
long allocationsDuringPredict(const std::string& file, Eigen::Index batch, Eigen::Index capacity, int threads = 1) {
  const auto model = PVLSTM<Scalar, H>::load(file);
  const SelfTest& st = *model.selfTest();
  TrackBatch<Scalar> obs(6, batch * st.observe);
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
}
