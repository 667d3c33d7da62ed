// bboxpred — internals: the float LSTM kernels of one x86 instruction set.
//
// No include guard: detail/x86_kernels.hpp includes this file once per instruction set,
// inside that set's namespace, after defining `Ops` (its vector operations) and
// BBOXPRED_X86_TARGET (its target attribute). Every function here carries the
// attribute, so that a binary compiled for the x86-64 baseline holds these kernels and
// runs them when the CPU has the set. The packed layouts are those of lstm_kernel.hpp
// with blocks of U = 16 units; a set with narrower registers walks a block as U / lanes
// sub-blocks.

/// e^x, |relative error| of a few ulp. x is clamped to [-87, 88], where 2^n stays a
/// normal float; the LSTM needs no more (logistic and tanh saturate long before).
template <typename V>
BBOXPRED_X86_TARGET EIGEN_ALWAYS_INLINE V expOf(V x) {
  // max(lo, x) and min(hi, x) return x when x is NaN, which then propagates.
  x = Ops::min(Ops::set1(88.0f), Ops::max(Ops::set1(-87.0f), x));
  const V n = Ops::round(Ops::mul(x, Ops::set1(1.44269504088896341f)));
  // x - n ln 2 in two parts, exact for |n| <= 128.
  V r = Ops::fma(n, Ops::set1(-0.693359375f), x);
  r = Ops::fma(n, Ops::set1(2.12194440e-4f), r);
  // e^r on |r| <= ln(2) / 2: 1 + r + r^2 p(r), the minimax polynomial of Cephes' expf,
  // evaluated in pairs (Estrin): the cell update is bound by this chain's latency.
  const V r2 = Ops::mul(r, r);
  const V p01 = Ops::fma(Ops::set1(1.6666665459e-1f), r, Ops::set1(5.0000001201e-1f));
  const V p23 = Ops::fma(Ops::set1(8.3334519073e-3f), r, Ops::set1(4.1665795894e-2f));
  const V p45 = Ops::fma(Ops::set1(1.9875691500e-4f), r, Ops::set1(1.3981999507e-3f));
  const V p = Ops::fma(Ops::fma(p45, r2, p23), r2, p01);
  return Ops::scale(Ops::fma(p, r2, Ops::add(r, Ops::set1(1.0f))), n);
}

template <typename V>
BBOXPRED_X86_TARGET EIGEN_ALWAYS_INLINE V logisticOf(V x) {
  const V one = Ops::set1(1.0f);
  return Ops::recip(Ops::add(one, expOf(Ops::sub(Ops::set1(0.0f), x))));
}

/// tanh(x) = 2 logistic(2x) - 1: within about 2e-7 of tanh everywhere (an absolute
/// bound: near 0 the relative error grows), which the LSTM's float state cannot tell
/// from its own rounding, at half the cost of a separate small-|x| branch.
template <typename V>
BBOXPRED_X86_TARGET EIGEN_ALWAYS_INLINE V tanhOf(V x) {
  return Ops::fma(Ops::set1(2.0f), logisticOf(Ops::add(x, x)), Ops::set1(-1.0f));
}

/// The accumulators of NB sequences x 4 gates for the sub-block at unit offset `o`.
template <int U, int NB, typename V>
BBOXPRED_X86_TARGET EIGEN_ALWAYS_INLINE void loadTile(V (&acc)[NB][4], const float* init, Eigen::Index initStride,
                                                      int o) {
  for (int n = 0; n < NB; ++n)
    for (int g = 0; g < 4; ++g) acc[n][g] = Ops::load(init + n * initStride + g * U + o);
}

template <int U, int NB, typename V>
BBOXPRED_X86_TARGET EIGEN_ALWAYS_INLINE void storeTile(const V (&acc)[NB][4], float* out, int o) {
  for (int n = 0; n < NB; ++n)
    for (int g = 0; g < 4; ++g) Ops::store(out + (n * 4 + g) * U + o, acc[n][g]);
}

/// detail::gateTile() for this set.
template <int U, int NB>
BBOXPRED_X86_TARGET void gateTile(const float* w, const float* init, Eigen::Index initStride, const float* z,
                                  Eigen::Index ldz, Eigen::Index kBegin, Eigen::Index kEnd, float* out) {
  using V = typename Ops::V;
  constexpr int L = Ops::lanes;
  static_assert(U % L == 0, "a block is a whole number of registers");
  for (int s = 0; s < U / L; ++s) {
    V acc[NB][4];
    loadTile<U>(acc, init, initStride, s * L);
    for (Eigen::Index k = kBegin; k < kEnd; ++k) {
      const float* wk = w + k * 4 * U + s * L;
      const V w0 = Ops::load(wk), w1 = Ops::load(wk + U), w2 = Ops::load(wk + 2 * U), w3 = Ops::load(wk + 3 * U);
      for (int n = 0; n < NB; ++n) {
        const V x = Ops::set1(z[n * ldz + k]);
        acc[n][0] = Ops::fma(w0, x, acc[n][0]);
        acc[n][1] = Ops::fma(w1, x, acc[n][1]);
        acc[n][2] = Ops::fma(w2, x, acc[n][2]);
        acc[n][3] = Ops::fma(w3, x, acc[n][3]);
      }
    }
    storeTile<U>(acc, out, s * L);
  }
}

