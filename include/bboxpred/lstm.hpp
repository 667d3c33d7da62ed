// bboxpred — LSTM cell with PyTorch semantics over a batch of sequences.
#pragma once

#include <bboxpred/detail/lstm_kernel.hpp>
#include <bboxpred/detail/packed_buffer.hpp>
#include <bboxpred/detail/warnings.hpp>
#include <bboxpred/detail/x86_kernels.hpp>
#include <bboxpred/error.hpp>
#include <bboxpred/kernel.hpp>

#include <Eigen/Core>

#include <cstdint>
#include <string>
#include <type_traits>

BBOXPRED_WARNINGS_PUSH

namespace bboxpred {

/// The recurrent state of an LSTM for up to `capacity()` sequences, one column each.
/// z holds [x_t; h] per column (the cell's input and its hidden state, padded with
/// zero units to a multiple of the SIMD width) and is double-buffered because a step
/// reads every h_{t-1} while it writes h_t; c holds the cell state.
template <typename Scalar>
struct LSTMState {
  using MatrixX = Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic>;
  MatrixX z[2];
  MatrixX c;
  /// z[current] rounded to BF16 by pairs of rows, for the BF16 product kernels.
  Eigen::Matrix<std::uint32_t, Eigen::Dynamic, Eigen::Dynamic> pairs;
  /// With int8 weights: h of z[current] quantized by quads of rows (offset by 128), the
  /// same as floats for the widening kernels, and each sequence's scale
  /// (detail::quantizeHidden()).
  Eigen::Matrix<std::uint32_t, Eigen::Dynamic, Eigen::Dynamic> quads;
  Eigen::MatrixXf quantized;
  Eigen::VectorXf hiddenScale;
  int current = 0;
  Eigen::Index inputSize = 0;
  Eigen::Index hiddenOffset = 0;  ///< first row of h in z: inputSize rounded up to even
  Eigen::Index hiddenSize = 0;

  Eigen::Index capacity() const { return c.cols(); }
  /// x_t of the first n sequences: write the next input here before a step.
  auto input(Eigen::Index n) { return z[current].topLeftCorner(inputSize, n); }
  /// h of the first n sequences (hiddenSize rows, padding excluded).
  auto hidden(Eigen::Index n) { return z[current].block(hiddenOffset, 0, hiddenSize, n); }
  auto hidden(Eigen::Index n) const { return z[current].block(hiddenOffset, 0, hiddenSize, n); }
  auto cell(Eigen::Index n) { return c.topLeftCorner(hiddenSize, n); }
  auto cell(Eigen::Index n) const { return c.topLeftCorner(hiddenSize, n); }
  /// h and c including the zero padding units, for whole-state arithmetic.
  auto paddedHidden(Eigen::Index n) { return z[current].block(hiddenOffset, 0, c.rows(), n); }
  auto paddedHidden(Eigen::Index n) const { return z[current].block(hiddenOffset, 0, c.rows(), n); }
  auto paddedCell(Eigen::Index n) { return c.leftCols(n); }
  auto paddedCell(Eigen::Index n) const { return c.leftCols(n); }
};

/// One LSTM cell, `torch.nn.LSTMCell` semantics: gates stacked i, f, g, o;
/// c' = f * c + i * g, h' = o * tanh(c'). InputSize and HiddenSize are compile-time
/// sizes or Eigen::Dynamic, with the same interface either way; the weights live on
/// the heap in both forms, so any size is safe for the stack.
///
/// The weights are packed at construction (detail::packGateWeights(): blocks of U
/// hidden units, U = detail::blockUnits()), and the kernel (kernelInfo()) is chosen
/// then too; its operations are detail::KernelOps<K>, reached through one
/// detail::dispatchKernel() per call.
template <typename Scalar_, int InputSize = Eigen::Dynamic, int HiddenSize = Eigen::Dynamic>
class LSTMCell {
 public:
  using Scalar = Scalar_;
  using MatrixX = Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic>;
  using VectorX = Eigen::Matrix<Scalar, Eigen::Dynamic, 1>;
  using State = LSTMState<Scalar>;
  static constexpr int U = detail::blockUnits<Scalar>();
  static constexpr int PaddedHiddenAtCompileTime =
      HiddenSize == Eigen::Dynamic ? Eigen::Dynamic : int(detail::roundUp(HiddenSize, U));

  LSTMCell() = default;

