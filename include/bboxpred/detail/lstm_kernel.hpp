// bboxpred — internals of the LSTM cell: the packed weight layout and the Eigen gate
// and cell-update kernels that read it (the x86 run-time ones: x86_kernels.hpp).
#pragma once

#include <bboxpred/detail/float16.hpp>
#include <bboxpred/detail/warnings.hpp>
#include <bboxpred/detail/x86_kernels.hpp>

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <type_traits>

// The AVX512-BF16 dot-product kernel; elsewhere BF16 weights are widened to float.
#if defined(__AVX512BF16__) && defined(EIGEN_VECTORIZE_AVX512) && !defined(BBOXPRED_NO_AVX512BF16) && \
    BBOXPRED_X86_KERNELS
#define BBOXPRED_AVX512BF16 1
#else
#define BBOXPRED_AVX512BF16 0
#endif

// The AVX512-VNNI int8 product kernel as the baseline; elsewhere int8 weights are widened.
#if defined(__AVX512VNNI__) && defined(EIGEN_VECTORIZE_AVX512) && !defined(BBOXPRED_NO_AVX512VNNI) && \
    BBOXPRED_X86_KERNELS
#define BBOXPRED_AVX512VNNI 1
#else
#define BBOXPRED_AVX512VNNI 0
#endif

BBOXPRED_WARNINGS_PUSH

