// bboxpred — internals of the LSTM cell: packed weights and the fused gate kernel.
#pragma once

#include <bboxpred/detail/float16.hpp>
#include <bboxpred/detail/warnings.hpp>

#include <Eigen/Core>

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <type_traits>

// The AVX512-BF16 dot-product kernel; elsewhere BF16 weights are widened to float.
#if defined(__AVX512BF16__) && defined(EIGEN_VECTORIZE_AVX512) && !defined(BBOXPRED_NO_AVX512BF16)
#define BBOXPRED_AVX512BF16 1
#include <immintrin.h>
#else
#define BBOXPRED_AVX512BF16 0
#endif

BBOXPRED_WARNINGS_PUSH

namespace bboxpred {
namespace detail {

template <typename Scalar>
struct Simd {
  using Packet = typename Eigen::internal::packet_traits<Scalar>::type;
  static constexpr int size = Eigen::internal::unpacket_traits<Packet>::size;
  // Pedestrians per register tile: 4 gate accumulators each, plus 4 weight packets.
  static constexpr int tile = size == 1 ? 4 : (EIGEN_ARCH_DEFAULT_NUMBER_OF_REGISTERS >= 32 ? 6 : 3);
};

constexpr Eigen::Index roundUp(Eigen::Index n, Eigen::Index m) { return (n + m - 1) / m * m; }

/// The accumulators of a tile: [sequence][gate] packets.
template <typename Scalar, int NB>
using TileAcc = typename Simd<Scalar>::Packet[NB][4];

template <typename Scalar, int NB>
EIGEN_ALWAYS_INLINE void loadTile(TileAcc<Scalar, NB>& acc, const Scalar* init, Eigen::Index initStride) {
  constexpr int P = Simd<Scalar>::size;
  for (int n = 0; n < NB; ++n)
    for (int g = 0; g < 4; ++g)
      acc[n][g] = Eigen::internal::ploadu<typename Simd<Scalar>::Packet>(init + n * initStride + g * P);
}

template <typename Scalar, int NB>
EIGEN_ALWAYS_INLINE void storeTile(const TileAcc<Scalar, NB>& acc, Scalar* out) {
  constexpr int P = Simd<Scalar>::size;
  for (int n = 0; n < NB; ++n)
    for (int g = 0; g < 4; ++g) Eigen::internal::pstoreu(out + (n * 4 + g) * P, acc[n][g]);
}

/// acc[n][g] += w[g] * z_n[k]: one input row k of [x; h], its 4 x U float weights at w.
template <typename Scalar, int NB>
EIGEN_ALWAYS_INLINE void accumulateRow(TileAcc<Scalar, NB>& acc, const Scalar* w, const Scalar* z,
                                       Eigen::Index ldz, Eigen::Index k) {
  using namespace Eigen::internal;
  using Packet = typename Simd<Scalar>::Packet;
  constexpr int P = Simd<Scalar>::size;
  const Packet w0 = ploadu<Packet>(w), w1 = ploadu<Packet>(w + P);
  const Packet w2 = ploadu<Packet>(w + 2 * P), w3 = ploadu<Packet>(w + 3 * P);
  for (int n = 0; n < NB; ++n) {
    const Packet x = pset1<Packet>(z[n * ldz + k]);
    acc[n][0] = pmadd(w0, x, acc[n][0]);
    acc[n][1] = pmadd(w1, x, acc[n][1]);
    acc[n][2] = pmadd(w2, x, acc[n][2]);
    acc[n][3] = pmadd(w3, x, acc[n][3]);
  }
}

/// Raw gate pre-activations of one block of U = Simd::size hidden units for NB
/// sequences. `w` is the block's packed weights, (kEnd) x [4 gates][U] contiguous;
/// `init` the starting accumulators ([4][U], advanced by `initStride` per sequence, 0
/// for a shared bias); `z` holds sequence n's inputs at z + n * ldz. Writes
/// out[n][g][u].
template <typename Scalar, int NB>
EIGEN_ALWAYS_INLINE void gateTile(const Scalar* w, const Scalar* init, Eigen::Index initStride,
                                  const Scalar* z, Eigen::Index ldz, Eigen::Index kBegin,
                                  Eigen::Index kEnd, Scalar* out) {
  TileAcc<Scalar, NB> acc;
  loadTile<Scalar, NB>(acc, init, initStride);
  for (Eigen::Index k = kBegin; k < kEnd; ++k)
    accumulateRow<Scalar, NB>(acc, w + k * 4 * Simd<Scalar>::size, z, ldz, k);
  storeTile<Scalar, NB>(acc, out);
}

/// Rounds z[2p], z[2p + 1] for p in [p0, p1) to BF16 pairs, the low half holding the
/// even row: the operand the AVX512-BF16 kernel broadcasts.
inline void toBf16Pairs(const float* z, std::uint32_t* pairs, Eigen::Index p0, Eigen::Index p1) {
  Eigen::Index p = p0;
#if BBOXPRED_AVX512BF16
  for (; p + 16 <= p1; p += 16) {
    const __m512bh b = _mm512_cvtne2ps_pbh(_mm512_loadu_ps(z + 2 * p + 16), _mm512_loadu_ps(z + 2 * p));
    _mm512_storeu_si512(pairs + p, (__m512i)b);
  }
#endif
  for (; p < p1; ++p)
    pairs[p] = std::uint32_t(floatToBf16(z[2 * p])) | std::uint32_t(floatToBf16(z[2 * p + 1])) << 16;
}

/// gateTile() with BF16 weights, packed by pairs of input rows: for pair p, gate g and
/// unit u, the weights of rows 2p and 2p + 1 are adjacent (the operand order of
/// vdpbf16ps). With AVX512-BF16 the inputs are rounded to BF16 as well (`zPairs`:
/// sequence n's pair p at zPairs[n * ldp + p]) and every product pair is one
/// instruction; otherwise the weights are widened and the float inputs `z` are used.
template <int NB>
EIGEN_ALWAYS_INLINE void gateTileBf16(const std::uint16_t* w, const float* init, Eigen::Index initStride,
                                      const float* z, Eigen::Index ldz, const std::uint32_t* zPairs,
                                      Eigen::Index ldp, Eigen::Index pBegin, Eigen::Index pEnd, float* out) {
  constexpr int P = Simd<float>::size;
#if BBOXPRED_AVX512BF16
  static_assert(P == 16, "the AVX512-BF16 kernel works on 16 floats");
  (void)z;
  (void)ldz;
  __m512 acc[NB][4];
  for (int n = 0; n < NB; ++n)
    for (int g = 0; g < 4; ++g) acc[n][g] = _mm512_loadu_ps(init + n * initStride + g * P);
  for (Eigen::Index p = pBegin; p < pEnd; ++p) {
    const std::uint16_t* wp = w + p * 8 * P;
    const __m512bh w0 = (__m512bh)_mm512_loadu_si512(wp), w1 = (__m512bh)_mm512_loadu_si512(wp + 2 * P);
    const __m512bh w2 = (__m512bh)_mm512_loadu_si512(wp + 4 * P), w3 = (__m512bh)_mm512_loadu_si512(wp + 6 * P);
    for (int n = 0; n < NB; ++n) {
      const __m512bh x = (__m512bh)_mm512_set1_epi32(int(zPairs[n * ldp + p]));
      acc[n][0] = _mm512_dpbf16_ps(acc[n][0], w0, x);
      acc[n][1] = _mm512_dpbf16_ps(acc[n][1], w1, x);
      acc[n][2] = _mm512_dpbf16_ps(acc[n][2], w2, x);
      acc[n][3] = _mm512_dpbf16_ps(acc[n][3], w3, x);
    }
  }
  for (int n = 0; n < NB; ++n)
    for (int g = 0; g < 4; ++g) _mm512_storeu_ps(out + (n * 4 + g) * P, acc[n][g]);
#else
  (void)zPairs;
  (void)ldp;
  TileAcc<float, NB> acc;
  loadTile<float, NB>(acc, init, initStride);
  alignas(64) float wf[2][4 * P];
  for (Eigen::Index p = pBegin; p < pEnd; ++p) {
    const std::uint16_t* wp = w + p * 8 * P;
    for (int i = 0; i < 4 * P; ++i) {
      wf[0][i] = bf16ToFloat(wp[2 * i]);
      wf[1][i] = bf16ToFloat(wp[2 * i + 1]);
    }
    accumulateRow<float, NB>(acc, wf[0], z, ldz, 2 * p);
    accumulateRow<float, NB>(acc, wf[1], z, ldz, 2 * p + 1);
  }
  storeTile<float, NB>(acc, out);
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

/// c' = f * c + i * g, h' = o * tanh(c') on one tile (PyTorch's gate order i, f, g, o).
/// `zeroState` treats c as 0 (the first step from a zero state).
template <typename Scalar>
EIGEN_ALWAYS_INLINE void cellUpdate(const Scalar* gates, Scalar* c, Scalar* h, bool zeroState) {
  constexpr int P = Simd<Scalar>::size;
  using Vec = Eigen::Array<Scalar, P, 1>;
  using Map = Eigen::Map<const Vec>;
  const Vec i = Map(gates).logistic();
  const Vec g = tanhOf<Vec>(Map(gates + 2 * P));
  const Vec o = Map(gates + 3 * P).logistic();
  Eigen::Map<Vec> cm(c);
  if (zeroState)
    cm = i * g;
  else
    cm = Map(gates + P).logistic() * cm + i * g;
  Eigen::Map<Vec> hm(h);
  hm = o * tanhOf<Vec>(cm);
}

}  // namespace detail
}  // namespace bboxpred

BBOXPRED_WARNINGS_POP