  /// From PyTorch's tensors (any scalar type): weight_ih 4H x In, weight_hh 4H x H,
  /// bias_ih and bias_hh of 4H; `kernel` as for kernelInfo().
  template <typename Wih, typename Whh, typename Bih, typename Bhh>
  LSTMCell(const Eigen::MatrixBase<Wih>& weightIH, const Eigen::MatrixBase<Whh>& weightHH,
           const Eigen::MatrixBase<Bih>& biasIH, const Eigen::MatrixBase<Bhh>& biasHH,
           Kernel kernel = Kernel::automatic) {
    const KernelInfo chosen = kernelInfo(kernel);  // throws for a kernel this CPU lacks
    kernel_ = std::is_same<Scalar, float>::value ? chosen : detail::baselineKernel();
    const Eigen::Index h = weightHH.cols();
    const Eigen::Index in = weightIH.cols();
    if (weightHH.rows() != 4 * h || weightIH.rows() != 4 * h || biasIH.size() != 4 * h ||
        biasHH.size() != 4 * h)
      throw Error("LSTMCell: inconsistent shapes: weight_ih " + shape(weightIH) + ", weight_hh " +
                  shape(weightHH) + ", biases " + std::to_string(biasIH.size()) + " and " +
                  std::to_string(biasHH.size()));
    if ((HiddenSize != Eigen::Dynamic && h != HiddenSize) ||
        (InputSize != Eigen::Dynamic && in != InputSize))
      throw Error("LSTMCell: compiled for input " + std::to_string(InputSize) + " and hidden " +
                  std::to_string(HiddenSize) + ", weights have input " + std::to_string(in) +
                  " and hidden " + std::to_string(h));
    in_ = in;
    hidden_ = h;
    hp_ = detail::roundUp(h, U);
    packed_.reset(std::size_t(stateRows() * 4 * hp_));
    bias_.setZero(4 * hp_);
    detail::packGateWeights<U>(weightIH, weightHH, biasIH, biasHH, hiddenOffset(), stateRows(), packed_.data(),
                               bias_.data());
  }

  Eigen::Index inputSize() const { return InputSize == Eigen::Dynamic ? in_ : InputSize; }
  Eigen::Index hiddenSize() const { return HiddenSize == Eigen::Dynamic ? hidden_ : HiddenSize; }
  /// Hidden size rounded up to the SIMD width: the rows of the state's c.
  Eigen::Index paddedHiddenSize() const {
    return PaddedHiddenAtCompileTime == Eigen::Dynamic ? hp_ : PaddedHiddenAtCompileTime;
  }
  /// Rows of a z buffer: [x; padded h], x and h each padded with a zero row to an even
  /// count when needed (the BF16 kernel takes rows by pairs).
  Eigen::Index stateRows() const { return hiddenOffset() + detail::roundUp(paddedHiddenSize(), 2); }
  Eigen::Index hiddenOffset() const { return detail::roundUp(inputSize(), 2); }

  /// Stores the weights as BF16 (round to nearest even), halving the bytes streamed
  /// per step; products accumulate in float. On CPUs with AVX512-BF16 the inputs and
  /// hidden state are rounded to BF16 in the products as well. Float cells only.
  void convertWeightsToBf16() {
    static_assert(std::is_same<Scalar, float>::value, "BF16 weights are for float cells");
    if (form_ == WeightsForm::Bf16) return;
    if (form_ == WeightsForm::Int8) throw Error("LSTMCell: the weights are int8 already (BF16 and int8 exclude each other)");
    // BF16 keeps float's exponent but rounds up: a finite weight near FLT_MAX becomes
    // infinite, and every prediction would fail later.
    for (std::size_t i = 0; i < packed_.size(); ++i)
      if ((detail::floatToBf16(packed_.data()[i]) & 0x7fffu) == 0x7f80u)
        throw Error("a weight of " + std::to_string(packed_.data()[i]) + " rounds to infinity in BF16");
    packedBf16_.reset(packed_.size());
    detail::packBf16Pairs<U>(packed_.data(), stateRows(), paddedHiddenSize() / U, packedBf16_.data());
    packed_.reset(0);
    form_ = WeightsForm::Bf16;
  }