/// detail::gateTileBf16Widened() for this set: each pair of BF16 weights
/// becomes two floats in registers (the even row is the low half, so a shift and a mask
/// widen it), which multiply the float inputs z.
template <int U, int NB>
BBOXPRED_X86_TARGET void gateTileBf16Widened(const std::uint16_t* w, const float* init, Eigen::Index initStride,
                                             const float* z, Eigen::Index ldz, Eigen::Index pBegin,
                                             Eigen::Index pEnd, float* out) {
  using V = typename Ops::V;
  constexpr int L = Ops::lanes;
  static_assert(U % L == 0, "a block is a whole number of registers");
  for (int s = 0; s < U / L; ++s) {
    V acc[NB][4];
    loadTile<U>(acc, init, initStride, s * L);
    for (Eigen::Index p = pBegin; p < pEnd; ++p) {
      const std::uint16_t* wp = w + p * 8 * U + 2 * s * L;
      for (int half = 0; half < 2; ++half) {  // rows 2p, then 2p + 1
        V wg[4];
        for (int g = 0; g < 4; ++g) wg[g] = Ops::widenBf16(wp + 2 * g * U, half);
        for (int n = 0; n < NB; ++n) {
          const V x = Ops::set1(z[n * ldz + 2 * p + half]);
          for (int g = 0; g < 4; ++g) acc[n][g] = Ops::fma(wg[g], x, acc[n][g]);
        }
      }
    }
    storeTile<U>(acc, out, s * L);
  }
}

/// detail::gateTileInt8Widened() for this set: each register of int8 quads gives the
/// four rows' weights by shifts, which multiply the quantized states as floats.
template <int U, int NB>
BBOXPRED_X86_TARGET void gateTileInt8Widened(const std::int8_t* w, const float* init, Eigen::Index initStride,
                                             const float* q, Eigen::Index ldq, const float* hScale,
                                             const float* wScale, Eigen::Index nQuads, float* out) {
  using V = typename Ops::V;
  constexpr int L = Ops::lanes;
  static_assert(U % L == 0, "a block is a whole number of registers");
  for (int s = 0; s < U / L; ++s) {
    V acc[NB][4];
    for (int n = 0; n < NB; ++n)
      for (int g = 0; g < 4; ++g) acc[n][g] = Ops::set1(0.0f);
    for (Eigen::Index i = 0; i < nQuads; ++i) {
      const std::int8_t* wq = w + i * 16 * U + 4 * s * L;
      for (int r = 0; r < 4; ++r) {
        V wg[4];
        for (int g = 0; g < 4; ++g) wg[g] = Ops::widenInt8(wq + g * 4 * U, r);
        for (int n = 0; n < NB; ++n) {
          const V x = Ops::set1(q[n * ldq + 4 * i + r]);
          for (int g = 0; g < 4; ++g) acc[n][g] = Ops::fma(wg[g], x, acc[n][g]);
        }
      }
    }
    for (int n = 0; n < NB; ++n)
      for (int g = 0; g < 4; ++g) {
        const V sc = Ops::mul(Ops::load(wScale + g * U + s * L), Ops::set1(hScale[n]));
        Ops::store(out + (n * 4 + g) * U + s * L, Ops::fma(acc[n][g], sc, Ops::load(init + n * initStride + g * U + s * L)));
      }
  }
}

/// detail::cellUpdate() for this set, on one block of U units.
template <int U>
BBOXPRED_X86_TARGET void cellUpdate(const float* gates, float* c, float* h, bool zeroState) {
  using V = typename Ops::V;
  constexpr int L = Ops::lanes;
  for (int s = 0; s < U / L; ++s) {
    const int o = s * L;
    const V i = logisticOf(Ops::load(gates + o));
    const V g = tanhOf(Ops::load(gates + 2 * U + o));
    const V out = logisticOf(Ops::load(gates + 3 * U + o));
    V cn = Ops::mul(i, g);
    if (!zeroState) cn = Ops::fma(logisticOf(Ops::load(gates + U + o)), Ops::load(c + o), cn);
    Ops::store(c + o, cn);
    Ops::store(h + o, Ops::mul(out, tanhOf(cn)));
  }
}
