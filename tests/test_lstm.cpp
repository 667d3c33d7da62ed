#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <bboxpred/lstm.hpp>

#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <limits>
#include <memory>
#include <optional>
#include <random>
#include <string>
#include <type_traits>
#include <vector>

using namespace bboxpred;

namespace {

// Textbook torch.nn.LSTMCell in plain Eigen, one sequence at a time.
struct NaiveCell {
  Eigen::MatrixXd wih, whh;
  Eigen::VectorXd bih, bhh;
  void step(const Eigen::VectorXd& x, Eigen::VectorXd& h, Eigen::VectorXd& c) const {
    update(wih * x + bih + whh * h + bhh, h, c);
  }
  // The cell update from the gate pre-activations g.
  static void update(const Eigen::VectorXd& g, Eigen::VectorXd& h, Eigen::VectorXd& c) {
    const Eigen::Index H = h.size();
    const auto sig = [](const Eigen::VectorXd& v) { return (1.0 / (1.0 + (-v.array()).exp())).matrix().eval(); };
    const Eigen::VectorXd i = sig(g.segment(0, H)), f = sig(g.segment(H, H)), o = sig(g.segment(3 * H, H));
    const Eigen::VectorXd gg = g.segment(2 * H, H).array().tanh().matrix();
    c = (f.array() * c.array() + i.array() * gg.array()).matrix();
    h = (o.array() * c.array().tanh()).matrix();
  }
};

NaiveCell randomCell(Eigen::Index in, Eigen::Index h, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1.0 / std::sqrt(double(h)), 1.0 / std::sqrt(double(h)));
  const auto fill = [&](Eigen::Index r, Eigen::Index c) {
    Eigen::MatrixXd m(r, c);
    for (Eigen::Index k = 0; k < m.size(); ++k) m.data()[k] = u(rng);
    return m;
  };
  return {fill(4 * h, in), fill(4 * h, h), fill(4 * h, 1), fill(4 * h, 1)};
}

// The int8 scheme of LSTMCell::quantizeWeightsToInt8() in double: weight_hh rounded
// per row to 127 steps of max |row|, h per sequence and step to 127 steps of max |h|.
struct NaiveInt8Cell : NaiveCell {
  Eigen::VectorXd rowScale;
  explicit NaiveInt8Cell(const NaiveCell& c) : NaiveCell(c) {
    rowScale = whh.cwiseAbs().rowwise().maxCoeff().cast<float>().cast<double>() / 127;
    for (Eigen::Index r = 0; r < whh.rows(); ++r)
      for (Eigen::Index k = 0; k < whh.cols(); ++k)
        whh(r, k) = rowScale(r) > 0 ? std::nearbyint(double(float(whh(r, k))) / rowScale(r)) : 0;
  }
  void step(const Eigen::VectorXd& x, Eigen::VectorXd& h, Eigen::VectorXd& c) const {
    const double m = h.cwiseAbs().maxCoeff(), hs = m > 0 ? m / 127 : 1;
    const Eigen::VectorXd hq = (h / hs).array().round().matrix();
    update(wih * x + bih + bhh + rowScale.asDiagonal() * (whh * hq) * hs, h, c);
  }
};

enum class Weights { float32, bf16, int8 };