  /// Stores the recurrent weights (weight_hh) as int8, one symmetric scale per gate
  /// row, a quarter of the float bytes; each step quantizes every sequence's hidden
  /// state to int8 with its own scale (max |h| / 127), and the int32 sums of products
  /// are scaled back into the float gates. The input weights, biases and cell update
  /// stay float. The scheme of PyTorch's dynamic quantization, symmetric. With
  /// AVX512-VNNI the products are vpdpbusd; elsewhere the same integers are multiplied
  /// in float (kernel().int8Products). Float cells only.
  void quantizeWeightsToInt8() {
    static_assert(std::is_same<Scalar, float>::value, "int8 weights are for float cells");
    if (form_ == WeightsForm::Int8) return;
    if (form_ == WeightsForm::Bf16) throw Error("LSTMCell: the weights are BF16 already (BF16 and int8 exclude each other)");
    const Eigen::Index in = hiddenOffset(), kp = stateRows(), hp = paddedHiddenSize(), blocks = hp / U;
    packedInt8_.reset(std::size_t(blocks * quadsPerBlock() * 16 * U));
    int8Scale_.setZero(4 * hp);
    int8NegSum_.setZero(4 * hp);
    detail::packInt8Quads<U>(packed_.data(), kp, in, hp, blocks, packedInt8_.data(), int8Scale_.data(),
                             int8NegSum_.data());
    detail::PackedBuffer<Scalar> inputRows(std::size_t(blocks * in * 4 * U));  // packed_ without h's rows
    for (Eigen::Index b = 0; b < blocks; ++b)
      std::copy(packed_.data() + b * kp * 4 * U, packed_.data() + (b * kp + in) * 4 * U,
                inputRows.data() + b * in * 4 * U);
    packed_ = std::move(inputRows);
    form_ = WeightsForm::Int8;
  }
  /// The form the weights are held in: Float until a conversion above.
  WeightsForm weightsForm() const { return form_; }
  /// The kernel this cell runs.
  const KernelInfo& kernel() const { return kernel_; }
  /// Sequences per register tile of the kernel: the smallest batch that fills it.
  int tileWidth() const {
    int w = 0;
    detail::dispatchKernel<Scalar>(kernel_.kernel, [&](auto k) { w = detail::KernelOps<decltype(k)::value>::template tile<Scalar>(); });
    return w;
  }
  /// A default-constructed cell, without weights.
  bool empty() const { return bias_.size() == 0; }

  /// A zero state for up to `capacity` sequences (allocates; do it once).
  State makeState(Eigen::Index capacity) const {
    State s;
    s.inputSize = inputSize();
    s.hiddenOffset = hiddenOffset();
    s.hiddenSize = hiddenSize();
    for (auto& z : s.z) z.setZero(stateRows(), capacity);
    s.c.setZero(paddedHiddenSize(), capacity);
    s.pairs.setZero(stateRows() / 2, capacity);
    if (form_ == WeightsForm::Int8) {
      s.quads.setZero(quadsPerBlock(), capacity);
      if (!kernel_.int8Products) s.quantized.setZero(4 * quadsPerBlock(), capacity);  // the widening kernels' only
      s.hiddenScale.setZero(capacity);
    }
    return s;
  }

  /// One step for the first n sequences: reads x_t = s.input(n) and h, c; leaves h_t,
  /// c_t in `s`. `fromZero` = the previous state is zero (h and c ignored), which skips
  /// the recurrent product of an encoder's first step.
  void step(State& s, Eigen::Index n, bool fromZero = false) const {
    run(s, n, bias_.data(), 0, 0, fromZero ? hiddenOffset() : stateRows(), fromZero);
  }

  /// pre = W_ih x + b for the inputs s.input(n): for a decoder whose input is the
  /// same at every step, so that its input product is computed once. `pre` is
  /// 4 * paddedHiddenSize() x (>= n), in the packed gate order.
  void projectInput(State& s, Eigen::Index n, MatrixX& pre) const {
    eigen_assert(pre.rows() == 4 * paddedHiddenSize() && pre.cols() >= n);
    detail::dispatchKernel<Scalar>(kernel_.kernel, [&](auto k) {
      gates<decltype(k)::value>(s, n, bias_.data(), 0, 0, hiddenOffset(),
                                [&](const Scalar* tile, Eigen::Index b, Eigen::Index j) {
                                  std::copy(tile, tile + 4 * U, pre.data() + j * pre.rows() + b * 4 * U);
                                });
    });
  }

  /// One step whose input product was computed by projectInput(); s.input() is ignored.
  void step(State& s, Eigen::Index n, const MatrixX& pre) const {
    eigen_assert(pre.rows() == 4 * paddedHiddenSize() && pre.cols() >= n);
    run(s, n, pre.data(), pre.rows(), hiddenOffset(), stateRows(), false);
  }

