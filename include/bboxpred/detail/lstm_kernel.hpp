// bboxpred — internals of the LSTM cell: the packed weight layout, the portable Eigen
// gate and cell-update code that reads it, and the kernel-operations table (KernelOps)
// whose x86 specialisations are in x86_kernels.hpp. Include it through lstm.hpp, which
// adds those tables: without them an AVX-512 build's baseline would take the portable row.
#pragma once

#include <bboxpred/detail/float16.hpp>
#include <bboxpred/detail/isa.hpp>
#include <bboxpred/detail/warnings.hpp>
#include <bboxpred/kernel.hpp>

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <type_traits>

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

/// Hidden units per block of packed weights. Where float cells may run the run-time x86
/// kernels, blocks are 16 floats (one AVX-512 register) whatever the compile-time
/// packet, so that one packing serves every kernel; elsewhere one packet.
template <typename Scalar>
constexpr int blockUnits() {
  return kRunTimeKernels && std::is_same<Scalar, float>::value && Simd<Scalar>::size < 16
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
/// even row: the operand a BF16 product kernel broadcasts.
inline void toBf16Pairs(const float* z, std::uint32_t* pairs, Eigen::Index p0, Eigen::Index p1) {
  Eigen::Index p = p0;
  for (const float* zp = z + 2 * p; p < p1; ++p, zp += 2)
    pairs[p] = bf16Pair(zp[0], zp[1]);
}

/// gateTile() with BF16 weights, packed by pairs of input rows (packBf16Pairs(): for
/// pair p, gate g and unit u, the weights of rows 2p and 2p + 1 are adjacent), widened
/// to float and multiplied by the float inputs `z`.
template <int U, int NB>
EIGEN_ALWAYS_INLINE void gateTileBf16Widened(const std::uint16_t* w, const float* init, Eigen::Index initStride,
                                             const float* z, Eigen::Index ldz, Eigen::Index pBegin,
                                             Eigen::Index pEnd, float* out) {
  using namespace Eigen::internal;
  constexpr int P = Simd<float>::size;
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

/// The operands of the int8 gate code for one tile: the hidden states quantized by
/// quantizeHidden() (as unsigned quads, and as floats for the widening kernels), their
/// scales, and the weights' scales and negSum (packInt8Quads()). `products`: the
/// kernel multiplies in int8 (KernelInfo::int8Products), and `floats` is null.
struct Int8Operands {
  bool products;
  const std::uint32_t* quads;
  Eigen::Index ldq;
  const float* floats;
  Eigen::Index ldf;
  const float* hScale;
  const float* wScale;
  const std::int32_t* negSum;
  Eigen::Index nQuads;
};

/// The BF16 operands of one tile: the float inputs, and the same rounded to BF16 pairs
/// (toBf16Pairs()) for the kernels that multiply in BF16.
struct Bf16Operands {
  const float* z;
  Eigen::Index ldz;
  const std::uint32_t* pairs;
  Eigen::Index ldp;
};

/// The portable operations of an LSTM kernel, in Eigen packets of this translation
/// unit's -march: what the baseline kernel and double cells run.
struct PortableOps {
  /// Sequences per register tile.
  template <typename Scalar>
  static constexpr int tile() { return Simd<Scalar>::tile; }
  /// Float gates over rows [k0, k1) of [x; h] (gateTile()).
  template <typename Scalar, int U, int NB>
  EIGEN_ALWAYS_INLINE static void gateTile(const Scalar* w, const Scalar* init, Eigen::Index initStride,
                                           const Scalar* z, Eigen::Index ldz, Eigen::Index k0, Eigen::Index k1,
                                           Scalar* out) {
    detail::gateTile<Scalar, U, NB>(w, init, initStride, z, ldz, k0, k1, out);
  }
  /// BF16 gates over row pairs [p0, p1).
  template <int U, int NB>
  EIGEN_ALWAYS_INLINE static void gateTileBf16(const std::uint16_t* w, const float* init, Eigen::Index initStride,
                                               const Bf16Operands& x, Eigen::Index p0, Eigen::Index p1, float* out) {
    gateTileBf16Widened<U, NB>(w, init, initStride, x.z, x.ldz, p0, p1, out);
  }
  /// int8 gates over every quad of h's rows.
  template <int U, int NB>
  EIGEN_ALWAYS_INLINE static void gateTileInt8(const std::int8_t* w, const float* init, Eigen::Index initStride,
                                               const Int8Operands& x, float* out) {
    gateTileInt8Widened<U, NB>(w, init, initStride, x.floats, x.ldf, x.hScale, x.wScale, x.nQuads, out);
  }
  template <typename Scalar, int U>
  EIGEN_ALWAYS_INLINE static void cellUpdate(const Scalar* gates, Scalar* c, Scalar* h, bool zeroState) {
    detail::cellUpdate<Scalar, U>(gates, c, h, zeroState);
  }
  static void toBf16Pairs(const float* z, std::uint32_t* pairs, Eigen::Index p0, Eigen::Index p1) {
    detail::toBf16Pairs(z, pairs, p0, p1);
  }
  static float quantizeHidden(const float* h, Eigen::Index rows, std::uint32_t* quads, Eigen::Index nQuads,
                              float* floats) {
    return detail::quantizeHidden(h, rows, quads, nQuads, floats);
  }
};

/// The kernel operations of kernel K, one table per instruction set: the primary
/// template is the portable code, and each x86 kernel specialises it beside its bodies
/// (x86_kernels.hpp). A new kernel (NEON dot products, AMX) is one specialisation and
/// one case of dispatchKernel().
template <Kernel K>
struct KernelOps : PortableOps {};

/// f(std::integral_constant<Kernel, K>()) for the cell's kernel k: the one place where
/// the kernel chosen at run time becomes a compile-time table. Double cells, and builds
/// without run-time kernels, have the baseline only.
template <typename Scalar, typename F>
void dispatchKernel(Kernel k, F&& f) {
  if constexpr (std::is_same<Scalar, float>::value && kRunTimeKernels) {
    switch (k) {
      case Kernel::avx2: return f(std::integral_constant<Kernel, Kernel::avx2>());
      case Kernel::avx512: return f(std::integral_constant<Kernel, Kernel::avx512>());
      case Kernel::avx512bf16: return f(std::integral_constant<Kernel, Kernel::avx512bf16>());
      default: break;
    }
  }
  f(std::integral_constant<Kernel, Kernel::baseline>());
}

}  // namespace detail
}  // namespace bboxpred

BBOXPRED_WARNINGS_POP
