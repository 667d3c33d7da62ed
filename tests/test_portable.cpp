// The portable path: the same kernels with SIMD disabled must give the same numbers.
#define EIGEN_DONT_VECTORIZE
#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <bboxpred/pvlstm.hpp>

#include <doctest/doctest.h>

#include <filesystem>

using namespace bboxpred;

TEST_CASE("scalar kernels match PyTorch on every committed fixture") {
  static_assert(detail::Simd<float>::size == 1, "this test must build the scalar path");
  static_assert(!BBOXPRED_AVX512BF16, "and the portable BF16 kernel");
  int count = 0, rounded = 0;
  for (const auto& e : std::filesystem::directory_iterator(BBOXPRED_FIXTURE_DIR)) {
    if (e.path().extension() != ".safetensors") continue;
    CAPTURE(e.path().string());
    LoadOptions o;
    o.verifySelfTest = false;
    const auto d = PVLSTM<double>::load(e.path().string(), o).checkSelfTest();
    CHECK(d.boxError <= 1e-9 * 100);
    CHECK(d.attributeError <= 1e-9);
    const auto f = PVLSTM<float>::load(e.path().string(), o);
    const auto r = f.checkSelfTest();
    CHECK(r.boxError <= 2 * f.selfTest()->f32Error);
    o.bf16Weights = true;  // the widening BF16 kernel, used where AVX512-BF16 is not
    const auto b = PVLSTM<float>::load(e.path().string(), o).checkSelfTest();
    CHECK(b.passed());
    CHECK(b.boxError >= r.boxError);  // equal for the file already stored as BF16
    rounded += b.boxError > r.boxError;
    ++count;
  }
  CHECK(count >= 8);
  CHECK(rounded >= count - 1);
}