 private:
  template <typename D>
  static std::string shape(const Eigen::MatrixBase<D>& m) {
    return std::to_string(m.rows()) + " x " + std::to_string(m.cols());
  }

  // BF16 weights times BF16-rounded inputs (vdpbf16ps), rather than widened weights.
  bool bf16Products() const { return form_ == WeightsForm::Bf16 && kernel_.bf16Inputs; }
  // Quads of h rows in the int8 layout (and in a state's quads).
  Eigen::Index quadsPerBlock() const { return detail::roundUp(paddedHiddenSize(), 4) / 4; }

  // tile() with int8 recurrent weights: the input rows in float, then h's in int8.
  template <Kernel K, int NB>
  EIGEN_ALWAYS_INLINE void tileInt8(const float* init, Eigen::Index initStride, const State& s, Eigen::Index b,
                                    Eigen::Index n0, Eigen::Index k0, Eigen::Index k1, float* out) const {
    using Ops = detail::KernelOps<K>;
    const Eigen::Index in = hiddenOffset(), ldz = s.z[0].rows();
    if (k0 < in) {
      Ops::template gateTile<float, U, NB>(packed_.data() + b * in * 4 * U, init, initStride,
                                           s.z[s.current].data() + n0 * ldz, ldz, k0, std::min(k1, in), out);
      init = out;
      initStride = 4 * U;
    }
    if (k1 <= in) return;
    const bool products = kernel_.int8Products;
    const detail::Int8Operands x{products, s.quads.data() + n0 * s.quads.rows(), s.quads.rows(),
                                 products ? nullptr : s.quantized.data() + n0 * s.quantized.rows(), s.quantized.rows(),
                                 s.hiddenScale.data() + n0, int8Scale_.data() + b * 4 * U,
                                 int8NegSum_.data() + b * 4 * U, quadsPerBlock()};
    Ops::template gateTileInt8<U, NB>(packedInt8_.data() + b * quadsPerBlock() * 16 * U, init, initStride, x, out);
  }

  // One tile of NB sequences through kernel K's gate code, in the weights' form. Kept out
  // of line: inlined into gates(), it shares registers with the hoisted constants of the
  // cell update's tanh and logistic, and its accumulators spill (measured markedly
  // slower at large hidden sizes and batches). One call per 4U x NB tile is free.
  template <Kernel K, int NB>
  EIGEN_DONT_INLINE void tile(const Scalar* init, Eigen::Index initStride, const State& s, Eigen::Index b,
                              Eigen::Index n0, Eigen::Index k0, Eigen::Index k1, Scalar* out) const {
    using Ops = detail::KernelOps<K>;
    const Eigen::Index ldz = s.z[0].rows(), kp = stateRows();
    const Scalar* z = s.z[s.current].data() + n0 * ldz;
    if constexpr (std::is_same<Scalar, float>::value) {
      if (form_ == WeightsForm::Int8) return tileInt8<K, NB>(init, initStride, s, b, n0, k0, k1, out);
      if (form_ == WeightsForm::Bf16) {
        const detail::Bf16Operands x{z, ldz, s.pairs.data() + n0 * s.pairs.rows(), s.pairs.rows()};
        return Ops::template gateTileBf16<U, NB>(packedBf16_.data() + b * kp * 4 * U, init, initStride, x, k0 / 2,
                                                 k1 / 2, out);
      }
    }
    Ops::template gateTile<Scalar, U, NB>(packed_.data() + b * kp * 4 * U, init, initStride, z, ldz, k0, k1, out);
  }

  // This step's inputs rounded by pairs (for the BF16 products), and its hidden states
  // quantized (int8 weights), over rows [k0, k1) of the first n sequences.
  template <Kernel K>
  void prepareOperands(State& s, Eigen::Index n, Eigen::Index k0, Eigen::Index k1) const {
    using Ops = detail::KernelOps<K>;
    const Eigen::Index ldz = s.z[0].rows();
    if (bf16Products())
      for (Eigen::Index j = 0; j < n; ++j)
        Ops::toBf16Pairs(s.z[s.current].data() + j * ldz, s.pairs.data() + j * s.pairs.rows(), k0 / 2, k1 / 2);
    if (form_ == WeightsForm::Int8 && k1 > hiddenOffset()) {
      const Eigen::Index ldq = s.quads.rows(), ldf = s.quantized.rows();
      for (Eigen::Index j = 0; j < n; ++j) {
        float* qf = kernel_.int8Products ? nullptr : s.quantized.data() + j * ldf;  // for the widening kernels
        s.hiddenScale[j] = Ops::quantizeHidden(s.z[s.current].data() + j * ldz + hiddenOffset(), paddedHiddenSize(),
                                               s.quads.data() + j * ldq, ldq, qf);
      }
    }
  }

