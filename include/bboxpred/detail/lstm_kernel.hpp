// bboxpred — internals of the LSTM cell: packed weights and the fused gate kernel.
#pragma once

#include <Eigen/Core>

#include <algorithm>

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

/// Raw gate pre-activations of one block of U = Simd::size hidden units for NB
/// sequences. `w` is the block's packed weights, (kEnd) x [4 gates][U] contiguous;
/// `init` the starting accumulators ([4][U], advanced by `initStride` per sequence, 0
/// for a shared bias); `z` holds sequence n's inputs at z + n * ldz. Writes
/// out[n][g][u].
template <typename Scalar, int NB>
EIGEN_ALWAYS_INLINE void gateTile(const Scalar* w, const Scalar* init, Eigen::Index initStride,
                                  const Scalar* z, Eigen::Index ldz, Eigen::Index kBegin,
                                  Eigen::Index kEnd, Scalar* out) {
  using namespace Eigen::internal;
  using Packet = typename Simd<Scalar>::Packet;
  constexpr int P = Simd<Scalar>::size;
  Packet acc[NB][4];
  for (int n = 0; n < NB; ++n)
    for (int g = 0; g < 4; ++g) acc[n][g] = ploadu<Packet>(init + n * initStride + g * P);
  for (Eigen::Index k = kBegin; k < kEnd; ++k) {
    const Scalar* wk = w + k * 4 * P;
    const Packet w0 = ploadu<Packet>(wk), w1 = ploadu<Packet>(wk + P);
    const Packet w2 = ploadu<Packet>(wk + 2 * P), w3 = ploadu<Packet>(wk + 3 * P);
    for (int n = 0; n < NB; ++n) {
      const Packet x = pset1<Packet>(z[n * ldz + k]);
      acc[n][0] = pmadd(w0, x, acc[n][0]);
      acc[n][1] = pmadd(w1, x, acc[n][1]);
      acc[n][2] = pmadd(w2, x, acc[n][2]);
      acc[n][3] = pmadd(w3, x, acc[n][3]);
    }
  }
  for (int n = 0; n < NB; ++n)
    for (int g = 0; g < 4; ++g) pstoreu(out + (n * 4 + g) * P, acc[n][g]);
}

/// c' = f * c + i * g, h' = o * tanh(c') on one tile (PyTorch's gate order i, f, g, o).
/// `zeroState` treats c as 0 (the first step from a zero state).
template <typename Scalar>
EIGEN_ALWAYS_INLINE void cellUpdate(const Scalar* gates, Scalar* c, Scalar* h, bool zeroState) {
  constexpr int P = Simd<Scalar>::size;
  using Vec = Eigen::Array<Scalar, P, 1>;
  using Map = Eigen::Map<const Vec>;
  const Vec i = Map(gates).logistic();
  const Vec g = Map(gates + 2 * P).tanh();
  const Vec o = Map(gates + 3 * P).logistic();
  Eigen::Map<Vec> cm(c);
  if (zeroState)
    cm = i * g;
  else
    cm = Map(gates + P).logistic() * cm + i * g;
  Eigen::Map<Vec> hm(h);
  hm = o * cm.tanh();
}

}  // namespace detail
}  // namespace bboxpred