template <typename Cell>
double maxErrorAgainstNaive(Eigen::Index in, Eigen::Index h, Eigen::Index n, int steps, bool projected,
                            Kernel kernel = Kernel::automatic, Weights form = Weights::float32,
                            bool int8Reference = false) {
  using Scalar = typename Cell::Scalar;
  const NaiveCell plain = randomCell(in, h, 7u + unsigned(h));
  Cell cell(plain.wih, plain.whh, plain.bih, plain.bhh, kernel);
  if constexpr (std::is_same<Scalar, float>::value) {
    if (form == Weights::bf16) cell.convertWeightsToBf16();
    if (form == Weights::int8) cell.quantizeWeightsToInt8();
  }
  // By value: NaiveCell has no virtual destructor (ASan caught a delete through a base pointer).
  const std::optional<NaiveInt8Cell> int8Ref =
      int8Reference ? std::optional<NaiveInt8Cell>(NaiveInt8Cell(plain)) : std::nullopt;
  auto state = cell.makeState(n + 3);
  std::mt19937 rng(11);
  std::normal_distribution<double> nd;
  Eigen::MatrixXd xs(in, n * steps);
  for (Eigen::Index k = 0; k < xs.size(); ++k) xs.data()[k] = nd(rng);
  std::vector<Eigen::VectorXd> hs(n, Eigen::VectorXd::Zero(h)), cs(n, Eigen::VectorXd::Zero(h));
  typename Cell::MatrixX pre(4 * cell.paddedHiddenSize(), n + 3);
  double err = 0;
  for (int t = 0; t < steps; ++t) {
    const int col = projected ? 0 : t;  // projected: the same input every step
    for (Eigen::Index j = 0; j < n; ++j) {
      state.input(n).col(j) = xs.col(j * steps + col).template cast<Scalar>();
      if (int8Ref) int8Ref->step(xs.col(j * steps + col), hs[j], cs[j]);
      else plain.step(xs.col(j * steps + col), hs[j], cs[j]);
    }
    if (projected) {
      if (t == 0) cell.projectInput(state, n, pre);
      cell.step(state, n, pre);
    } else {
      cell.step(state, n, t == 0);
    }
    for (Eigen::Index j = 0; j < n; ++j) {
      err = std::max(err, (state.hidden(n).col(j).template cast<double>() - hs[j]).cwiseAbs().maxCoeff());
      err = std::max(err, (state.cell(n).col(j).template cast<double>() - cs[j]).cwiseAbs().maxCoeff());
    }
  }
  return err;
}

}  // namespace

TEST_CASE("run-time sized cell matches a textbook LSTM cell in double") {
  for (Eigen::Index h : {1, 7, 16, 96, 100})
    for (Eigen::Index n : {1, 2, 5, 6, 7, 13}) {
      CAPTURE(h);
      CAPTURE(n);
      CHECK(maxErrorAgainstNaive<LSTMCell<double>>(6, h, n, 4, false) < 1e-12);
      CHECK(maxErrorAgainstNaive<LSTMCell<double>>(6, h, n, 4, true) < 1e-12);
    }
}

TEST_CASE("compile-time sized cell matches, including H = 512") {
  CHECK(maxErrorAgainstNaive<LSTMCell<double, 6, 100>>(6, 100, 9, 3, false) < 1e-12);
  CHECK(maxErrorAgainstNaive<LSTMCell<double, 6, 512>>(6, 512, 3, 2, false) < 1e-12);
  CHECK(maxErrorAgainstNaive<LSTMCell<float, 6, 512>>(6, 512, 3, 2, true) < 1e-5);
  CHECK(maxErrorAgainstNaive<LSTMCell<float, 6, 96>>(6, 96, 17, 5, false) < 1e-5);
}

TEST_CASE("a compile-time cell refuses weights of another size") {
  const NaiveCell ref = randomCell(6, 8, 1);
  CHECK_THROWS_AS((LSTMCell<float, 6, 16>(ref.wih, ref.whh, ref.bih, ref.bhh)), Error);
  CHECK_THROWS_AS((LSTMCell<float>(ref.wih, ref.whh.topRows(8), ref.bih, ref.bhh)), Error);
}

TEST_CASE("odd input and hidden sizes (padding rows) match") {
  CHECK(maxErrorAgainstNaive<LSTMCell<double>>(7, 7, 3, 4, false) < 1e-12);
  CHECK(maxErrorAgainstNaive<LSTMCell<double>>(7, 7, 3, 4, true) < 1e-12);
  CHECK(maxErrorAgainstNaive<LSTMCell<double>>(1, 33, 8, 3, true) < 1e-12);
}