  // Gate pre-activations over rows [k0, k1) of [x; h] (both even) with kernel K,
  // starting from `init` (the shared bias, or per-sequence projected inputs when
  // initStride > 0), handed tile by tile to emit(gates of sequence j for block b, b, j).
  template <Kernel K, typename Emit>
  void gates(State& s, Eigen::Index n, const Scalar* init, Eigen::Index initStride, Eigen::Index k0,
             Eigen::Index k1, Emit&& emit) const {
    eigen_assert(n <= s.capacity() && s.z[0].rows() == stateRows());
    if constexpr (std::is_same<Scalar, float>::value) prepareOperands<K>(s, n, k0, k1);
    constexpr int NB = detail::KernelOps<K>::template tile<Scalar>();
    alignas(64) Scalar out[NB * 4 * U];
    for (Eigen::Index b = 0; b < paddedHiddenSize() / U; ++b) {
      const Scalar* bInit = init + b * 4 * U;
      for (Eigen::Index n0 = 0; n0 < n; n0 += NB) {
        const Eigen::Index nb = std::min<Eigen::Index>(NB, n - n0);
        const Scalar* i0 = bInit + n0 * initStride;
        switch (nb) {  // register tiles of every width up to NB
          case 1: tile<K, 1>(i0, initStride, s, b, n0, k0, k1, out); break;
          case 2: tile<K, 2>(i0, initStride, s, b, n0, k0, k1, out); break;
          case 3: tile<K, 3>(i0, initStride, s, b, n0, k0, k1, out); break;
          case 4: if constexpr (NB >= 4) { tile<K, 4>(i0, initStride, s, b, n0, k0, k1, out); break; } [[fallthrough]];
          case 5: if constexpr (NB >= 5) { tile<K, 5>(i0, initStride, s, b, n0, k0, k1, out); break; } [[fallthrough]];
          default: if constexpr (NB >= 6) { tile<K, NB>(i0, initStride, s, b, n0, k0, k1, out); }
        }
        for (Eigen::Index j = 0; j < nb; ++j) emit(out + j * 4 * U, b, n0 + j);
      }
    }
  }

  void run(State& s, Eigen::Index n, const Scalar* init, Eigen::Index initStride, Eigen::Index k0,
           Eigen::Index k1, bool fromZero) const {
    const Eigen::Index ldz = s.z[0].rows(), ldc = s.c.rows(), in = hiddenOffset();
    Scalar* zNext = s.z[1 - s.current].data();
    Scalar* c = s.c.data();
    detail::dispatchKernel<Scalar>(kernel_.kernel, [&](auto k) {
      constexpr Kernel K = decltype(k)::value;
      gates<K>(s, n, init, initStride, k0, k1, [&](const Scalar* g, Eigen::Index b, Eigen::Index j) {
        detail::KernelOps<K>::template cellUpdate<Scalar, U>(g, c + j * ldc + b * U, zNext + j * ldz + in + b * U,
                                                             fromZero);
      });
    });
    s.current = 1 - s.current;
  }

  // Float: packed_. Bf16: packedBf16_ alone. Int8: packed_ keeps the input rows only,
  // and h's rows are in packedInt8_ (detail::packInt8Quads()).
  WeightsForm form_ = WeightsForm::Float;
  detail::PackedBuffer<Scalar> packed_;
  detail::PackedBuffer<std::uint16_t> packedBf16_;
  detail::PackedBuffer<std::int8_t> packedInt8_;
  Eigen::VectorXf int8Scale_;
  Eigen::Matrix<std::int32_t, Eigen::Dynamic, 1> int8NegSum_;
  KernelInfo kernel_ = detail::baselineKernel();
  VectorX bias_;
  Eigen::Index in_ = InputSize == Eigen::Dynamic ? 0 : InputSize;
  Eigen::Index hidden_ = HiddenSize == Eigen::Dynamic ? 0 : HiddenSize;
  Eigen::Index hp_ = PaddedHiddenAtCompileTime == Eigen::Dynamic ? 0 : PaddedHiddenAtCompileTime;
};

}  // namespace bboxpred

BBOXPRED_WARNINGS_POP
