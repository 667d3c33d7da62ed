// bboxpred — internals: x86 kernels chosen at run time (AVX2, AVX-512, AVX512-BF16,
// AVX512-VNNI), and their kernel-operations tables (KernelOps specialisations).
//
// A binary built without -march (a distribution package, a shipped AV binary) is
// compiled for SSE2. These kernels are compiled with target attributes instead, so the
// same binary runs the widest one the CPU has; lstm.hpp picks it when a cell is built.
#pragma once

#include <bboxpred/detail/float16.hpp>
#include <bboxpred/detail/isa.hpp>
#include <bboxpred/detail/lstm_kernel.hpp>
#include <bboxpred/detail/warnings.hpp>

#include <Eigen/Core>

#include <cstdint>
#include <limits>

#if BBOXPRED_X86_KERNELS

#include <immintrin.h>

BBOXPRED_WARNINGS_PUSH

#define BBOXPRED_TARGET_AVX2 __attribute__((target("avx2,fma")))
#define BBOXPRED_TARGET_AVX512 __attribute__((target("avx512f,avx512bw,avx512dq,avx512vl,avx2,fma")))
#define BBOXPRED_TARGET_AVX512BF16 \
  __attribute__((target("avx512f,avx512bw,avx512dq,avx512vl,avx512bf16,avx2,fma")))
#define BBOXPRED_TARGET_AVX512VNNI \
  __attribute__((target("avx512f,avx512bw,avx512dq,avx512vl,avx512vnni,avx2,fma")))