namespace bboxpred {
namespace detail {

/// This translation unit is compiled for AVX-512 (its baseline kernel can call the
/// AVX-512 helpers directly).
#if BBOXPRED_X86_KERNELS && defined(EIGEN_VECTORIZE_AVX512)
constexpr bool kAvx512Build = true;
#else
constexpr bool kAvx512Build = false;
#endif

template <typename Scalar>
struct Simd {
  using Packet = typename Eigen::internal::packet_traits<Scalar>::type;
  static constexpr int size = Eigen::internal::unpacket_traits<Packet>::size;
  // Pedestrians per register tile: 4 gate accumulators each, plus 4 weight packets.
  static constexpr int tile = size == 1 ? 4 : (EIGEN_ARCH_DEFAULT_NUMBER_OF_REGISTERS >= 32 ? 6 : 3);
};

/// Hidden units per block of packed weights. Where float cells may run the run-time x86
/// kernels, blocks are 16 floats (one AVX-512 register) whatever the compile-time
/// packet, so that one packing serves every kernel; elsewhere one packet.
template <typename Scalar>
constexpr int blockUnits() {
  return BBOXPRED_X86_DISPATCH && std::is_same<Scalar, float>::value && Simd<Scalar>::size < 16
             ? 16
             : Simd<Scalar>::size;
}

constexpr Eigen::Index roundUp(Eigen::Index n, Eigen::Index m) { return (n + m - 1) / m * m; }

/// The packed layout every gate kernel reads. PyTorch's gates (i, f, g, o) stacked in
/// weight_ih (4H x In) and weight_hh (4H x H) become blocks of U hidden units; block b
/// holds, for every row k of the cell's input [x; h] (kRows rows: x, padded to an even
/// count at hOffset, then h padded), the 4 x U weights of its gates, gate-major:
/// dst[(b * kRows + k) * 4U + g * U + u]. Padding rows and units are zero. The two
/// biases are folded into one, in the same [b][g][u] order.
template <int U, typename Wih, typename Whh, typename Bih, typename Bhh, typename Scalar>
void packGateWeights(const Eigen::MatrixBase<Wih>& weightIH, const Eigen::MatrixBase<Whh>& weightHH,
                     const Eigen::MatrixBase<Bih>& biasIH, const Eigen::MatrixBase<Bhh>& biasHH,
                     Eigen::Index hOffset, Eigen::Index kRows, Scalar* dst, Scalar* bias) {
  const Eigen::Index in = weightIH.cols(), h = weightHH.cols(), blocks = roundUp(h, U) / U;
  // By chunks of rows k: each source row is read a cache line at a time while the
  // chunk's 4U x kChunk destination stays in L1; column by column, every read strode a
  // whole source row.
  constexpr Eigen::Index kChunk = 16;
  for (Eigen::Index b = 0; b < blocks; ++b, dst += kRows * 4 * U) {
    const int units = int(std::min<Eigen::Index>(U, h - b * U));
    for (Eigen::Index k0 = 0; k0 < kRows; k0 += kChunk) {
      const Eigen::Index k1 = std::min(kRows, k0 + kChunk);
      // Rows of x in [k0, xEnd), rows of h in [hBegin, hEnd); padding rows stay zero.
      const Eigen::Index xEnd = std::min(k1, in);
      const Eigen::Index hBegin = std::max(k0, hOffset), hEnd = std::min(k1, hOffset + h);
      for (int g = 0; g < 4; ++g)
        for (int u = 0; u < units; ++u) {
          const Eigen::Index row = g * h + b * U + u;
          Scalar* out = dst + g * U + u;
          for (Eigen::Index k = k0; k < xEnd; ++k) out[k * 4 * U] = Scalar(weightIH(row, k));
          for (Eigen::Index k = hBegin; k < hEnd; ++k) out[k * 4 * U] = Scalar(weightHH(row, k - hOffset));
        }
    }
    for (int g = 0; g < 4; ++g)
      for (int u = 0; u < units; ++u) {
        const Eigen::Index row = g * h + b * U + u;
        bias[b * 4 * U + g * U + u] = Scalar(biasIH(row)) + Scalar(biasHH(row));
      }
  }
}

/// packGateWeights()'s float layout in BF16 (round to nearest even), by pairs of rows:
/// for pair p = k / 2, gate g and unit u, rows 2p and 2p + 1 are adjacent (the operand
/// order of vdpbf16ps): dst[(b * kRows / 2 + p) * 8U + 2 (g * U + u) + k % 2].
template <int U, typename Scalar>
void packBf16Pairs(const Scalar* packed, Eigen::Index kRows, Eigen::Index blocks, std::uint16_t* dst) {
  for (Eigen::Index b = 0; b < blocks; ++b)
    for (Eigen::Index k = 0; k < kRows; ++k)
      for (int i = 0; i < 4 * U; ++i)  // i = gate * U + unit
        dst[std::size_t(b * kRows * 4 * U + (k / 2) * 8 * U + 2 * i + (k % 2))] =
            floatToBf16(float(packed[std::size_t(b * kRows * 4 * U + k * 4 * U + i)]));
}

/// The int8 form of the recurrent rows of packGateWeights()'s float layout (rows
/// [hOffset, hOffset + hp) of each block): symmetric, one scale per gate row (a gate's
/// unit), q = round(127 w / max|w| of the row). Rows go by quads, the operand of
/// vpdpbusd: dst[((b * quads + q) * 4 + g) * 4U + 4u + k % 4] for row k = 4q + k % 4
/// of h; rows past hp are zero. scale[b][g][u] = max|w| / 127, and negSum[b][g][u] =
/// -128 x the row's sum of q, which cancels the +128 offset of unsigned activations.
template <int U>
void packInt8Quads(const float* packed, Eigen::Index kRows, Eigen::Index hOffset, Eigen::Index hp,
                   Eigen::Index blocks, std::int8_t* dst, float* scale, std::int32_t* negSum) {
  const Eigen::Index quads = roundUp(hp, 4) / 4;
  for (Eigen::Index b = 0; b < blocks; ++b) {
    const float* w = packed + b * kRows * 4 * U + hOffset * 4 * U;  // row k of h at w + k * 4U
    for (int i = 0; i < 4 * U; ++i) {  // i = gate * U + unit
      float m = 0;
      for (Eigen::Index k = 0; k < hp; ++k) m = std::max(m, std::abs(w[k * 4 * U + i]));
      const float inv = m > 0 ? 127 / m : 0;
      std::int32_t sum = 0;
      for (Eigen::Index k = 0; k < hp; ++k) {
        const float v = std::min(127.0f, std::max(-127.0f, std::nearbyint(w[k * 4 * U + i] * inv)));
        const auto q = std::int8_t(v);
        sum += q;
        const int g = i / U, u = i % U;
        dst[std::size_t(((b * quads + k / 4) * 4 + g) * 4 * U + 4 * u + k % 4)] = q;
      }
      scale[b * 4 * U + i] = m / 127;
      negSum[b * 4 * U + i] = -128 * sum;
    }
  }
}

/// Quantizes one sequence's hidden state h[0, rows) for the int8 products: q = round(127
/// h / max|h|), stored as q + 128 (unsigned, vpdpbusd's activation operand) by quads,
/// rows past `rows` zero (128) up to 4 * quads, and, when `q` is given, as floats
/// q[0, 4 * nQuads) for the widening kernels. Returns the scale max|h| / 127 (1 for a
/// state below 1e-30); NaN when h holds a NaN, so that it reaches the output.
inline float quantizeHidden(const float* h, Eigen::Index rows, std::uint32_t* quads, Eigen::Index nQuads,
                            float* q = nullptr) {
  float m = 0;
  for (Eigen::Index k = 0; k < rows; ++k) {
    const float a = std::abs(h[k]);
    m = a > m || a != a ? a : m;  // a NaN sticks
  }
  if (m < 1e-30f) m = 0;  // a state this small adds nothing, and 127 / m would overflow
  const float scale = m > 0 ? m / 127 : m == 0 ? 1.0f : m;
  const float inv = 127 / (m > 0 ? m : 127.0f);
  for (Eigen::Index i = 0; i < nQuads; ++i) {
    std::uint32_t packed = 0;
    for (int r = 0; r < 4; ++r) {
      const Eigen::Index k = 4 * i + r;
      float v = k < rows ? std::nearbyint(h[k] * inv) : 0.0f;
      v = v != v ? -127.0f : std::min(127.0f, std::max(-127.0f, v));  // as vcvtps2dq, then the clamp
      packed |= std::uint32_t(int(v) + 128) << (8 * r);
      if (q) q[k] = v;
    }
    quads[i] = packed;
  }
  return scale;
}

/// The accumulators of a tile: [sequence][gate] packets.
template <typename Scalar, int NB>
using TileAcc = typename Simd<Scalar>::Packet[NB][4];

/// acc[n][g] += w[g * U] * z_n[k]: one input row k of [x; h], the packet of each gate's
/// weights at w + g * U.
template <typename Scalar, int U, int NB>
EIGEN_ALWAYS_INLINE void accumulateRow(TileAcc<Scalar, NB>& acc, const Scalar* w, const Scalar* z,
                                       Eigen::Index ldz, Eigen::Index k) {
  using namespace Eigen::internal;
  using Packet = typename Simd<Scalar>::Packet;
  const Packet w0 = ploadu<Packet>(w), w1 = ploadu<Packet>(w + U);
  const Packet w2 = ploadu<Packet>(w + 2 * U), w3 = ploadu<Packet>(w + 3 * U);
  for (int n = 0; n < NB; ++n) {
    const Packet x = pset1<Packet>(z[n * ldz + k]);
    acc[n][0] = pmadd(w0, x, acc[n][0]);
    acc[n][1] = pmadd(w1, x, acc[n][1]);
    acc[n][2] = pmadd(w2, x, acc[n][2]);
    acc[n][3] = pmadd(w3, x, acc[n][3]);
  }
}

/// Raw gate pre-activations of one block of U hidden units for NB sequences, one
/// packet-wide sub-block at a time. `w` is the block's packed weights, (kEnd) x [4
/// gates][U] contiguous; `init` the starting accumulators ([4][U], advanced by
/// `initStride` per sequence, 0 for a shared bias); `z` holds sequence n's inputs at
/// z + n * ldz. Writes out[n][g][u].
template <typename Scalar, int U, int NB>
EIGEN_ALWAYS_INLINE void gateTile(const Scalar* w, const Scalar* init, Eigen::Index initStride,
                                  const Scalar* z, Eigen::Index ldz, Eigen::Index kBegin,
                                  Eigen::Index kEnd, Scalar* out) {
  using namespace Eigen::internal;
  using Packet = typename Simd<Scalar>::Packet;
  constexpr int P = Simd<Scalar>::size;
  for (int s = 0; s < U; s += P) {
    TileAcc<Scalar, NB> acc;
    for (int n = 0; n < NB; ++n)
      for (int g = 0; g < 4; ++g) acc[n][g] = ploadu<Packet>(init + n * initStride + g * U + s);
    for (Eigen::Index k = kBegin; k < kEnd; ++k)
      accumulateRow<Scalar, U, NB>(acc, w + k * 4 * U + s, z, ldz, k);
    for (int n = 0; n < NB; ++n)
      for (int g = 0; g < 4; ++g) pstoreu(out + (n * 4 + g) * U + s, acc[n][g]);
  }
}

/// Rounds z[2p], z[2p + 1] for p in [p0, p1) to BF16 pairs, the low half holding the
/// even row: the operand the AVX512-BF16 kernel broadcasts.
inline void toBf16Pairs(const float* z, std::uint32_t* pairs, Eigen::Index p0, Eigen::Index p1) {
#if BBOXPRED_AVX512BF16
  x86::avx512::toBf16Pairs(z, pairs, p0, p1);
#else
  Eigen::Index p = p0;
  for (const float* zp = z + 2 * p; p < p1; ++p, zp += 2)
    pairs[p] = bf16Pair(zp[0], zp[1]);
#endif
}

/// gateTile() with BF16 weights, packed by pairs of input rows: for pair p, gate g and
/// unit u, the weights of rows 2p and 2p + 1 are adjacent (the operand order of
/// vdpbf16ps). With AVX512-BF16 the inputs are rounded to BF16 as well (`zPairs`:
/// sequence n's pair p at zPairs[n * ldp + p]) and every product pair is one
/// instruction; otherwise the weights are widened and the float inputs `z` are used.
template <int U, int NB>
EIGEN_ALWAYS_INLINE void gateTileBf16(const std::uint16_t* w, const float* init, Eigen::Index initStride,
                                      const float* z, Eigen::Index ldz, const std::uint32_t* zPairs,
                                      Eigen::Index ldp, Eigen::Index pBegin, Eigen::Index pEnd, float* out) {
  constexpr int P = Simd<float>::size;
#if BBOXPRED_AVX512BF16
  static_assert(P == 16 && U == 16, "the AVX512-BF16 kernel works on 16 floats");
  (void)z;
  (void)ldz;
  x86::avx512::gateTileBf16Products<NB>(w, init, initStride, zPairs, ldp, pBegin, pEnd, out);
#else
  (void)zPairs;
  (void)ldp;
  using namespace Eigen::internal;
  for (int s = 0; s < U; s += P) {
    TileAcc<float, NB> acc;
    for (int n = 0; n < NB; ++n)
      for (int g = 0; g < 4; ++g) acc[n][g] = ploadu<Simd<float>::Packet>(init + n * initStride + g * U + s);
    alignas(64) float wf[2][4 * P];
    for (Eigen::Index p = pBegin; p < pEnd; ++p) {
      const std::uint16_t* wp = w + p * 8 * U + 2 * s;
      for (int g = 0; g < 4; ++g)
        for (int u = 0; u < P; ++u) {
          wf[0][g * P + u] = bf16ToFloat(wp[2 * (g * U + u)]);
          wf[1][g * P + u] = bf16ToFloat(wp[2 * (g * U + u) + 1]);
        }
      accumulateRow<float, P, NB>(acc, wf[0], z, ldz, 2 * p);
      accumulateRow<float, P, NB>(acc, wf[1], z, ldz, 2 * p + 1);
    }
    for (int n = 0; n < NB; ++n)
      for (int g = 0; g < 4; ++g) pstoreu(out + (n * 4 + g) * U + s, acc[n][g]);
  }
#endif
}

/// Gate pre-activations from int8 recurrent weights (packInt8Quads()) and quantized
/// hidden states (quantizeHidden()'s floats: sequence n's at q + n * ldq, its scale
/// hScale[n]): out[n][g][u] = init + (sum_k q_w q_h) wScale[g][u] hScale[n], with the
/// weights widened to float. Sums of integers are exact in float below 2^24 (any hidden
/// size up to 1040), so this gives the int32 products' numbers. `init` may alias `out`.
template <int U, int NB>
EIGEN_ALWAYS_INLINE void gateTileInt8Widened(const std::int8_t* w, const float* init, Eigen::Index initStride,
                                             const float* q, Eigen::Index ldq, const float* hScale,
                                             const float* wScale, Eigen::Index nQuads, float* out) {
  using namespace Eigen::internal;
  using Packet = Simd<float>::Packet;
  constexpr int P = Simd<float>::size;
  for (int s = 0; s < U; s += P) {
    TileAcc<float, NB> acc;
    for (int n = 0; n < NB; ++n)
      for (int g = 0; g < 4; ++g) acc[n][g] = pset1<Packet>(0.0f);
    alignas(64) float wf[4][4 * P];
    for (Eigen::Index i = 0; i < nQuads; ++i) {
      const std::int8_t* wq = w + i * 16 * U;
      for (int g = 0; g < 4; ++g)
        for (int u = 0; u < P; ++u)
          for (int r = 0; r < 4; ++r) wf[r][g * P + u] = float(wq[g * 4 * U + 4 * (s + u) + r]);
      for (int r = 0; r < 4; ++r) accumulateRow<float, P, NB>(acc, wf[r], q, ldq, 4 * i + r);
    }
    for (int n = 0; n < NB; ++n)
      for (int g = 0; g < 4; ++g) {
        const Packet sc = pmul(ploadu<Packet>(wScale + g * U + s), pset1<Packet>(hScale[n]));
        pstoreu(out + (n * 4 + g) * U + s, pmadd(acc[n][g], sc, ploadu<Packet>(init + n * initStride + g * U + s)));
      }
  }
}

/// gateTileInt8Widened(), with AVX512-VNNI int32 products (vpdpbusd) on the quads where
/// this translation unit is compiled for them. negSum: packInt8Quads()'s.
template <int U, int NB>
EIGEN_ALWAYS_INLINE void gateTileInt8(const std::int8_t* w, const float* init, Eigen::Index initStride,
                                      const std::uint32_t* quads, Eigen::Index ldq, const float* q,
                                      Eigen::Index ldf, const float* hScale, const float* wScale,
                                      const std::int32_t* negSum, Eigen::Index nQuads, float* out) {
#if BBOXPRED_AVX512VNNI
  static_assert(U == 16, "the AVX512-VNNI kernel works on 16 units");
  (void)q;
  (void)ldf;
  x86::avx512::gateTileInt8Products<NB>(w, init, initStride, quads, ldq, hScale, wScale, negSum, nQuads, out);
#else
  (void)negSum;
  (void)quads;
  (void)ldq;
  gateTileInt8Widened<U, NB>(w, init, initStride, q, ldf, hScale, wScale, nQuads, out);
#endif
}

/// tanh of a packet. Eigen 3.4 vectorizes tanh for float only; for double it calls
/// std::tanh per element, which took a quarter of the float64 inference. So double
/// goes through the vectorized exp: tanh|x| = (1 - e) / (1 + e), e = exp(-2|x|) <= 1,
/// absolute error a few ulp of 1 (std::tanh's is below 1 ulp of the result).
template <typename Vec>
EIGEN_ALWAYS_INLINE Vec tanhOf(const Vec& x) {
  if constexpr (std::is_same<typename Vec::Scalar, double>::value && Simd<double>::size > 1) {
    const Vec e = (x.abs() * -2.0).exp();
    const Vec t = (1.0 - e) / (1.0 + e);
    return (x < 0.0).select(-t, t);
  } else {
    return x.tanh();
  }
}

/// c' = f * c + i * g, h' = o * tanh(c') on one block of U units (PyTorch's gate order
/// i, f, g, o). `zeroState` treats c as 0 (the first step from a zero state).
template <typename Scalar, int U>
EIGEN_ALWAYS_INLINE void cellUpdate(const Scalar* gates, Scalar* c, Scalar* h, bool zeroState) {
  using Vec = Eigen::Array<Scalar, U, 1>;
  using Map = Eigen::Map<const Vec>;
  const Vec i = Map(gates).logistic();
  const Vec g = tanhOf<Vec>(Map(gates + 2 * U));
  const Vec o = Map(gates + 3 * U).logistic();
  Eigen::Map<Vec> cm(c);
  if (zeroState)
    cm = i * g;
  else
    cm = Map(gates + U).logistic() * cm + i * g;
  Eigen::Map<Vec> hm(h);
  hm = o * tanhOf<Vec>(cm);
}

}  // namespace detail
}  // namespace bboxpred

BBOXPRED_WARNINGS_POP