TEST_CASE("every kernel this CPU runs matches a textbook LSTM cell; the others are refused") {
  int ran = 0;
  for (Kernel k : {Kernel::baseline, Kernel::avx2, Kernel::avx512, Kernel::avx512bf16}) {
    const std::string kernel = kernelName(k);
    CAPTURE(kernel);
    KernelInfo info{};
    try {
      info = kernelInfo(k);
    } catch (const Error& e) {
      CHECK(std::string(e.what()).find(kernelName(k)) != std::string::npos);
      const Eigen::MatrixXd w = Eigen::MatrixXd::Zero(4, 1);
      CHECK_THROWS_AS(LSTMCell<float>(w, w, Eigen::VectorXd::Zero(4), Eigen::VectorXd::Zero(4), k), Error);
      MESSAGE("kernel " << kernelName(k) << " refused here: " << e.what());
      continue;
    }
    ++ran;
    CHECK(info.kernel == k);
    const NaiveCell ref = randomCell(6, 20, 3);
    CHECK(LSTMCell<float>(ref.wih, ref.whh, ref.bih, ref.bhh, k).kernel().kernel == k);
    // Double cells have no run-time kernels.
    CHECK(LSTMCell<double>(ref.wih, ref.whh, ref.bih, ref.bhh, k).kernel().kernel == Kernel::baseline);
    for (Eigen::Index h : {1, 7, 16, 33, 100})
      for (Eigen::Index n : {1, 2, 3, 4, 5, 6, 7, 13}) {
        CAPTURE(h);
        CAPTURE(n);
        CHECK(maxErrorAgainstNaive<LSTMCell<float>>(6, h, n, 4, false, k) < 1e-5);
        CHECK(maxErrorAgainstNaive<LSTMCell<float>>(7, h, n, 3, true, k) < 1e-5);
        const double e = maxErrorAgainstNaive<LSTMCell<float>>(6, h, n, 4, false, k, Weights::bf16);
        CHECK(e < 1e-2);
        CHECK(e > 1e-6);  // the weights really are rounded
      }
    CHECK(maxErrorAgainstNaive<LSTMCell<float, 6, 512>>(6, 512, 7, 2, false, k) < 1e-5);
    CHECK(maxErrorAgainstNaive<LSTMCell<float, 6, 512>>(6, 512, 7, 2, false, k, Weights::bf16) < 1e-2);
  }
  CHECK(ran >= 1);  // the baseline always runs
}

TEST_CASE("BBOXPRED_KERNEL picks the automatic kernel, and a bad one is named") {
  const char* old = std::getenv("BBOXPRED_KERNEL");
  const std::string saved = old ? old : "";
  setenv("BBOXPRED_KERNEL", "baseline", 1);
  CHECK(kernelInfo().kernel == Kernel::baseline);
  CHECK(kernelInfo(Kernel::baseline).kernel == Kernel::baseline);
  setenv("BBOXPRED_KERNEL", "avx9000", 1);
  try {
    kernelInfo();
    FAIL("an unknown kernel was accepted");
  } catch (const Error& e) {
    CHECK(std::string(e.what()).find("BBOXPRED_KERNEL") != std::string::npos);
    CHECK(std::string(e.what()).find("avx9000") != std::string::npos);
  }
  CHECK(kernelInfo(Kernel::baseline).kernel == Kernel::baseline);  // an explicit kernel ignores it
  CHECK_THROWS_AS(kernelFromName("AVX2"), Error);
  CHECK(kernelFromName("avx512bf16") == Kernel::avx512bf16);
  if (old) setenv("BBOXPRED_KERNEL", saved.c_str(), 1);
  else unsetenv("BBOXPRED_KERNEL");
}

template <int H>
struct Bf16Cell : LSTMCell<float, 6, H> {
  template <typename... A>
  Bf16Cell(const A&... a) : LSTMCell<float, 6, H>(a...) {
    this->convertWeightsToBf16();
  }
};

TEST_CASE("BF16 weights stay close to float") {
  // BF16 keeps 8 significant bits: weights (and, with AVX512-BF16, the inputs) carry
  // a relative error of at most 2^-9; over a step's dot products that is ~1e-3.
  for (Eigen::Index n : {1, 6, 7}) {
    CAPTURE(n);
    const double e = maxErrorAgainstNaive<Bf16Cell<Eigen::Dynamic>>(6, 96, n, 5, false);
    CHECK(e < 1e-2);
    CHECK(e > 1e-6);  // the weights really are rounded
    CHECK(maxErrorAgainstNaive<Bf16Cell<Eigen::Dynamic>>(6, 100, n, 5, true) < 1e-2);
  }
  CHECK(maxErrorAgainstNaive<Bf16Cell<512>>(6, 512, 3, 3, false) < 1e-2);
}