namespace bboxpred {
namespace detail {
namespace x86 {

struct Avx2Ops {
  using V = __m256;
  static constexpr int lanes = 8;
  BBOXPRED_TARGET_AVX2 EIGEN_ALWAYS_INLINE static V load(const float* p) { return _mm256_loadu_ps(p); }
  BBOXPRED_TARGET_AVX2 EIGEN_ALWAYS_INLINE static void store(float* p, V a) { _mm256_storeu_ps(p, a); }
  BBOXPRED_TARGET_AVX2 EIGEN_ALWAYS_INLINE static V set1(float x) { return _mm256_set1_ps(x); }
  BBOXPRED_TARGET_AVX2 EIGEN_ALWAYS_INLINE static V fma(V a, V b, V c) { return _mm256_fmadd_ps(a, b, c); }
  BBOXPRED_TARGET_AVX2 EIGEN_ALWAYS_INLINE static V add(V a, V b) { return _mm256_add_ps(a, b); }
  BBOXPRED_TARGET_AVX2 EIGEN_ALWAYS_INLINE static V sub(V a, V b) { return _mm256_sub_ps(a, b); }
  BBOXPRED_TARGET_AVX2 EIGEN_ALWAYS_INLINE static V mul(V a, V b) { return _mm256_mul_ps(a, b); }
  /// 1 / a to about 1 ulp: the 12-bit estimate and a Newton step (a division costs
  /// several times more, and the cell update has five per unit).
  BBOXPRED_TARGET_AVX2 EIGEN_ALWAYS_INLINE static V recip(V a) {
    const V r = _mm256_rcp_ps(a);
    return _mm256_mul_ps(r, _mm256_fnmadd_ps(a, r, _mm256_set1_ps(2.0f)));
  }
  BBOXPRED_TARGET_AVX2 EIGEN_ALWAYS_INLINE static V min(V a, V b) { return _mm256_min_ps(a, b); }
  BBOXPRED_TARGET_AVX2 EIGEN_ALWAYS_INLINE static V max(V a, V b) { return _mm256_max_ps(a, b); }
  BBOXPRED_TARGET_AVX2 EIGEN_ALWAYS_INLINE static V round(V a) {
    return _mm256_round_ps(a, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
  }
  /// p 2^n for integral n in [-126, 127].
  BBOXPRED_TARGET_AVX2 EIGEN_ALWAYS_INLINE static V scale(V p, V n) {
    return _mm256_mul_ps(
        p, _mm256_castsi256_ps(_mm256_slli_epi32(_mm256_add_epi32(_mm256_cvtps_epi32(n), _mm256_set1_epi32(127)), 23)));
  }
  BBOXPRED_TARGET_AVX2 EIGEN_ALWAYS_INLINE static V abs(V a) {
    return _mm256_andnot_ps(_mm256_set1_ps(-0.0f), a);
  }
  /// |magnitude| with the sign of `sign`; magnitude >= 0.
  BBOXPRED_TARGET_AVX2 EIGEN_ALWAYS_INLINE static V copySign(V magnitude, V sign) {
    return _mm256_or_ps(magnitude, _mm256_and_ps(_mm256_set1_ps(-0.0f), sign));
  }
  BBOXPRED_TARGET_AVX2 EIGEN_ALWAYS_INLINE static V selectLess(V a, V b, V x, V y) {
    return _mm256_blendv_ps(y, x, _mm256_cmp_ps(a, b, _CMP_LT_OQ));
  }
  /// The int8 weights of row 4q + r of 8 units as floats, from their 8 quads.
  BBOXPRED_TARGET_AVX2 EIGEN_ALWAYS_INLINE static V widenInt8(const std::int8_t* quads, int r) {
    const __m256i v = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(quads));
    return _mm256_cvtepi32_ps(_mm256_srai_epi32(_mm256_sllv_epi32(v, _mm256_set1_epi32(24 - 8 * r)), 24));
  }
  /// The BF16 weights of row 2p (half 0) or 2p + 1 (half 1) of 8 units, from their 8 pairs.
  BBOXPRED_TARGET_AVX2 EIGEN_ALWAYS_INLINE static V widenBf16(const std::uint16_t* pairs, int half) {
    const __m256i v = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(pairs));
    return _mm256_castsi256_ps(half ? _mm256_and_si256(v, _mm256_set1_epi32(int(0xffff0000u)))
                                    : _mm256_slli_epi32(v, 16));
  }
};

struct Avx512Ops {
  using V = __m512;
  static constexpr int lanes = 16;
  BBOXPRED_TARGET_AVX512 EIGEN_ALWAYS_INLINE static V load(const float* p) { return _mm512_loadu_ps(p); }
  BBOXPRED_TARGET_AVX512 EIGEN_ALWAYS_INLINE static void store(float* p, V a) { _mm512_storeu_ps(p, a); }
  BBOXPRED_TARGET_AVX512 EIGEN_ALWAYS_INLINE static V set1(float x) { return _mm512_set1_ps(x); }
  BBOXPRED_TARGET_AVX512 EIGEN_ALWAYS_INLINE static V fma(V a, V b, V c) { return _mm512_fmadd_ps(a, b, c); }
  BBOXPRED_TARGET_AVX512 EIGEN_ALWAYS_INLINE static V add(V a, V b) { return _mm512_add_ps(a, b); }
  BBOXPRED_TARGET_AVX512 EIGEN_ALWAYS_INLINE static V sub(V a, V b) { return _mm512_sub_ps(a, b); }
  BBOXPRED_TARGET_AVX512 EIGEN_ALWAYS_INLINE static V mul(V a, V b) { return _mm512_mul_ps(a, b); }
  /// 1 / a to about 1 ulp: the 14-bit estimate and a Newton step.
  BBOXPRED_TARGET_AVX512 EIGEN_ALWAYS_INLINE static V recip(V a) {
    const V r = _mm512_rcp14_ps(a);
    return _mm512_mul_ps(r, _mm512_fnmadd_ps(a, r, _mm512_set1_ps(2.0f)));
  }
  BBOXPRED_TARGET_AVX512 EIGEN_ALWAYS_INLINE static V min(V a, V b) { return _mm512_min_ps(a, b); }
  BBOXPRED_TARGET_AVX512 EIGEN_ALWAYS_INLINE static V max(V a, V b) { return _mm512_max_ps(a, b); }
  BBOXPRED_TARGET_AVX512 EIGEN_ALWAYS_INLINE static V round(V a) {
    return _mm512_roundscale_ps(a, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
  }
  /// p 2^n in one instruction.
  BBOXPRED_TARGET_AVX512 EIGEN_ALWAYS_INLINE static V scale(V p, V n) { return _mm512_scalef_ps(p, n); }
  BBOXPRED_TARGET_AVX512 EIGEN_ALWAYS_INLINE static V abs(V a) { return _mm512_abs_ps(a); }
  BBOXPRED_TARGET_AVX512 EIGEN_ALWAYS_INLINE static V copySign(V magnitude, V sign) {
    return _mm512_or_ps(magnitude, _mm512_and_ps(_mm512_set1_ps(-0.0f), sign));
  }
  BBOXPRED_TARGET_AVX512 EIGEN_ALWAYS_INLINE static V selectLess(V a, V b, V x, V y) {
    return _mm512_mask_blend_ps(_mm512_cmp_ps_mask(a, b, _CMP_LT_OQ), y, x);
  }
  BBOXPRED_TARGET_AVX512 EIGEN_ALWAYS_INLINE static V widenInt8(const std::int8_t* quads, int r) {
    const __m512i v = _mm512_loadu_si512(quads);
    return _mm512_cvtepi32_ps(_mm512_srai_epi32(_mm512_sllv_epi32(v, _mm512_set1_epi32(24 - 8 * r)), 24));
  }
  BBOXPRED_TARGET_AVX512 EIGEN_ALWAYS_INLINE static V widenBf16(const std::uint16_t* pairs, int half) {
    const __m512i v = _mm512_loadu_si512(pairs);
    return _mm512_castsi512_ps(half ? _mm512_and_si512(v, _mm512_set1_epi32(int(0xffff0000u)))
                                    : _mm512_slli_epi32(v, 16));
  }
};

namespace avx2 {
using Ops = Avx2Ops;
#define BBOXPRED_X86_TARGET BBOXPRED_TARGET_AVX2
#include <bboxpred/detail/x86_kernel_body.hpp>
#undef BBOXPRED_X86_TARGET
}  // namespace avx2

namespace avx512 {
using Ops = Avx512Ops;
#define BBOXPRED_X86_TARGET BBOXPRED_TARGET_AVX512
#include <bboxpred/detail/x86_kernel_body.hpp>
#undef BBOXPRED_X86_TARGET

/// detail::toBf16Pairs() with AVX512-BF16's conversion.
BBOXPRED_TARGET_AVX512BF16 inline void toBf16Pairs(const float* z, std::uint32_t* pairs, Eigen::Index p0,
                                                   Eigen::Index p1) {
  Eigen::Index p = p0;
  for (; p + 16 <= p1; p += 16) {
    const __m512bh b = _mm512_cvtne2ps_pbh(_mm512_loadu_ps(z + 2 * p + 16), _mm512_loadu_ps(z + 2 * p));
    _mm512_storeu_si512(pairs + p, (__m512i)b);
  }
  for (const float* zp = z + 2 * p; p < p1; ++p, zp += 2)
    pairs[p] = bf16Pair(zp[0], zp[1]);
}

/// BF16 gates (gateTileBf16Widened()) with AVX512-BF16 products (vdpbf16ps) on the
/// BF16-rounded inputs, on blocks of 16 units.
template <int NB>
BBOXPRED_TARGET_AVX512BF16 void gateTileBf16Products(const std::uint16_t* w, const float* init,
                                                     Eigen::Index initStride, const std::uint32_t* zPairs,
                                                     Eigen::Index ldp, Eigen::Index pBegin, Eigen::Index pEnd,
                                                     float* out) {
  constexpr int U = 16;
  __m512 acc[NB][4];
  for (int n = 0; n < NB; ++n)
    for (int g = 0; g < 4; ++g) acc[n][g] = _mm512_loadu_ps(init + n * initStride + g * U);
  for (Eigen::Index p = pBegin; p < pEnd; ++p) {
    const std::uint16_t* wp = w + p * 8 * U;
    const __m512bh w0 = (__m512bh)_mm512_loadu_si512(wp), w1 = (__m512bh)_mm512_loadu_si512(wp + 2 * U);
    const __m512bh w2 = (__m512bh)_mm512_loadu_si512(wp + 4 * U), w3 = (__m512bh)_mm512_loadu_si512(wp + 6 * U);
    for (int n = 0; n < NB; ++n) {
      const __m512bh x = (__m512bh)_mm512_set1_epi32(int(zPairs[n * ldp + p]));
      acc[n][0] = _mm512_dpbf16_ps(acc[n][0], w0, x);
      acc[n][1] = _mm512_dpbf16_ps(acc[n][1], w1, x);
      acc[n][2] = _mm512_dpbf16_ps(acc[n][2], w2, x);
      acc[n][3] = _mm512_dpbf16_ps(acc[n][3], w3, x);
    }
  }
  for (int n = 0; n < NB; ++n)
    for (int g = 0; g < 4; ++g) _mm512_storeu_ps(out + (n * 4 + g) * U, acc[n][g]);
}

/// detail::quantizeHidden() in AVX-512: the same bytes, floats and scale.
BBOXPRED_TARGET_AVX512 inline float quantizeHidden(const float* h, Eigen::Index rows, std::uint32_t* quads,
                                                   Eigen::Index nQuads, float* qf = nullptr) {
  const auto tailMask = [&](Eigen::Index k) {
    return __mmask16(k + 16 <= rows ? 0xffffu : k < rows ? (1u << (rows - k)) - 1 : 0u);
  };
  __m512 m = _mm512_setzero_ps();
  __mmask16 nan = 0;
  for (Eigen::Index k = 0; k < rows; k += 16) {
    const __m512 v = _mm512_maskz_loadu_ps(tailMask(k), h + k);
    nan |= _mm512_cmp_ps_mask(v, v, _CMP_UNORD_Q);
    m = _mm512_max_ps(m, _mm512_abs_ps(v));
  }
  float mx = nan ? std::numeric_limits<float>::quiet_NaN() : _mm512_reduce_max_ps(m);
  if (mx < 1e-30f) mx = 0;
  const float scale = mx > 0 ? mx / 127 : mx == 0 ? 1.0f : mx;
  const __m512 inv = _mm512_set1_ps(127 / (mx > 0 ? mx : 127.0f));
  const __m512i lo = _mm512_set1_epi32(-127), hi = _mm512_set1_epi32(127), offset = _mm512_set1_epi32(128);
  for (Eigen::Index q = 0; q < nQuads; q += 4) {
    const __m512 v = _mm512_mul_ps(_mm512_maskz_loadu_ps(tailMask(4 * q), h + 4 * q), inv);
    const __m512i i = _mm512_min_epi32(hi, _mm512_max_epi32(lo, _mm512_cvtps_epi32(v)));
    const __mmask8 store = __mmask8(q + 4 <= nQuads ? 0xfu : (1u << (nQuads - q)) - 1);
    _mm_mask_storeu_epi32(quads + q, store, _mm512_cvtepi32_epi8(_mm512_add_epi32(i, offset)));
    if (qf) {
      const __mmask16 rowsStored = __mmask16(q + 4 <= nQuads ? 0xffffu : (1u << (4 * (nQuads - q))) - 1);
      _mm512_mask_storeu_ps(qf + 4 * q, rowsStored, _mm512_cvtepi32_ps(i));
    }
  }
  return scale;
}

/// gateTileInt8Widened()'s numbers with AVX512-VNNI products (vpdpbusd) on blocks of 16
/// units. negSum: packInt8Quads()'s.
template <int NB>
BBOXPRED_TARGET_AVX512VNNI void gateTileInt8Products(const std::int8_t* w, const float* init, Eigen::Index initStride,
                                                     const std::uint32_t* quads, Eigen::Index ldq, const float* hScale,
                                                     const float* wScale, const std::int32_t* negSum,
                                                     Eigen::Index nQuads, float* out) {
  constexpr int U = 16;
  __m512i acc[NB][4];
#pragma GCC unroll 8
  for (int n = 0; n < NB; ++n)
#pragma GCC unroll 4
    for (int g = 0; g < 4; ++g) acc[n][g] = _mm512_setzero_si512();
  for (Eigen::Index q = 0; q < nQuads; ++q) {
    const std::int8_t* wq = w + q * 16 * U;
    const __m512i w0 = _mm512_loadu_si512(wq), w1 = _mm512_loadu_si512(wq + 4 * U);
    const __m512i w2 = _mm512_loadu_si512(wq + 8 * U), w3 = _mm512_loadu_si512(wq + 12 * U);
#pragma GCC unroll 8
    for (int n = 0; n < NB; ++n) {
      const __m512i x = _mm512_set1_epi32(int(quads[n * ldq + q]));
      acc[n][0] = _mm512_dpbusd_epi32(acc[n][0], x, w0);
      acc[n][1] = _mm512_dpbusd_epi32(acc[n][1], x, w1);
      acc[n][2] = _mm512_dpbusd_epi32(acc[n][2], x, w2);
      acc[n][3] = _mm512_dpbusd_epi32(acc[n][3], x, w3);
    }
  }
  // The sums go through memory: with the dequantization in the same loop, GCC keeps the
  // accumulators in memory throughout (the kernel ran at half speed). `init` may alias
  // `out`, so not through `out`.
  alignas(64) std::int32_t sums[NB * 4 * U];
#pragma GCC unroll 8
  for (int n = 0; n < NB; ++n)
#pragma GCC unroll 4
    for (int g = 0; g < 4; ++g) _mm512_store_si512(sums + (n * 4 + g) * U, acc[n][g]);
  for (int n = 0; n < NB; ++n)
    for (int g = 0; g < 4; ++g) {
      const __m512 sc = _mm512_mul_ps(_mm512_loadu_ps(wScale + g * U), _mm512_set1_ps(hScale[n]));
      const __m512i sum = _mm512_add_epi32(_mm512_load_si512(sums + (n * 4 + g) * U), _mm512_loadu_si512(negSum + g * U));
      _mm512_storeu_ps(out + (n * 4 + g) * U,
                       _mm512_fmadd_ps(_mm512_cvtepi32_ps(sum), sc, _mm512_loadu_ps(init + n * initStride + g * U)));
    }
}
}  // namespace avx512

}  // namespace x86

// The kernel-operations tables of the x86 kernels (lstm_kernel.hpp's KernelOps).

template <>
struct KernelOps<Kernel::avx2> : PortableOps {
  template <typename Scalar>
  static constexpr int tile() { return 3; }  // 3 x 4 accumulators and 4 weights of 16 YMM
  template <typename Scalar, int U, int NB>
  static void gateTile(const float* w, const float* init, Eigen::Index initStride, const float* z, Eigen::Index ldz,
                       Eigen::Index k0, Eigen::Index k1, float* out) {
    x86::avx2::gateTile<U, NB>(w, init, initStride, z, ldz, k0, k1, out);
  }
  template <int U, int NB>
  static void gateTileBf16(const std::uint16_t* w, const float* init, Eigen::Index initStride, const Bf16Operands& x,
                           Eigen::Index p0, Eigen::Index p1, float* out) {
    x86::avx2::gateTileBf16Widened<U, NB>(w, init, initStride, x.z, x.ldz, p0, p1, out);
  }
  template <int U, int NB>
  static void gateTileInt8(const std::int8_t* w, const float* init, Eigen::Index initStride, const Int8Operands& x,
                           float* out) {
    x86::avx2::gateTileInt8Widened<U, NB>(w, init, initStride, x.floats, x.ldf, x.hScale, x.wScale, x.nQuads, out);
  }
  template <typename Scalar, int U>
  static void cellUpdate(const float* gates, float* c, float* h, bool zeroState) {
    x86::avx2::cellUpdate<U>(gates, c, h, zeroState);
  }
};

// AVX-512: int8 products with VNNI on a CPU that has it (x.products), else widened.
template <>
struct KernelOps<Kernel::avx512> : PortableOps {
  template <typename Scalar>
  static constexpr int tile() { return 6; }  // 6 x 4 accumulators and 4 weights of 32 ZMM
  template <typename Scalar, int U, int NB>
  static void gateTile(const float* w, const float* init, Eigen::Index initStride, const float* z, Eigen::Index ldz,
                       Eigen::Index k0, Eigen::Index k1, float* out) {
    x86::avx512::gateTile<U, NB>(w, init, initStride, z, ldz, k0, k1, out);
  }
  template <int U, int NB>
  static void gateTileBf16(const std::uint16_t* w, const float* init, Eigen::Index initStride, const Bf16Operands& x,
                           Eigen::Index p0, Eigen::Index p1, float* out) {
    x86::avx512::gateTileBf16Widened<U, NB>(w, init, initStride, x.z, x.ldz, p0, p1, out);
  }
  template <int U, int NB>
  static void gateTileInt8(const std::int8_t* w, const float* init, Eigen::Index initStride, const Int8Operands& x,
                           float* out) {
    if (x.products)
      return x86::avx512::gateTileInt8Products<NB>(w, init, initStride, x.quads, x.ldq, x.hScale, x.wScale, x.negSum,
                                                   x.nQuads, out);
    x86::avx512::gateTileInt8Widened<U, NB>(w, init, initStride, x.floats, x.ldf, x.hScale, x.wScale, x.nQuads, out);
  }
  template <typename Scalar, int U>
  static void cellUpdate(const float* gates, float* c, float* h, bool zeroState) {
    x86::avx512::cellUpdate<U>(gates, c, h, zeroState);
  }
  static float quantizeHidden(const float* h, Eigen::Index rows, std::uint32_t* quads, Eigen::Index nQuads,
                              float* floats) {
    return x86::avx512::quantizeHidden(h, rows, quads, nQuads, floats);
  }
};

// AVX512-BF16: BF16 weights times BF16-rounded inputs (KernelInfo::bf16Inputs).
template <>
struct KernelOps<Kernel::avx512bf16> : KernelOps<Kernel::avx512> {
  template <int U, int NB>
  static void gateTileBf16(const std::uint16_t* w, const float* init, Eigen::Index initStride, const Bf16Operands& x,
                           Eigen::Index p0, Eigen::Index p1, float* out) {
    static_assert(U == 16, "the AVX512-BF16 kernel works on 16 floats");
    x86::avx512::gateTileBf16Products<NB>(w, init, initStride, x.pairs, x.ldp, p0, p1, out);
  }
  static void toBf16Pairs(const float* z, std::uint32_t* pairs, Eigen::Index p0, Eigen::Index p1) {
    x86::avx512::toBf16Pairs(z, pairs, p0, p1);
  }
};

#if defined(EIGEN_VECTORIZE_AVX512)
// The baseline of an AVX-512 build: Eigen's packets for the float gates and the cell
// update, the AVX-512 code for the rest (the portable quantization cost a third of an
// int8 step), and the BF16 and VNNI products when -march has them.
template <>
struct KernelOps<Kernel::baseline> : PortableOps {
  template <int U, int NB>
  EIGEN_ALWAYS_INLINE static void gateTileBf16(const std::uint16_t* w, const float* init, Eigen::Index initStride,
                                               const Bf16Operands& x, Eigen::Index p0, Eigen::Index p1, float* out) {
    if constexpr (BBOXPRED_AVX512BF16) return KernelOps<Kernel::avx512bf16>::gateTileBf16<U, NB>(w, init, initStride, x, p0, p1, out);
    PortableOps::gateTileBf16<U, NB>(w, init, initStride, x, p0, p1, out);
  }
  template <int U, int NB>
  EIGEN_ALWAYS_INLINE static void gateTileInt8(const std::int8_t* w, const float* init, Eigen::Index initStride,
                                               const Int8Operands& x, float* out) {
    if constexpr (BBOXPRED_AVX512VNNI) {
      static_assert(U == 16, "the AVX512-VNNI kernel works on 16 units");
      return x86::avx512::gateTileInt8Products<NB>(w, init, initStride, x.quads, x.ldq, x.hScale, x.wScale, x.negSum,
                                                   x.nQuads, out);
    }
    PortableOps::gateTileInt8<U, NB>(w, init, initStride, x, out);
  }
  static void toBf16Pairs(const float* z, std::uint32_t* pairs, Eigen::Index p0, Eigen::Index p1) {
    if constexpr (BBOXPRED_AVX512BF16) return x86::avx512::toBf16Pairs(z, pairs, p0, p1);
    PortableOps::toBf16Pairs(z, pairs, p0, p1);
  }
  static float quantizeHidden(const float* h, Eigen::Index rows, std::uint32_t* quads, Eigen::Index nQuads,
                              float* floats) {
    return x86::avx512::quantizeHidden(h, rows, quads, nQuads, floats);
  }
};
#endif
}  // namespace detail
}  // namespace bboxpred

BBOXPRED_WARNINGS_POP

#endif  // BBOXPRED_X86_KERNELS
