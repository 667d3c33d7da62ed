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
  static_assert(!BBOXPRED_AVX512VNNI, "and the portable int8 kernel");
  int count = 0, rounded = 0, storedBf16 = 0;
  for (const auto& e : std::filesystem::directory_iterator(BBOXPRED_FIXTURE_DIR)) {
    // The files with a self-test (a plain save_file twin has none).
    if (e.path().extension() != ".safetensors" || SafetensorsFile(e.path().string()).meta("selftest").empty()) continue;
    CAPTURE(e.path().string());
    LoadOptions o;
    o.verifySelfTest = false;
    const auto dm = PVLSTM<double>::load(e.path().string(), o);
    const auto d = dm.checkSelfTest();
    CHECK(d.boxError <= 1e-9 * std::max(1.0, dm.selfTest()->predicted.cwiseAbs().maxCoeff()));
    CHECK(d.attributeError <= 1e-9);
    const auto f = PVLSTM<float>::load(e.path().string(), o);
    const auto r = f.checkSelfTest();
    CHECK(r.boxError <= 2 * f.selfTest()->f32Error);
    o.weights = WeightsForm::Bf16;  // the widening BF16 kernel, used where AVX512-BF16 is not
    const auto b = PVLSTM<float>::load(e.path().string(), o).checkSelfTest();
    CHECK(b.passed());
    o.weights = WeightsForm::Int8;  // the widening int8 kernel, used where AVX512-VNNI is not
    const auto q = PVLSTM<float>::load(e.path().string(), o);
    CHECK(!q.kernel().int8Products);
    const auto qr = q.checkSelfTest();
    CHECK(qr.passed());
    CHECK(qr.boxError > r.boxError);
    o.weights = WeightsForm::Float;
    CHECK(b.boxError >= r.boxError);  // equal for the files already stored as BF16
    rounded += b.boxError > r.boxError;
    storedBf16 += SafetensorsFile(e.path().string()).entry("speed_decoder.weight_hh").dtype == DType::BF16;
    ++count;
  }
  CHECK(count >= 8);
  CHECK(storedBf16 >= 1);
  CHECK(rounded >= count - storedBf16);
}