TEST_CASE("int8 weights: every kernel computes the int8 scheme, widened or with int8 products") {
  int ran = 0;
  for (Kernel k : {Kernel::baseline, Kernel::avx2, Kernel::avx512, Kernel::avx512bf16}) {
    const std::string kernel = kernelName(k);
    CAPTURE(kernel);
    try {
      kernelInfo(k);
    } catch (const Error&) {
      continue;
    }
    ++ran;
    MESSAGE("kernel " << std::string(kernelName(k)) << ": int8 products " << kernelInfo(k).int8Products);
    for (Eigen::Index h : {1, 7, 16, 33, 100})
      for (Eigen::Index n : {1, 2, 5, 6, 7, 13}) {
        CAPTURE(h);
        CAPTURE(n);
        // Against the same scheme in double: only float rounding, and the rare
        // quantization step it moves.
        CHECK(maxErrorAgainstNaive<LSTMCell<float>>(6, h, n, 4, false, k, Weights::int8, true) < 2e-4);
        CHECK(maxErrorAgainstNaive<LSTMCell<float>>(7, h, n, 3, true, k, Weights::int8, true) < 2e-4);
        // Against float weights: 8 bits of weights and states.
        const double e = maxErrorAgainstNaive<LSTMCell<float>>(6, h, n, 4, false, k, Weights::int8);
        CHECK(e < 1e-2);
        if (h > 1) CHECK(e > 1e-5);  // the weights really are quantized (one unit of h is exact)
      }
    CHECK(maxErrorAgainstNaive<LSTMCell<float, 6, 512>>(6, 512, 7, 3, false, k, Weights::int8, true) < 2e-4);
    CHECK(maxErrorAgainstNaive<LSTMCell<float, 6, 512>>(6, 512, 7, 3, true, k, Weights::int8, true) < 2e-4);
    CHECK(maxErrorAgainstNaive<LSTMCell<float, 7, 33>>(7, 33, 9, 3, false, k, Weights::int8, true) < 2e-4);
  }
  CHECK(ran >= 1);
}

TEST_CASE("int8 products and widened int8 weights give the same numbers") {
  const NaiveCell ref = randomCell(6, 100, 9);
  std::vector<Eigen::MatrixXf> results;
  for (Kernel k : {Kernel::baseline, Kernel::avx2, Kernel::avx512, Kernel::avx512bf16}) {
    try {
      kernelInfo(k);
    } catch (const Error&) {
      continue;
    }
    LSTMCell<float> cell(ref.wih, ref.whh, ref.bih, ref.bhh, k);
    cell.quantizeWeightsToInt8();
    CHECK(cell.weightsForm() == WeightsForm::Int8);
    auto s = cell.makeState(9);
    std::mt19937 rng(3);
    std::normal_distribution<float> nd;
    for (int t = 0; t < 6; ++t) {
      for (Eigen::Index i = 0; i < s.input(9).size(); ++i) s.input(9).data()[i] = nd(rng);
      cell.step(s, 9, t == 0);
    }
    results.emplace_back(s.hidden(9));
  }
  for (const auto& r : results) CHECK((r - results.front()).cwiseAbs().maxCoeff() < 5e-6);  // the kernels' tanh differ
}

TEST_CASE("int8 hidden-state quantization: the AVX-512 form matches the portable one, NaN reaches the scale") {
  std::mt19937 rng(5);
  std::normal_distribution<float> nd;
  for (Eigen::Index rows : {1, 5, 16, 33, 512}) {
    CAPTURE(rows);
    std::vector<float> h(static_cast<std::size_t>(rows));
    for (float& v : h) v = nd(rng);
    const Eigen::Index nq = (rows + 3) / 4;
    std::vector<std::uint32_t> a(std::size_t(nq) + 1, 0xdeadbeefu), b = a;
    std::vector<float> fa(std::size_t(4 * nq) + 1, -1000.0f), fb = fa;
    const float sa = detail::quantizeHidden(h.data(), rows, a.data(), nq, fa.data());
    float m = 0;
    for (float v : h) m = std::max(m, std::abs(v));
    CHECK(sa == m / 127);
    CHECK(a[std::size_t(nq)] == 0xdeadbeefu);  // nothing past the quads
    CHECK(fa[std::size_t(4 * nq)] == -1000.0f);
    for (Eigen::Index k = 0; k < 4 * nq; ++k) {
      const int q = int((a[std::size_t(k / 4)] >> (8 * (k % 4))) & 0xffu) - 128;
      CHECK(fa[std::size_t(k)] == float(q));  // the floats are the bytes' integers
      if (k < rows) CHECK(std::abs(q * double(sa) - h[std::size_t(k)]) <= sa * 0.5001);
    }
    for (Eigen::Index k = rows; k < 4 * nq; ++k) CHECK(((a[std::size_t(k / 4)] >> (8 * (k % 4))) & 0xffu) == 128u);
#if BBOXPRED_X86_DISPATCH
    if (detail::x86::cpuFeatures().avx512) {
      CHECK(detail::x86::avx512::quantizeHidden(h.data(), rows, b.data(), nq, fb.data()) == sa);
      CHECK(a == b);
      CHECK(fa == fb);
      h[0] = std::numeric_limits<float>::quiet_NaN();
      CHECK(std::isnan(detail::x86::avx512::quantizeHidden(h.data(), rows, b.data(), nq)));
    }
#endif
    h[0] = std::numeric_limits<float>::quiet_NaN();
    CHECK(std::isnan(detail::quantizeHidden(h.data(), rows, a.data(), nq)));
    std::fill(h.begin(), h.end(), 0.0f);
    CHECK(detail::quantizeHidden(h.data(), rows, a.data(), nq) == 1.0f);
    CHECK(a[0] == 0x80808080u);
  }
}

TEST_CASE("int8 and BF16 weights exclude each other") {
  const NaiveCell ref = randomCell(6, 16, 2);
  LSTMCell<float> a(ref.wih, ref.whh, ref.bih, ref.bhh), b = a;
  a.quantizeWeightsToInt8();
  CHECK_THROWS_AS(a.convertWeightsToBf16(), Error);
  b.convertWeightsToBf16();
  CHECK_THROWS_AS(b.quantizeWeightsToInt8(), Error);
  a.quantizeWeightsToInt8();  // twice: no change
  CHECK(a.weightsForm() == WeightsForm::Int8);
}

TEST_CASE("packed weight buffers: zeroed, aligned, deep-copied") {
  for (std::size_t n : {std::size_t(1), std::size_t(1000), std::size_t(1) << 19}) {  // up to 2 MiB of floats
    CAPTURE(n);
    detail::PackedBuffer<float> a(n);
    CHECK(reinterpret_cast<std::uintptr_t>(a.data()) % 64 == 0);
    if (n * sizeof(float) >= (std::size_t(1) << 20)) CHECK(reinterpret_cast<std::uintptr_t>(a.data()) % (2 << 20) == 0);
    CHECK(std::all_of(a.data(), a.data() + n, [](float v) { return v == 0.0f; }));
    a[n - 1] = 3.0f;
    detail::PackedBuffer<float> b = a;
    a[n - 1] = 4.0f;
    CHECK(b.size() == n);
    CHECK(b[n - 1] == 3.0f);
    detail::PackedBuffer<float> c = std::move(a);
    CHECK(c[n - 1] == 4.0f);
    CHECK(a.size() == 0);
  }
}

TEST_CASE("a copied cell computes what the original did after the original is gone") {
  const NaiveCell ref = randomCell(6, 512, 5);
  auto original = std::make_unique<LSTMCell<float>>(ref.wih, ref.whh, ref.bih, ref.bhh);
  const LSTMCell<float> copy = *original;
  auto s1 = original->makeState(2), s2 = copy.makeState(2);
  s1.input(2).setConstant(0.5f);
  s2.input(2).setConstant(0.5f);
  original->step(s1, 2, true);
  original.reset();
  copy.step(s2, 2, true);
  CHECK(s2.hidden(2) == s1.hidden(2));
  CHECK(s2.hidden(2).cwiseAbs().maxCoeff() > 0.0f);
}

TEST_CASE("the float64 cell's tanh is within a few ulp of 1 of std::tanh") {
  using Vec = Eigen::Array<double, detail::Simd<double>::size, 1>;
  double worst = 0;
  for (int i = -40000; i <= 40000; i += Vec::SizeAtCompileTime) {
    Vec x;
    for (int k = 0; k < Vec::SizeAtCompileTime; ++k) x[k] = (i + k) * 5e-4;  // [-20, 20], through 0
    const Vec t = detail::tanhOf<Vec>(x);
    for (int k = 0; k < Vec::SizeAtCompileTime; ++k) worst = std::max(worst, std::abs(t[k] - std::tanh(x[k])));
  }
  CHECK(worst < 1e-15);
  Vec s = Vec::Zero();
  s[0] = std::numeric_limits<double>::quiet_NaN();
  if (Vec::SizeAtCompileTime >= 4) {
    s[1] = std::numeric_limits<double>::infinity();
    s[2] = -std::numeric_limits<double>::infinity();
    s[3] = -800.0;
  }
  const Vec t = detail::tanhOf<Vec>(s);
  CHECK(std::isnan(t[0]));
  if (Vec::SizeAtCompileTime >= 4) {
    CHECK(t[1] == 1.0);
    CHECK(t[2] == -1.0);
    CHECK(t[3] == -1.0);
  }
}
